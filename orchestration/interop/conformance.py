"""Does an FMU fit the plant's or the controller's port contract? (`camt check-fmu`)

Reads the modelDescription and reports, against the port declaration of the role
(src/plant/ports.py, src/controller/ports.py), after an optional port map (contract name →
the FMU's own name); with `parameters`, also every parameter a scenario would set; with
`probe`, also the outputs in initialization mode (camt.orchestration.interop.init_probe, in a child
process: the only check that loads the binary):

* errors: an archive camt.orchestration.safety.fmu_archive refuses (unsafe paths, zip bombs,
limits), a
  checksum other than the one required, a modelDescription that is not well-formed, declares
  a DOCTYPE or fails the FMI 2.0 / 3.0 schema, neither FMI 2.0 nor 3.0, no co-simulation,
  a modelIdentifier
  that is not a C identifier (it names the binary: a path would leave the folder), no binary
  for this platform, a required contract port (or the plant's `initial_*` parameters)
  missing, or with another causality, type or unit, two contract ports on one FMU variable
  or value reference, a port-map key that is no contract port (with the closest name), a
  scenario parameter the FMU does not have (with the closest name) or whose value its type
  cannot take, outputs in initialization mode that the contract refuses (a controller's
  0 V, a plant that does not report its initial gear and speed);
* warnings: a Real port without a unit (assumed to be the contract's), inputs the contract
  does not drive (they stay at their start values), direct feedthrough or undeclared
  dependencies (with a feedthrough counterpart, an algebraic loop), a variability that differs
  from the contract's, each problem fmpy's validator (`fmpy validate`) finds;
* notes: an optional port the FMU lacks (an output is then recorded as absent, NaN; an input
  is not set);
* facts: FMI version, model identifier, SHA-256 of the archive, capability flags, extra
  outputs.

The orchestrator runs the same check on every FMU a scenario names; errors stop the run
before anything is loaded.
"""

from __future__ import annotations

import difflib
import re
import tempfile
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from camt.controller.ports import PORTS as CONTROLLER_PORTS
from camt.orchestration.cosim.slaves import ROLES
from camt.orchestration.safety.fmu_archive import DEFAULT_LIMITS, ArchiveLimits, FmuArchiveError
from camt.orchestration.safety.fmu_archive import read_model_description as read_archive
from camt.plant.ports import PORTS as PLANT_PORTS

#: the contract's port types of the FMI 3.0 types (FMI 2.0 types are the contract's own)
_FMI3_AS_CONTRACT = {"Float64": "Real", "Int32": "Integer"}


def contract_type(fmi_type: str) -> str:
    """The contract's name (Real, Integer, Boolean, ...) of an FMI 2.0 or 3.0 variable type:
    FMI 3.0 Float64 is a Real and Int32 an Integer; any other FMI 3 type (Float32, Int64 ...)
    keeps its name, and so fits no contract port."""
    return _FMI3_AS_CONTRACT.get(fmi_type, fmi_type)


@dataclass(frozen=True)
class Finding:
    severity: str  # "error" | "warning" | "note"
    port: str | None
    message: str


@dataclass
class Report:
    path: Path
    role: str
    findings: list[Finding] = field(default_factory=list)
    facts: dict[str, object] = field(default_factory=dict)
    #: the archive's SHA-256 (None when the file could not be read)
    sha256: str | None = None
    #: fmpy's ModelDescription of the checked archive (None when it could not be read)
    model_description: Any = field(default=None, repr=False, compare=False)
    #: the file could not be read as a zip archive at all (missing, not a regular file, no
    #: permission, not a zip): bad input, exit code 2 of `camt check-fmu`
    unreadable: bool = False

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
        notes = sum(f.severity == "note" for f in self.findings)
        counts = f"{errors} errors, {warnings} warnings" + (f", {notes} notes" if notes else "")
        lines.append(f"  => {'fits' if self.ok else 'does not fit'} ({counts})")
        return "\n".join(lines)


