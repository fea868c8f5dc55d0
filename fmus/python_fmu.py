"""Build a Python-written FMU (pythonfmu) whose modelDescription says everything.

    .venv/bin/python -m camt.fmus.python_fmu SCRIPT [-d DIR]

pythonfmu 0.7.0 writes no units, min/max or descriptions, no `InitialUnknowns` (so `fmpy
validate` reports a problem) and `Outputs` without `dependencies` (masters then assume an
algebraic loop). This builds SCRIPT with pythonfmu, unchanged, and completes the
modelDescription in the archive from the script's own port declaration with the project's
completion (camt.fmus.model_description, the same code the project's FMUs went through), keeping
pythonfmu's GUID: `camt check-fmu` and `fmpy validate` then report nothing to a script that
declares the contract's ports.

SCRIPT defines one pythonfmu `Fmi2Slave` subclass and a module-level `PORTS`: one record per
variable the slave registers, with the attributes `name`, `causality` ("input", "output",
"parameter"), `type` ("Real", "Integer", "Boolean"), `unit` (FMI unit string, "" for none)
and `description`, and optionally `start`, `depends_on` (input names), `variability`
(default: "fixed" for a parameter, "continuous" for a Real, else "discrete"), `minimum`,
`maximum` — templates/python_controller/my_shift_controller.py is an example. Optional
module attributes: `VERSION` (the modelDescription's version, default "1.0"), `FEEDTHROUGH`
(default False: the outputs change only in doStep, so every output gets empty FMI
`dependencies`; True: each output depends directly on its `depends_on`).

The FMU needs nothing of this project at run time: only the script and pythonfmu are packed.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from pathlib import Path
from typing import NamedTuple

from . import model_description


class DeclaredPort(NamedTuple):
    """A port record as camt.fmus.model_description.complete reads it."""

    name: str
    causality: str
    type: str
    unit: str
    description: str
    start: float | int | bool
    depends_on: tuple[str, ...]
    variability: str
    minimum: float | None
    maximum: float | None


class DeclarationError(ValueError):
    """The script's PORTS cannot describe its FMU: which record, what is wrong."""


_CAUSALITIES = ("input", "output", "parameter")
_TYPES = ("Real", "Integer", "Boolean")


def declared_ports(records, where: str) -> list[DeclaredPort]:
    """`records` (the script's PORTS) as DeclaredPort; DeclarationError naming `where` and
    the record for a missing attribute or an unknown causality, type or input name."""
    ports = []
    for k, r in enumerate(records):
        label = f"{where}: PORTS[{k}]"
        try:
            name, causality, type_ = r.name, r.causality, r.type
            unit, description = r.unit, r.description
        except AttributeError as exc:
            what = "a port record has name, causality, type, unit, description"
            raise DeclarationError(f"{label}: {exc.name!r} is missing ({what})") from None
        label = f"{where}: PORTS[{k}] ({name!r})"
        if causality not in _CAUSALITIES:
            raise DeclarationError(f"{label}: causality {causality!r}, expected one of "
                                   f"{', '.join(_CAUSALITIES)}")  # fmt: skip
        if type_ not in _TYPES:
            raise DeclarationError(f"{label}: type {type_!r}, expected one of {', '.join(_TYPES)}")
        default = "fixed" if causality == "parameter" else (
            "continuous" if type_ == "Real" else "discrete")  # fmt: skip
        start = getattr(r, "start", None)
        if start is None:
            start = {"Real": 0.0, "Integer": 0, "Boolean": False}[type_]
        ports.append(DeclaredPort(
            name, causality, type_, unit or "", description or "", start,
            tuple(getattr(r, "depends_on", ()) or ()), getattr(r, "variability", None) or default,
            getattr(r, "minimum", None), getattr(r, "maximum", None),
        ))  # fmt: skip
    inputs = {p.name for p in ports if p.causality == "input"}
    for p in ports:
        unknown = [d for d in p.depends_on if d not in inputs]
        if unknown:
            raise DeclarationError(f"{where}: {p.name!r} depends on {', '.join(unknown)}, "
                                   "which PORTS does not declare as inputs")  # fmt: skip
    return ports


def _load(script: Path):
    spec = importlib.util.spec_from_file_location(f"_camt_declaration_{script.stem}", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def build(script: Path, out: Path) -> Path:
    """Build `script` with pythonfmu into `out` and complete its modelDescription from the
    script's PORTS; return the FMU's path. DeclarationError for a script without a usable
    PORTS or whose PORTS and registered variables differ."""
    from pythonfmu.builder import FmuBuilder

    script, out = Path(script).resolve(), Path(out)
    module = _load(script)
    if not hasattr(module, "PORTS"):
        raise DeclarationError(f"{script}: no module-level PORTS (the port declaration the "
                               "modelDescription is completed from)")  # fmt: skip
    ports = declared_ports(module.PORTS, str(script))
    out.mkdir(parents=True, exist_ok=True)
    fmu = Path(FmuBuilder.build_FMU(script, dest=out))
    try:
        model_description.complete_archive(
            fmu, ports, str(getattr(module, "VERSION", "1.0")),
            feedthrough=bool(getattr(module, "FEEDTHROUGH", False)),
        )  # fmt: skip
    except ValueError as exc:  # the registered variables are not the declared ones
        fmu.unlink()
        raise DeclarationError(
            f"{script}: PORTS and the registered variables differ: {exc}"
        ) from None
    return fmu


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m camt.fmus.python_fmu",
        description="build a pythonfmu FMU with a modelDescription completed from its PORTS",
    )
    parser.add_argument("script", type=Path, help="the Python file defining the Fmi2Slave")
    parser.add_argument("-d", "--dest", type=Path, default=Path("."), help="output folder")
    args = parser.parse_args(argv)
    if not args.script.is_file():
        print(f"camt.fmus.python_fmu: {args.script}: no such file", file=sys.stderr)
        return 2
    try:
        fmu = build(args.script, args.dest)
    except DeclarationError as exc:
        print(f"camt.fmus.python_fmu: {exc}", file=sys.stderr)
        return 2
    print(f"built {fmu}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
