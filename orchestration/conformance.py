"""Does an FMU fit the plant's or the controller's port contract? (`camt check-fmu`)

Reads only the modelDescription (nothing is loaded or run) and reports, against the port
declaration of the role (src/plant/ports.py, src/controller/ports.py), after an optional
port map (contract name → the FMU's own name):

* errors: not FMI 2.0, no co-simulation, a contract port missing, or with another causality,
  type or unit;
* warnings: a Real port without a unit (assumed to be the contract's), inputs the contract
  does not drive (they stay at their start values), direct feedthrough or undeclared
  dependencies (with a feedthrough counterpart, an algebraic loop), a variability that differs
  from the contract's;
* facts: FMI version, model identifier, capability flags, extra outputs.

The orchestrator runs the same check on every FMU a scenario names; errors stop the run
before anything is loaded.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from .slaves import ROLES


@dataclass(frozen=True)
class Finding:
    severity: str  # "error" | "warning"
    port: str | None
    message: str


@dataclass
class Report:
    path: Path
    role: str
    findings: list[Finding] = field(default_factory=list)
    facts: dict[str, object] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not any(f.severity == "error" for f in self.findings)

    def first_error(self) -> Finding | None:
        return next((f for f in self.findings if f.severity == "error"), None)

    def text(self) -> str:
        lines = [f"{self.path.name} as the {self.role}:"]
        lines += [f"  {k}: {v}" for k, v in self.facts.items()]
        for f in self.findings:
            where = f" [{f.port}]" if f.port else ""
            lines.append(f"  {f.severity.upper()}{where}: {f.message}")
        errors = sum(f.severity == "error" for f in self.findings)
        warnings = sum(f.severity == "warning" for f in self.findings)
        lines.append(
            f"  => {'fits' if self.ok else 'does not fit'} ({errors} errors, {warnings} warnings)"
        )
        return "\n".join(lines)


def check_fmu(path: Path, role: str, port_map: dict[str, str] | None = None) -> Report:
    """Check `path` against the `role` contract ("plant" or "controller")."""
    from fmpy import read_model_description

    path = Path(path)
    port_map = port_map or {}
    report = Report(path, role)
    add = report.findings.append
    if not path.is_file():
        add(Finding("error", None, f"no such file: {path}"))
        return report
    try:
        md = read_model_description(str(path))
    except Exception as exc:
        add(Finding("error", None, f"not a readable FMU: {exc}"))
        return report
    report.facts["fmiVersion"] = md.fmiVersion
    if md.fmiVersion != "2.0":
        add(
            Finding("error", None, f"FMI {md.fmiVersion}: this master drives FMI 2.0 co-simulation")
        )
    cs = md.coSimulation
    if cs is None:
        add(Finding("error", None, "no CoSimulation element: model exchange only"))
        return report
    report.facts["modelIdentifier"] = cs.modelIdentifier
    for flag in ("canHandleVariableCommunicationStepSize", "canGetAndSetFMUstate",
                 "canSerializeFMUstate", "needsExecutionTool",
                 "canBeInstantiatedOnlyOncePerProcess"):  # fmt: skip
        report.facts[flag] = getattr(cs, flag, None)
    if getattr(cs, "canBeInstantiatedOnlyOncePerProcess", False):
        add(Finding("warning", None, "canBeInstantiatedOnlyOncePerProcess: one run per process"))

    variables = {v.name: v for v in md.modelVariables}
    inputs, outputs = ROLES[role]
    contract_names = set()
    for port in (*inputs, *outputs):
        name = port_map.get(port.name, port.name)
        contract_names.add(name)
        v = variables.get(name)
        label = port.name if name == port.name else f"{port.name} -> {name}"
        if v is None:
            need = f"{port.causality} {port.type} {port.name!r} [{port.unit or '-'}]"
            add(Finding("error", label, f"missing: the {role} contract needs {need} "
                        "(map it with a port map)"))  # fmt: skip
            continue
        if v.causality != port.causality:
            add(
                Finding(
                    "error",
                    label,
                    f"causality {v.causality!r}, the contract needs {port.causality!r}",
                )
            )
        if v.type != port.type:
            add(Finding("error", label, f"type {v.type}, the contract needs {port.type}"))
        unit = getattr(v, "unit", None) or (v.declaredType.unit if v.declaredType else None)
        if port.type == "Real" and port.unit:
            if not unit:
                add(Finding("warning", label, f"no unit declared; taken to be {port.unit}"))
            elif unit != port.unit:
                add(Finding("error", label, f"unit {unit}, the contract needs {port.unit}"))
        if v.variability and v.variability != port.variability:
            add(Finding("warning", label, f"variability {v.variability!r}, the contract declares "
                        f"{port.variability!r}"))  # fmt: skip
    for name, v in variables.items():
        if name in contract_names:
            continue
        if v.causality == "input":
            add(Finding("warning", name, "input outside the contract: it stays at its start value"))
        elif v.causality == "output":
            report.facts.setdefault("extra outputs", []).append(name)

    contract_inputs = {port_map.get(p.name, p.name) for p in inputs}
    for unknown in md.outputs:
        name = unknown.variable.name
        if name not in contract_names:
            continue
        if unknown.dependencies is None:
            add(Finding("warning", name, "no dependencies declared: masters must assume it "
                        "depends directly on every input (an algebraic loop with a feedthrough "
                        "counterpart)"))  # fmt: skip
            continue
        direct = sorted(d.name for d in unknown.dependencies if d.name in contract_inputs)
        if direct:
            add(Finding("warning", name, f"direct feedthrough from {', '.join(direct)}: an "
                        "algebraic loop if the counterpart has feedthrough too (this project's "
                        "FMUs have none)"))  # fmt: skip
    return report
