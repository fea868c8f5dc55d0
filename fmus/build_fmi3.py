"""Build the FMI 3.0 co-simulation versions of the native FMUs:
``fmus/build/CamtPlant-fmi3.fmu`` and ``fmus/build/ShiftController-fmi3.fmu``.

The same C core, glue and generated value-reference table as the FMI 2 FMUs of
:mod:`camt.fmus.build` (whose specs, source collection and flags this reuses), with the FMI 3
functions written once in ``fmus/native/fmi3_functions.c`` over the same ``model.h`` and
``fmu_instance.c`` (what both standards share), and
the modelDescription generated from the same port declaration
(:mod:`camt.fmus.model_description_fmi3`). The file names end in ``-fmi3`` so that a user sees
which is which next to ``CamtPlant.fmu`` (FMI 2); the model identifier (and so the binary's
name, ``binaries/<platform tuple>/CamtPlant.so``) is the component's, as in the FMI 2 FMU.

Inside each FMU: the binary (-O2 -fPIC, hidden visibility, only the ``fmi3*`` functions
exported, libc and libm only), ``sources/`` with every C file and header it was compiled from
and ``sources/buildDescription.xml`` (FMI 3's build description: another platform compiles
the sources with it, e.g. ``fmpy.build.build_platform_binary``). Each FMU is checked with
`fmpy validate`.

    python -m camt.fmus.build_fmi3 [--out fmus/build] [--only CamtPlant]
"""

from __future__ import annotations

import argparse
import platform
import sys
from pathlib import Path

from camt import paths

from . import build, model_description_fmi3, native_codegen

#: the standard's FMI 3.0.2 headers (modelica/fmi-standard headers/, 2-clause BSD)
FMI3_FILES = ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")
LAYER_FILES = ("fmi3_functions.c", *build.SHARED_LAYER_FILES)
VERSION_SCRIPT = "{ global: fmi3*; local: *; };\n"
#: what the FMU file name adds to the model identifier
SUFFIX = "-fmi3"


def fmu_name(model: str) -> str:
    return FMI3.fmu_name(model)


def platform_tuple() -> tuple[str, str]:
    """(FMI 3 binaries folder — FMI 3.0's platform tuple —, library suffix)."""
    system = platform.system()
    machine = {"amd64": "x86_64", "arm64": "aarch64"}.get(platform.machine().lower(),
                                                          platform.machine().lower())  # fmt: skip
    if system == "Linux":
        return f"{machine}-linux", ".so"
    if system == "Darwin":
        return f"{machine}-darwin", ".dylib"
    raise RuntimeError(f"building native FMUs on {system} is not supported by camt.fmus.build_fmi3 "
                       "(compile sources/ with the FMU's buildDescription instead)")  # fmt: skip


FMI3 = build.Standard("FMI 3", VERSION_SCRIPT, platform_tuple, SUFFIX)


def fmi3_sources(spec: build.NativeFmuSpec) -> dict[str, bytes]:
    """{file name in sources/: content}: what the FMI 2 FMU of `spec` is compiled from (core,
    glue, camt_common.h, the port header) with the FMI 3 layer in place of the FMI 2 one."""
    files = build.native_sources(spec)
    for name in (*build.FMI_FILES, *build.LAYER_FILES):
        files.pop(name, None)
    for name in FMI3_FILES:
        files[name] = (build.NATIVE / "include" / name).read_bytes()
    for name in LAYER_FILES:
        files[name] = (build.NATIVE / name).read_bytes()
    return files


def build_native(spec: build.NativeFmuSpec, out: Path) -> Path:
    """Build the FMI 3 FMU of `spec` as out/<model>-fmi3.fmu; return its path."""
    component = spec.codegen_component
    sources = fmi3_sources(spec)
    guid = native_codegen.make_guid(component, build.VERSION, sources)
    sources[f"camt_{spec.component}_fmu.h"] = native_codegen.variables_header(
        component, guid
    ).encode()
    c_files = sorted(n for n in sources if n.endswith(".c"))
    sources["buildDescription.xml"] = native_codegen.build_description_xml(component, c_files)
    xml = model_description_fmi3.model_description_xml(component, guid, build.VERSION)
    return build.pack(spec.model, sources, c_files, xml, Path(out), FMI3)


def build_all(out: Path, only: list[str] | None = None) -> list[Path]:
    """Build the FMI 3 FMU of every native spec (or of those named in `only`)."""
    return [build_native(spec, out) for spec in build.SPECS if not only or spec.model in only]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="build the FMI 3.0 versions of the FMUs")
    parser.add_argument("--out", type=Path, default=paths.fmu_dir())
    parser.add_argument("--only", action="append", help="model identifier(s) to build")
    args = parser.parse_args(argv)
    failed = False
    for fmu in build_all(args.out, args.only):
        problems = build.validate(fmu)
        status = "valid" if not problems else f"{len(problems)} problem(s)"
        shown = fmu.relative_to(Path.cwd()) if fmu.is_relative_to(Path.cwd()) else fmu
        print(f"built {shown}: fmpy validate: {status}")
        for p in problems:
            print(f"  - {p}")
        failed |= bool(problems)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