def check_fmu(
    path: Path,
    role: str,
    port_map: dict[str, str] | None = None,
    *,
    sha256: str | None = None,
    limits: ArchiveLimits = DEFAULT_LIMITS,
    parameters: dict[str, Any] | None = None,
    probe: dict[str, Any] | None = None,
    triggers: tuple[str, ...] = (),
) -> Report:
    """Check `path` against the `role` contract ("plant" or "controller").

    Never raises for a bad file: an unreadable, unsafe or malformed FMU is a report with an
    error (the archive is inspected by camt.orchestration.safety.fmu_archive before fmpy parses a
    byte of
    it). With `sha256`, an archive with another checksum is an error and nothing else is read.

    `parameters`: the values a run would set, by contract name (mapped through `port_map`)
    or by the FMU's own name: each must be a parameter of the FMU of a kind its type takes
    (errors at port = the scenario's key). `triggers`: the signals a scenario's shift
    requests wait for (an optional output this FMU lacks would never fire). `probe`: the
    initial point of a run (see
    :func:`camt.orchestration.interop.init_probe.initial_point`); when the modelDescription fits,
    the FMU
    is instantiated in a child process and its outputs after initialization are checked.
    """
    if role not in ROLES:
        raise ValueError(f"role must be one of {', '.join(ROLES)}, not {role!r}")
    path = Path(path)
    port_map = port_map or {}
    report = Report(path, role)
    add = report.findings.append
    try:
        info, xml = read_archive(path, limits)
    except FmuArchiveError as exc:
        add(Finding("error", exc.entry, f"not a readable FMU: {exc.message}"))
        report.unreadable = exc.entry is None and exc.message.startswith(_UNREADABLE)
        return report
    report.sha256 = info.sha256
    if sha256 is not None and info.sha256 != sha256.lower():
        add(Finding("error", None, f"SHA-256 {info.sha256}, expected {sha256.lower()}: "
                    "not the FMU that was asked for"))  # fmt: skip
        return report
    md, problem = _parse(xml)
    if problem is not None:
        add(Finding("error", "modelDescription.xml", problem))
        return report
    report.model_description = md
    report.facts["fmiVersion"] = md.fmiVersion
    cs = md.coSimulation
    if cs is None:
        add(Finding("error", None, "no CoSimulation element: model exchange only"))
        return report
    report.facts["modelIdentifier"] = cs.modelIdentifier
    report.facts["sha256"] = info.sha256
    binary = _binary(cs.modelIdentifier, md.fmiVersion)
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", cs.modelIdentifier or ""):
        what = f"modelIdentifier {cs.modelIdentifier!r} is not a C identifier"
        add(Finding("error", None, f"{what}: it names the binary, it must not be a path"))
        return report
    if binary not in info.names:
        add(Finding("error", None, f"no {binary}: the FMU has no binary for this platform"))
    for flag in ("canHandleVariableCommunicationStepSize", "canGetAndSetFMUstate",
                 "canSerializeFMUstate", "needsExecutionTool",
                 "canBeInstantiatedOnlyOncePerProcess"):  # fmt: skip
        report.facts[flag] = getattr(cs, flag, None)
    if getattr(cs, "canBeInstantiatedOnlyOncePerProcess", False):
        add(Finding("warning", None, "canBeInstantiatedOnlyOncePerProcess: one run per process"))

    variables = {v.name: v for v in md.modelVariables}
    inputs, outputs = ROLES[role]
    for key in port_map:
        if key not in CONTRACT_NAMES[role]:
            add(Finding("error", key, f"port map key {key!r} is not a {role} contract port"
                        f"{_suggest(key, CONTRACT_NAMES[role])}"))  # fmt: skip
    targets = Counter(port_map.get(p.name, p.name) for p in (*inputs, *outputs))
    for name, n in targets.items():
        if n > 1:
            ports = [p.name for p in (*inputs, *outputs) if port_map.get(p.name, p.name) == name]
            add(Finding("error", name, f"{n} contract ports map to it ({', '.join(ports)})"))
    shared: dict[tuple, list[str]] = {}
    contract_names = set()
    for port in (*inputs, *outputs):
        name = port_map.get(port.name, port.name)
        contract_names.add(name)
        v = variables.get(name)
        label = port.name if name == port.name else f"{port.name} -> {name}"
        if v is None:
            need = f"{port.causality} {port.type} {port.name!r} [{port.unit or '-'}]"
            if port.required:
                add(Finding("error", label, f"missing: the {role} contract needs {need} "
                            "(map it with a port map)"))  # fmt: skip
            elif port.causality == "output":
                add(Finding("note", label, f"absent: the optional {need} is recorded as "
                            "absent (a NaN column, run.json absent_signals)"))  # fmt: skip
            else:
                add(Finding("note", label, f"absent: the optional {need} is not set"))
            continue
        if v.causality != port.causality:
            add(
                Finding(
                    "error",
                    label,
                    f"causality {v.causality!r}, the contract needs {port.causality!r}",
                )
            )
        if contract_type(v.type) != port.type:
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
        shared.setdefault((v.type, v.valueReference), []).append(label)
    for (type_, vr), labels in shared.items():
        if len(labels) > 1:
            others = ", ".join(labels[1:])
            add(Finding("error", labels[0], f"shares {type_} value reference {vr} with "
                        f"{others}: setting or reading one is the other"))  # fmt: skip
    for name, v in variables.items():
        if name in contract_names:
            continue
        if v.causality == "input":
            add(Finding("warning", name, "input outside the contract: it stays at its start value"))
        elif v.causality == "output":
            report.facts.setdefault("extra outputs", []).append(name)
    missing_parameters = set()
    for port in REQUIRED_PARAMETERS[role]:
        name = port_map.get(port.name, port.name)
        label = port.name if name == port.name else f"{port.name} -> {name}"
        v = variables.get(name)
        if v is None or v.causality != "parameter" or contract_type(v.type) != port.type:
            missing_parameters.add(port.name)
            found = "missing" if v is None else f"{v.causality} {v.type}"
            add(Finding("error", label, f"{found}: the {role} contract needs parameter "
                        f"{port.type} {port.name!r} [{port.unit or '-'}]: the run sets the "
                        "initial operating point through it (map it with a port map)"))  # fmt: skip
    lacking = {p.name for p in outputs if port_map.get(p.name, p.name) not in variables}
    for signal in dict.fromkeys(triggers):
        if signal in lacking:
            add(Finding("error", signal, f"{signal!r} is an optional output the {role} FMU does "
                        "not have (absent, NaN): a shift trigger on it could never fire; "
                        "trigger on a signal it has"))  # fmt: skip
    for key, value in (parameters or {}).items():
        if key in missing_parameters:  # reported above
            continue
        problem = parameter_name_problem(variables, key, value, port_map, path.name)
        if problem is not None:
            add(Finding("error", key, problem))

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
    for problem in _fmpy_problems(xml):
        add(Finding("warning", None, f"fmpy validate: {problem}"))
    if probe is not None and report.ok:
        from camt.orchestration.interop.init_probe import initialization_findings

        found, fact = initialization_findings(path, role, port_map, parameters or {}, probe)
        report.findings += found
        if fact is not None:
            report.facts["after initialization"] = fact
    return report


