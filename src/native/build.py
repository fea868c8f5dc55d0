"""Compile the native core into the shared libraries the Python bindings load.

``library("plant")`` returns the path of ``libcamt_plant.so`` built from
``src/plant/native/*.c`` (and likewise for the controller), compiled with the system C
compiler (``$CC``, default ``cc``) at -O2 against the headers generated from the port
declarations (:mod:`camt.native.codegen`) and ``src/native/include``. The result is cached
under ``build/native/<component>-<hash>/``, keyed by the sources, the generated headers and
the flags: a fresh clone compiles on first use (a second or so), later imports reuse it.
Concurrent first uses (sweep workers, test processes) are serialized by a file lock and the
library is moved into place atomically.
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from camt import paths

from . import codegen

HERE = Path(__file__).resolve().parent
INCLUDE = HERE / "include"
#: the cores' C sources: ``src/<c>/native`` of a checkout, ``camt/<c>/native`` of a wheel
SOURCES = {
    "plant": HERE.parent / "plant" / "native",
    "controller": HERE.parent / "controller" / "native",
}
BUILD = Path(os.environ.get("CAMT_NATIVE_BUILD", paths.build_dir() / "native"))
#: the cores a wheel ships, compiled at wheel-build time (setup.py); a checkout has none
PACKED = HERE / "lib"
CFLAGS = ("-std=c99", "-O2", "-fPIC", "-Wall", "-Wextra", "-Werror", "-D_POSIX_C_SOURCE=200809L")


class NativeBuildError(RuntimeError):
    """The C core did not compile (the message holds the compiler's output)."""


def compiler() -> str:
    cc = os.environ.get("CC", "cc")
    if shutil.which(cc) is None:
        raise NativeBuildError(
            f"no C compiler found ({cc!r} is not on PATH): install one (Debian: "
            "apt-get install gcc) or set CC; `make setup` installs gcc when it is missing"
        )
    return cc


def generated_headers(components: tuple[str, ...] = ("plant", "controller")) -> dict[str, str]:
    """{file name: text} of the headers generated from the port declarations of `components`
    (a core needs only its own: importing the controller does not import the plant)."""
    return {f"camt_{c}_ports.h": codegen.ports_header(c) for c in components}


def source_files(component: str, files: tuple[str, ...] | None = None) -> list[Path]:
    """The C files of `component`'s core: all of its folder, or the named ones."""
    folder = SOURCES[component]
    if files is None:
        return sorted(folder.glob("*.c"))
    return [folder / name for name in files]


def _digest(component: str, headers: dict[str, str], cc: str, files) -> str:
    h = hashlib.sha256()
    h.update(" ".join((cc, *CFLAGS, *(files or ()))).encode())
    for name in sorted(headers):
        h.update(name.encode() + b"\0" + headers[name].encode())
    for folder in (SOURCES[component], INCLUDE):
        for f in sorted(folder.glob("*.[ch]")):
            h.update(f.name.encode() + b"\0" + f.read_bytes())
    return h.hexdigest()[:16]


def library(component: str, files: tuple[str, ...] | None = None) -> Path:
    """Path of the compiled core library of `component`, compiling it if needed.

    `files` restricts the build to some of the component's C files (unit tests of one part
    of a core); the default compiles them all.
    """
    if component not in SOURCES:
        raise ValueError(f"unknown component {component!r}: expected one of {sorted(SOURCES)}")
    packed = PACKED / f"libcamt_{component}.so"
    if files is None and packed.is_file() and "CAMT_NATIVE_BUILD" not in os.environ:
        return packed
    cc = compiler()
    headers = generated_headers((component,))
    target_dir = BUILD / f"{component}-{_digest(component, headers, cc, files)}"
    lib = target_dir / f"libcamt_{component}.so"
    if lib.exists():
        return lib
    BUILD.mkdir(parents=True, exist_ok=True)
    with open(BUILD / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if lib.exists():
            return lib
        sources = source_files(component, files)
        if not sources:
            raise NativeBuildError(f"no C sources in {SOURCES[component]}")
        work = Path(tempfile.mkdtemp(prefix=f".{component}-", dir=BUILD))
        try:
            include = work / "include"
            include.mkdir()
            for name, text in headers.items():
                (include / name).write_text(text)
            out = work / lib.name
            folders = (include, INCLUDE, SOURCES[component])
            cmd = [cc, *CFLAGS, "-shared", *(f"-I{f}" for f in folders), *map(str, sources),
                   "-o", str(out), "-lm"]  # fmt: skip
            proc = subprocess.run(cmd, capture_output=True, text=True)
            if proc.returncode != 0:
                raise NativeBuildError(
                    f"compiling the {component} core failed:\n{' '.join(cmd)}\n{proc.stderr}"
                )
            shutil.copytree(include, work / "final" / "include")
            shutil.move(str(out), work / "final" / lib.name)
            os.replace(work / "final", target_dir)
        finally:
            shutil.rmtree(work, ignore_errors=True)
    return lib


if __name__ == "__main__":
    import sys

    for c in sys.argv[1:] or sorted(SOURCES):
        print(library(c))
