"""`make fmus`: build CamtPlant.fmu and ShiftController.fmu into fmus/build/.

Both are native FMI 2.0 co-simulation FMUs: the C core of the component (``src/<c>/native``),
the FMI functions written once (``fmus/native/fmi2_functions.c`` over ``model.h``, with the
logic it shares with the FMI 3 functions in ``fmus/native/fmu_instance.c``) and the
component's glue (``fmus/native/<c>_model.c``), compiled into
``binaries/linux64/<id>.so`` (-O2 -fPIC, hidden visibility: only the ``fmi2*`` functions are
exported; linked against libc and libm only). The value-reference table and the
modelDescription are generated from the port declaration at build time
(:mod:`camt.fmus.native_codegen`); ``sources/`` holds every C file and header the binary was
compiled from (generated headers included), listed in the modelDescription's
``SourceFiles`` and in ``sources/buildDescription.xml``, so that another platform compiles it
(``fmpy.build.build_platform_binary``). Each FMU is checked with `fmpy validate`.

:class:`FmuSpec` still builds a pythonfmu FMU from a Python adapter (the builder a test uses
for a misbehaving Python controller; a template for users' own Python components).

    python -m camt.fmus.build [--out fmus/build] [--only CamtPlant]
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from camt import paths

from . import model_description, native_codegen

#: this package's folder (``fmus/`` of a checkout, ``camt/fmus/`` of a wheel)
FMUS = Path(__file__).resolve().parent
VERSION = "0.1.0"


@dataclass(frozen=True)
class FmuSpec:
    """What goes into one FMU."""

    model: str  # model identifier = the adapter's class name
    adapter_module: str  # fmus/<adapter_module>.py holds the adapter
    package: str  # the component package under src/
    ports_module: str  # module (inside the package) holding PORTS
    exclude: tuple[str, ...] = ()  # package files the FMU does not need
    #: outputs change at a communication point when inputs are set (False: only in doStep)
    feedthrough: bool = False
    #: canHandleVariableCommunicationStepSize: the controller is a sampled controller whose
    #: gains and filters are discretized at its communication step, so it runs at one h
    variable_step: bool = True

    @property
    def adapter(self) -> Path:
        return FMUS / f"{self.adapter_module}.py"


def _stage(spec: FmuSpec, stage: Path) -> Path:
    """Copy adapter, package and support under FMU-unique names; return the script path."""
    package = f"{spec.model}_{spec.package}"
    support = f"{spec.model}_support"
    source = spec.adapter.read_text()
    source = source.replace("from camt.fmus.slave_support import", f"from {support} import")
    source = re.sub(rf"\bfrom camt\.{spec.package}(\.|\s)", rf"from {package}\1", source)
    if re.search(rf"\b(import|from) camt\.{spec.package}\b", source):
        raise RuntimeError(f"{spec.adapter}: an import of {spec.package!r} was not rewritten")
    script = stage / f"{spec.adapter_module}.py"
    script.write_text(source)
    shutil.copy2(FMUS / "slave_support.py", stage / f"{support}.py")
    shutil.copytree(
        paths.package_dir(spec.package),
        stage / package,
        ignore=shutil.ignore_patterns("__pycache__", *spec.exclude),
    )
    return script


def build(spec, out: Path) -> Path:
    """Build one FMU (a NativeFmuSpec or a pythonfmu FmuSpec) into `out`; return its path."""
    if isinstance(spec, NativeFmuSpec):
        return build_native(spec, Path(out))
    return build_python(spec, Path(out))


def build_python(spec: FmuSpec, out: Path) -> Path:
    """Build a pythonfmu FMU into `out`, complete its modelDescription, return its path."""
    from pythonfmu.builder import FmuBuilder

    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"camt_{spec.model}_") as tmp:
        stage = Path(tmp)
        script = _stage(spec, stage)
        project = [stage / f"{spec.model}_{spec.package}", stage / f"{spec.model}_support.py"]
        fmu = FmuBuilder.build_FMU(
            script,
            dest=out,
            project_files=project,
            needsExecutionTool="true",
            canHandleVariableCommunicationStepSize="true" if spec.variable_step else "false",
            canGetAndSetFMUstate="true",
            canSerializeFMUstate="true",
        )
        sys.path.insert(0, str(stage))
        try:
            module = f"{spec.model}_{spec.package}.{spec.ports_module}"
            ports = __import__(module, fromlist=["PORTS"])
        finally:
            sys.path.remove(str(stage))
    _rewrite_model_description(Path(fmu), ports.PORTS, spec)
    return Path(fmu)


def _rewrite_model_description(fmu: Path, ports, spec: FmuSpec) -> None:
    with zipfile.ZipFile(fmu) as z:
        entries = {info.filename: z.read(info.filename) for info in z.infolist()}
    entries["modelDescription.xml"] = model_description.complete(
        entries["modelDescription.xml"], ports, VERSION, feedthrough=spec.feedthrough
    )
    tmp = fmu.with_suffix(".fmu.tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in entries.items():
            z.writestr(name, data)
    tmp.replace(fmu)


# ---------------------------------------------------------------------- native FMUs
NATIVE = FMUS / "native"
#: the FMI 2 headers (modelica/Reference-FMUs include/, 2-clause BSD) and the generic layer
FMI_FILES = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
#: what the FMI 2 and FMI 3 functions share: the model interface and fmu_instance.c/.h (the
#: logic both standards share, written once)
SHARED_LAYER_FILES = ("fmu_instance.c", "fmu_instance.h", "model.h")
LAYER_FILES = ("fmi2_functions.c", *SHARED_LAYER_FILES)
#: on top of camt.native's flags: export nothing but what the version script names
FMU_CFLAGS = ("-fvisibility=hidden",)
VERSION_SCRIPT = "{ global: fmi2*; local: *; };\n"
#: what an unzip date in the archive is (the FMUs are byte-reproducible)
_ZIP_DATE = (2024, 1, 1, 0, 0, 0)


@dataclass(frozen=True)
class Standard:
    """What an FMU's binary and file depend on the FMI standard for (FMI2 here, FMI3 in
    camt.fmus.build_fmi3): the rest of compiling and packing is the same."""

    label: str  # in messages: "FMI 2"
    exports: str  # the linker version script: only this standard's functions exported
    platform: Callable[[], tuple[str, str]]  # () -> (binaries folder, library suffix)
    file_suffix: str = ""  # what the FMU's file name adds to the model identifier

    def fmu_name(self, model: str) -> str:
        return f"{model}{self.file_suffix}.fmu"


@dataclass(frozen=True)
class NativeFmuSpec:
    """A native FMU: a C core, its glue onto model.h, the generated tables."""

    model: str  # model identifier
    component: str  # "plant" | "controller" (the port declaration and the core)
    description: str
    glue: Path  # the file mapping model.h onto the core
    core: Path | None = None  # the core's folder (default src/<component>/native)
    #: canHandleVariableCommunicationStepSize: the controller is a sampled controller whose
    #: gains and filters are discretized at its communication step, so it runs at one h
    variable_step: bool = True
    extra_sources: tuple[Path, ...] = field(default=())

    @property
    def core_dir(self) -> Path:
        return self.core if self.core is not None else paths.package_dir(self.component) / "native"

    @property
    def codegen_component(self) -> native_codegen.Component:
        return native_codegen.Component(self.component, self.model, self.description,
                                        self.variable_step)  # fmt: skip


SPECS = (
    NativeFmuSpec(
        "CamtPlant",
        "plant",
        "Clutchless AMT electric vehicle plant: DC-equivalent motor, 7-DOF driveline, "
        "synchronizer-engaged 4-speed gearbox, road load (APVC 2015, PHYSICS.md)",
        NATIVE / "plant_model.c",
    ),
    NativeFmuSpec(
        "ShiftController",
        "controller",
        "Clutchless AMT shift controller: torque release, synchronizer disengagement, motor "
        "speed synchronization, engagement, torque reinstatement (APVC 2015, PHYSICS.md)",
        NATIVE / "controller_model.c",
        variable_step=False,
    ),
)


def native_sources(spec: NativeFmuSpec) -> dict[str, bytes]:
    """{file name in sources/: content} of every hand-written file the FMU is compiled from,
    and the port header camt.native generates (the value-reference table is added by the
    build: it holds the GUID, which is a hash of these)."""
    from camt.native import build as core_build
    from camt.native import codegen

    files: dict[str, bytes] = {}

    def add(path: Path) -> None:
        if path.name in files and files[path.name] != path.read_bytes():
            raise RuntimeError(f"two different source files named {path.name} in {spec.model}")
        files[path.name] = path.read_bytes()

    for name in FMI_FILES:
        add(NATIVE / "include" / name)
    for name in LAYER_FILES:
        add(NATIVE / name)
    add(spec.glue)
    for path in spec.extra_sources:
        add(path)
    add(core_build.INCLUDE / "camt_common.h")
    for path in sorted(spec.core_dir.glob("*.[ch]")):
        add(path)
    files[f"camt_{spec.component}_ports.h"] = codegen.ports_header(spec.component).encode()
    return files


def source_files() -> list[Path]:
    """Every file the project's FMUs are built from (what makes a built FMU stale): the
    builder, the port declarations and parameter dataclasses, the cores, the FMI layer."""
    files = [*FMUS.glob("*.py"), *NATIVE.glob("*.[ch]"), *NATIVE.glob("include/*.h")]
    for spec in SPECS:
        files += [*spec.core_dir.glob("*.[ch]"), paths.package_dir(spec.component) / "ports.py",
                  paths.package_dir(spec.component) / "parameters.py"]  # fmt: skip
    shared = paths.package_dir("native")
    files += [*shared.glob("*.py"), *shared.glob("include/*.h")]
    return sorted({f for f in files if f.is_file()})


def platform_folder() -> tuple[str, str]:
    """(FMI 2 binaries folder, shared library suffix) of this machine."""
    system = platform.system()
    if system == "Linux":
        return "linux64", ".so"
    if system == "Darwin":
        return "darwin64", ".dylib"
    raise RuntimeError(f"building native FMUs on {system} is not supported by camt.fmus.build "
                       "(compile sources/ with the FMU's buildDescription instead)")  # fmt: skip


FMI2 = Standard("FMI 2", VERSION_SCRIPT, platform_folder)


def compile_binary(sources: Path, c_files: list[str], model: str, out: Path,
                   standard: Standard | None = None) -> Path:  # fmt: skip
    """Compile `c_files` of the folder `sources` into the FMU binary `out`, exporting only
    the functions of `standard` (default FMI2)."""
    from camt.native import build as core_build

    standard = standard or FMI2
    cc = core_build.compiler()
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"camt_{model}_link_") as tmp:
        script = Path(tmp) / "exports.map"
        script.write_text(standard.exports)
        link = ["-shared"]
        if platform.system() == "Linux":
            link += [f"-Wl,--version-script={script}", "-Wl,-z,defs"]
        cmd = [cc, *core_build.CFLAGS, *FMU_CFLAGS, f"-I{sources}",
               *(str(sources / f) for f in c_files), *link, "-o", str(out), "-lm"]  # fmt: skip
        proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise core_build.NativeBuildError(
            f"compiling {model} ({standard.label}) failed:\n{' '.join(cmd)}\n{proc.stderr}"
        )
    return out


def build_native(spec: NativeFmuSpec, out: Path) -> Path:
    """Build one native FMU into `out`; return its path."""
    component = spec.codegen_component
    sources = native_sources(spec)
    guid = native_codegen.make_guid(component, VERSION, sources)
    sources[f"camt_{spec.component}_fmu.h"] = native_codegen.variables_header(
        component, guid
    ).encode()
    c_files = sorted(n for n in sources if n.endswith(".c"))
    sources["buildDescription.xml"] = native_codegen.build_description_xml(component, c_files)
    xml = native_codegen.model_description_xml(component, guid, VERSION, c_files)
    return pack(spec.model, sources, c_files, xml, out)


def build_driver(tables, out: Path) -> Path:
    """Build the driver FMU of one scenario (:class:`camt.fmus.driver_codegen.DriverTables`) as
    ``out/CamtDriver.fmu``: fmi2_functions.c over driver_model.c, the tables in the generated
    ``camt_driver_fmu.h``. Returns its path."""
    from camt.native import build as core_build

    from . import driver_codegen

    component = driver_codegen.component(tables)
    sources: dict[str, bytes] = {}
    for name in FMI_FILES:
        sources[name] = (NATIVE / "include" / name).read_bytes()
    for name in (*LAYER_FILES, "driver_model.c"):
        sources[name] = (NATIVE / name).read_bytes()
    sources["camt_common.h"] = (core_build.INCLUDE / "camt_common.h").read_bytes()
    # the GUID hashes the tables too (a state or description of another scenario's driver is
    # refused): hash a draft header without it, then write the real one
    draft = driver_codegen.header(tables, "").encode()
    guid = native_codegen.make_guid(component, VERSION, {**sources, "camt_driver_fmu.h": draft})
    sources["camt_driver_fmu.h"] = driver_codegen.header(tables, guid).encode()
    c_files = sorted(n for n in sources if n.endswith(".c"))
    sources["buildDescription.xml"] = native_codegen.build_description_xml(component, c_files)
    xml = native_codegen.model_description_xml(component, guid, VERSION, c_files)
    return pack(component.model, sources, c_files, xml, Path(out))


def pack(model: str, sources: dict[str, bytes], c_files: list[str], xml: bytes, out: Path,
         standard: Standard | None = None) -> Path:  # fmt: skip
    """Compile `c_files` of `sources` and write the FMU of `standard` (default FMI2; file name:
    Standard.fmu_name) into `out` — modelDescription, binary, sources/ —, byte-reproducibly;
    return its path."""
    standard = standard or FMI2
    folder, suffix = standard.platform()
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"camt_{model}_") as tmp:
        stage = Path(tmp)
        src = stage / "sources"
        src.mkdir()
        for name, data in sources.items():
            (src / name).write_bytes(data)
        binary = compile_binary(src, c_files, model,
                                stage / "binaries" / folder / f"{model}{suffix}",
                                standard)  # fmt: skip
        entries = {"modelDescription.xml": xml,
                   f"binaries/{folder}/{binary.name}": binary.read_bytes()}  # fmt: skip
        entries.update({f"sources/{name}": sources[name] for name in sorted(sources)})
        fmu = out / standard.fmu_name(model)
        tmp_fmu = out / f".{fmu.name}.{os.getpid()}.tmp"
        with zipfile.ZipFile(tmp_fmu, "w", zipfile.ZIP_DEFLATED) as z:
            for name, data in entries.items():
                info = zipfile.ZipInfo(name, _ZIP_DATE)
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = (0o755 if name.startswith("binaries/") else 0o644) << 16
                z.writestr(info, data)
        tmp_fmu.replace(fmu)
    return fmu


def validate(fmu: Path) -> list[str]:
    """fmpy's validation problems for `fmu` (an empty list: valid)."""
    from fmpy.validation import validate_fmu

    return list(validate_fmu(str(fmu)))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="build the project's FMUs")
    parser.add_argument("--out", type=Path, default=paths.fmu_dir())
    parser.add_argument("--only", action="append", help="model identifier(s) to build")
    args = parser.parse_args(argv)
    failed = False
    for spec in SPECS:
        if args.only and spec.model not in args.only:
            continue
        fmu = build(spec, args.out)
        problems = validate(fmu)
        status = "valid" if not problems else f"{len(problems)} problem(s)"
        shown = fmu.relative_to(Path.cwd()) if fmu.is_relative_to(Path.cwd()) else fmu
        print(f"built {shown}: fmpy validate: {status}")
        for p in problems:
            print(f"  - {p}")
        failed |= bool(problems)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