#: how camt.orchestration.safety.fmu_archive words a file that is no zip archive it could read
_UNREADABLE = ("not a regular file", "cannot read the file", "not a readable zip archive",
               "not a zip archive")  # fmt: skip
CONTRACT_NAMES = {
    role: tuple(p.name for p in ports)
    for role, ports in (("plant", PLANT_PORTS), ("controller", CONTROLLER_PORTS))
}
#: the parameters every FMU in a role must have (the run sets them), by role
REQUIRED_PARAMETERS = {
    role: tuple(p for p in ports if p.causality == "parameter" and p.required)
    for role, ports in (("plant", PLANT_PORTS), ("controller", CONTROLLER_PORTS))
}


def read_port_map(path: Path, where: str) -> dict[str, str]:
    """A port map file (YAML: contract name: FMU name), read by the scenario rules; a missing
    or malformed file is a ScenarioError naming `where` (the key or option that gave it)."""
    from camt.orchestration.scenario.language import ScenarioError, read_yaml, refuse_ambiguous

    try:
        path = Path(path).resolve()
        is_file = path.is_file()
    except (OSError, ValueError) as exc:  # a NUL in the path, a name too long
        raise ScenarioError(where, f"not a usable path: {exc}") from None
    if not is_file:
        raise ScenarioError(where, f"no such port map file: {path}")
    data = read_yaml(path)
    refuse_ambiguous(path, data)
    if not isinstance(data, dict) or not all(
        isinstance(k, str) and isinstance(v, str) for k, v in data.items()
    ):
        raise ScenarioError(str(path), "expected a mapping of contract name: FMU name")
    return dict(data)


