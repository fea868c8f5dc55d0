"""`make fmus`: build CamtPlant.fmu and ShiftController.fmu into fmus/build/.

Each FMU is built by pythonfmu from its thin adapter, with the component's package and the
shared slave support packed under module names unique to the FMU (`CamtPlant_plant`,
`CamtPlant_support`, …): an FMU's `resources/` lands on the host's `sys.path` and modules are
shared per interpreter, so two FMUs — or an FMU and the host — must never meet on a name.
The modelDescription is then completed from the same port declaration
(:mod:`fmus.model_description`) and checked with `fmpy validate`.

    python -m fmus.build [--out fmus/build] [--only CamtPlant]
"""

from __future__ import annotations

import argparse
import re
import shutil
import sys
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

from . import model_description

ROOT = Path(__file__).resolve().parent.parent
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
        return ROOT / "fmus" / f"{self.adapter_module}.py"


SPECS = (
    FmuSpec(
        "CamtPlant",
        "camt_plant",
        "plant",
        "ports",
        exclude=("continuous_reference.py", "scripted_shift.py"),
    ),
    FmuSpec("ShiftController", "shift_controller", "controller", "ports", variable_step=False),
)


def _stage(spec: FmuSpec, stage: Path) -> Path:
    """Copy adapter, package and support under FMU-unique names; return the script path."""
    package = f"{spec.model}_{spec.package}"
    support = f"{spec.model}_support"
    source = spec.adapter.read_text()
    source = source.replace("from fmus.slave_support import", f"from {support} import")
    source = re.sub(rf"\bfrom {spec.package}(\.|\s)", rf"from {package}\1", source)
    if re.search(rf"\b(import|from) {spec.package}\b", source):
        raise RuntimeError(f"{spec.adapter}: an import of {spec.package!r} was not rewritten")
    script = stage / f"{spec.adapter_module}.py"
    script.write_text(source)
    shutil.copy2(ROOT / "fmus" / "slave_support.py", stage / f"{support}.py")
    shutil.copytree(
        ROOT / "src" / spec.package,
        stage / package,
        ignore=shutil.ignore_patterns("__pycache__", *spec.exclude),
    )
    return script


def build(spec: FmuSpec, out: Path) -> Path:
    """Build one FMU into `out`, complete its modelDescription, return its path."""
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


def validate(fmu: Path) -> list[str]:
    """fmpy's validation problems for `fmu` (an empty list: valid)."""
    from fmpy.validation import validate_fmu

    return list(validate_fmu(str(fmu)))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="build the project's FMUs")
    parser.add_argument("--out", type=Path, default=ROOT / "fmus" / "build")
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
