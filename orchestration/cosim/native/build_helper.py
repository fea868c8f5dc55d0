"""Compile and load one of the master's C helpers (fmu_exchange.c, segment_loop.c).

``load(source, stem)`` compiles ``orchestration/cosim/native/<source>`` with the system C compiler
at first use (an installed wheel ships it compiled, in camt/native/lib/), with the flags of
the native cores (camt.native.build), into
``build/native/<stem>-<hash>/libcamt_<stem>.so``, keyed by the source, the compiler and the
flags; concurrent first uses are serialized by a file lock and the library is moved into
place atomically. It returns the loaded ctypes.CDLL, or None when no C compiler is available
or the helper does not compile (the callers then keep their pure-Python paths).
"""

from __future__ import annotations

import ctypes
import fcntl
import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent


def path(source: str, stem: str) -> Path | None:
    """The compiled helper's path (compiling it if needed), or None."""
    from camt.native import build

    packed = build.PACKED / f"libcamt_{stem}.so"  # compiled into a wheel (setup.py)
    if packed.is_file() and "CAMT_NATIVE_BUILD" not in os.environ:
        return packed

    try:
        cc = build.compiler()
    except build.NativeBuildError:
        return None
    file = HERE / source
    text = file.read_bytes()
    digest = hashlib.sha256(" ".join((cc, *build.CFLAGS)).encode() + b"\0" + text).hexdigest()
    target_dir = build.BUILD / f"{stem}-{digest[:16]}"
    lib = target_dir / f"libcamt_{stem}.so"
    if lib.exists():
        return lib
    build.BUILD.mkdir(parents=True, exist_ok=True)
    with open(build.BUILD / f".{stem}-lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if lib.exists():
            return lib
        work = Path(tempfile.mkdtemp(prefix=f".{stem}-", dir=build.BUILD))
        try:
            (work / "final").mkdir()
            out = work / "final" / lib.name
            cmd = [cc, *build.CFLAGS, "-shared", str(file), "-o", str(out), "-lm"]
            if subprocess.run(cmd, capture_output=True).returncode != 0:
                return None
            os.replace(work / "final", target_dir)
        finally:
            shutil.rmtree(work, ignore_errors=True)
    return lib


def load(source: str, stem: str):
    """The loaded helper (ctypes.CDLL), or None."""
    try:
        lib_path = path(source, stem)
        return None if lib_path is None else ctypes.CDLL(str(lib_path))
    except OSError:
        return None