def _suggest(name: str, candidates) -> str:
    """ "; did you mean 'x'?" with the closest of `candidates` (difflib), or ""."""
    close = difflib.get_close_matches(name, list(candidates), n=1)
    return f"; did you mean {close[0]!r}?" if close else ""


def parameter_name_problem(
    variables: dict, key: str, value: object, port_map: dict, fmu: str
) -> str | None:
    """Why a scenario cannot set parameter `key` (a contract name, mapped through `port_map`,
    or the FMU's own name) to `value` on the FMU file named `fmu` with `variables` (name →
    fmpy variable); None when it can. The message names the closest parameter of the FMU."""
    name = port_map.get(key, key)
    v = variables.get(name)
    if v is None or v.causality != "parameter":
        own = [n for n, x in variables.items() if x.causality == "parameter"]
        kind = "" if v is None else f" ({name!r} is an {v.causality})"
        mapped = f" (the port map's name for {key!r})" if name != key else ""
        return f"{fmu} has no parameter {name!r}{mapped}{kind}{_suggest(name, own)}"
    problem = parameter_problem(contract_type(v.type), value)
    return None if problem is None else f"{fmu}: {name!r}: {problem}"


def _fmpy_problems(xml: bytes) -> list[str]:
    """What fmpy's validator (`fmpy validate`: schema, variable names, ModelStructure, start
    values, causality/variability, units) says of these modelDescription bytes, read from a
    private folder (the archive's own checks were done by camt.orchestration.safety.fmu_archive)."""
    from fmpy.validation import validate_fmu

    with tempfile.TemporaryDirectory(prefix="camt_md_") as folder:
        (Path(folder) / "modelDescription.xml").write_bytes(xml)
        return list(validate_fmu(folder))


def _binary(model_identifier: str | None, fmi_version: str = "2.0") -> str:
    """The archive entry of the shared library fmpy loads on this platform (FMI 3.0 names
    the folder by the platform tuple, x86_64-linux; FMI 2.0 by linux64)."""
    from fmpy import platform, platform_tuple, sharedLibraryExtension

    folder = platform_tuple if str(fmi_version).startswith("3") else platform
    return f"binaries/{folder}/{model_identifier}{sharedLibraryExtension}"


def _parse(xml: bytes) -> tuple[Any, str | None]:
    """fmpy's ModelDescription of `xml`, or (None, what is wrong with it).

    The bytes are parsed first without entity resolution, DTD or network (a modelDescription
    has no DOCTYPE: one is refused, so fmpy's parser never expands an entity), the root and
    fmiVersion are checked, then fmpy reads and XSD-validates exactly these bytes (from a
    private temporary folder, as the extracted-FMU form it accepts).
    """
    from fmpy import read_model_description
    from fmpy.model_description import ValidationError
    from lxml import etree

    parser = etree.XMLParser(
        resolve_entities=False, no_network=True, load_dtd=False, huge_tree=False
    )
    try:
        root = etree.fromstring(xml, parser)
    except etree.XMLSyntaxError as exc:
        return None, f"not well-formed XML: {exc}"
    except ValueError as exc:  # e.g. an encoding declaration lxml refuses
        return None, f"not readable XML: {exc}"
    docinfo = root.getroottree().docinfo
    if docinfo.doctype or docinfo.internalDTD is not None:
        return None, "declares a DOCTYPE (entities are refused; a modelDescription has none)"
    if root.tag != "fmiModelDescription":
        return None, f"root element <{root.tag}>, expected <fmiModelDescription>"
    version = root.get("fmiVersion")
    if version not in ("2.0", "3.0"):
        shown = "no fmiVersion" if version is None else f"FMI {version}"
        return None, f"{shown}: this master drives FMI 2.0 and 3.0 co-simulation"
    problem = _structure_problem(root) if version == "2.0" else _structure_problem_fmi3(root)
    if problem is not None:
        return None, problem
    with tempfile.TemporaryDirectory(prefix="camt_md_") as folder:
        (Path(folder) / "modelDescription.xml").write_bytes(xml)
        try:
            return read_model_description(folder), None
        except ValidationError as exc:
            problems = "; ".join(exc.problems[:3])
            more = f" (and {len(exc.problems) - 3} more)" if len(exc.problems) > 3 else ""
            return None, f"does not validate against the FMI {version} schema: {problems}{more}"
        except etree.XMLSyntaxError as exc:
            return None, f"not well-formed XML: {exc}"
        except Exception as exc:  # fmpy's own checks past the schema raise bare Exceptions
            kind = "" if type(exc) is Exception else f"{type(exc).__name__}: "
            return None, f"fmpy cannot read it: {kind}{exc}"


_INT32 = (-(2**31), 2**31 - 1)


def parameter_problem(type_: str, value: object) -> str | None:
    """Why `value` cannot be given to a parameter of FMI type `type_` (None: it can).

    The FMU slave converts with float(), int() and bool(); checked here so that nothing is
    converted silently (int(1.7) = 1, float(True) = 1.0) or wrapped (fmi2Integer is 32-bit).
    """
    is_bool = isinstance(value, bool)
    is_number = isinstance(value, int | float) and not is_bool
    if type_ == "Real":
        return None if is_number else f"a Real parameter takes a number, not {value!r}"
    if type_ in ("Integer", "Enumeration"):
        integral = is_number and (isinstance(value, int) or float(value).is_integer())
        if not integral:
            return f"an {type_} parameter takes a whole number, not {value!r}"
        if not _INT32[0] <= int(value) <= _INT32[1]:
            return f"{value!r} does not fit a 32-bit fmi2Integer"
        return None
    if type_ == "Boolean":
        return None if is_bool else f"a Boolean parameter takes true or false, not {value!r}"
    return f"a {type_} parameter cannot be set from a scenario"


def _structure_problem_fmi3(root) -> str | None:
    """FMI 3.0 ModelStructure value references that name no variable (dependencies are by
    value reference in FMI 3, not by index)."""
    known = {v.get("valueReference") for v in root.iterfind("ModelVariables/*")}
    for unknown in root.iterfind("ModelStructure/*"):
        if unknown.get("valueReference") is None:  # not an FMI 3 element: the schema says so
            continue
        where = f"ModelStructure/{unknown.tag}"
        tokens = [unknown.get("valueReference", ""), *(unknown.get("dependencies") or "").split()]
        for token in tokens:
            if token not in known:
                return (f"{where} (line {unknown.sourceline}): {token!r} is not the value "
                        "reference of a variable")  # fmt: skip
    return None


def _structure_problem(root) -> str | None:
    """ModelStructure indices that name no variable (fmpy would fail with an IndexError).

    The schema checks that each index is an unsigned integer, not that it is one of the
    1-based positions of ModelVariables/ScalarVariable; fmpy indexes its list with it."""
    n = len(root.findall("ModelVariables/ScalarVariable"))
    for unknown in root.iterfind("ModelStructure/*/Unknown"):
        where = f"ModelStructure/{unknown.getparent().tag}"
        tokens = [unknown.get("index", ""), *(unknown.get("dependencies") or "").split()]
        for token in tokens:
            digits = token.isascii() and token.isdigit() and len(token) <= 9
            if not digits or not 1 <= int(token) <= n:
                return (f"{where} (line {unknown.sourceline}): {token!r} is not the index of a "
                        f"variable (1..{n})")  # fmt: skip
    return None
