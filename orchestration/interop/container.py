"""`camt export-fmu`: the scenario's system in one co-simulation FMU (fmpy's container FMU).

The container (fmpy.container_fmu, a native FMI 2 binary shipped with fmpy) holds the plant,
the controller and the scenario's driver (CamtDriver.fmu, orchestration/interop/driver_fmu.py: the
torque-demand and grade tables and the shift requests) under `resources/`, steps them at a
fixed internal step and moves the connections (ssp.CONNECTIONS and the driver's) itself, so
that any FMI host runs the scenario with no input file and sees one FMU with

* no inputs (with `driver=False`: inputs `torque_demand` [N·m], `gear_request` [-],
  `road_grade` [rad] instead of the driver);
* outputs: every plant and controller output and the driver's three, under the names of this
  project's trace (master.SIGNALS);
* parameters `plant.<name>` and `controller.<name>` for the scenario's parameters (the
  initial operating point included), with the scenario's values as start values.

Coupling semantics (read from the container's source, checked by
tests/interop/test_container_fmu.py): on each internal step every component steps from t_k
with the inputs it holds, then every connection is copied (Jacobi); inputs set by the host
before `doStep` reach the components directly. Before the components leave initialization
the connections are copied once, plant → controller first, from the outputs the components
compute in initialization mode: the plant's initial outputs reach the controller and its
bumpless holding command reaches the plant — this project's `coupling: jacobi,
initialization: exchange`. The host's communication step must be a multiple of the
scenario's step (the container's internal step).
"""

from __future__ import annotations

import shutil
import tempfile
import uuid
from pathlib import Path

from camt.orchestration.cosim.master import CTL_OUT, EXTERNAL, PLANT_OUT
from camt.orchestration.interop import driver_fmu
from camt.orchestration.interop.conformance import contract_type
from camt.orchestration.interop.ssp import CONNECTIONS
from camt.orchestration.running.runner import ensure_default_fmus, plant_parameter_values
from camt.orchestration.scenario.language import Scenario, ScenarioError

#: the container's inputs: name → (component, the component's input)
INPUTS = {
    "torque_demand": ("controller", "torque_demand"),
    "gear_request": ("controller", "gear_request"),
    "road_grade": ("plant", "road_grade"),
}
assert tuple(INPUTS) == EXTERNAL


def _start_literal(value, kind: str) -> str:
    if kind == "Integer":
        return str(int(value))
    if kind == "Boolean":
        return "true" if value else "false"
    return repr(float(value))


def _parse_start(source):
    """A component variable's start value as a Python number (None when it has none)."""
    start = source.start
    if start is None:
        return None
    kind = contract_type(source.type)
    if kind == "Boolean":
        return start in ("true", "1", True)
    return int(start) if kind == "Integer" else float(start)


def _variable(source, name: str, causality: str, start=None):
    """A container variable shaped after the component variable it maps to."""
    from fmpy.model_description import ModelVariable

    kind = contract_type(source.type)  # an FMI 3 component's Float64 is the container's Real
    v = ModelVariable(
        name=name,
        type=kind,
        causality=causality,
        variability=source.variability if causality != "parameter" else "fixed",
        description=source.description,
    )
    v.unit = getattr(source, "unit", None) or (
        source.declaredType.unit if source.declaredType is not None else None
    )
    if causality == "output":
        v.initial = "calculated" if source.initial == "calculated" else None
    if start is not None:
        v.start = _start_literal(start, kind)
    return v


_JSON_TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}
#: the container's native binaries in fmpy, by FMI 2 platform folder
_BINARIES = {
    "linux64": ("x86_64-linux", "container_fmu.so"),
    "win64": ("x86_64-windows", "container_fmu.dll"),
    "darwin64": ("x86_64-darwin", "container_fmu.dylib"),
}


def system_description(scenario: Scenario, driver: Path | None = None):
    """The container's modelDescription (fmpy ModelDescription) and its configuration
    (the dict written as resources/container.json) for the scenario's system.

    driver: the scenario's CamtDriver.fmu (orchestration/interop/driver_fmu.py) as a third component
    feeding torque_demand, gear_request and road_grade, which are then outputs of the
    container (the scenario runs with no input); None: they are the container's inputs."""
    from fmpy import read_model_description
    from fmpy.model_description import CoSimulation, DefaultExperiment, ModelDescription

    paths = {"plant": scenario.plant.fmu, "controller": scenario.controller.fmu}
    if driver is not None:
        paths["driver"] = Path(driver)
    roles = tuple(paths)
    mds = {role: read_model_description(str(path)) for role, path in paths.items()}
    variables = {role: {v.name: v for v in md.modelVariables} for role, md in mds.items()}

    def component_variable(role: str, port: str):
        port_map = getattr(scenario, role).port_map if role != "driver" else {}
        name = port_map.get(port, port)
        try:
            return variables[role][name]
        except KeyError:
            raise ScenarioError(
                f"{scenario.path}: {role}.fmu", f"{paths[role].name} has no variable {name!r}"
            ) from None

    token = f"{{{uuid.uuid4()}}}"
    md = ModelDescription(
        fmiVersion="2.0",
        modelName=f"CamtSystem_{scenario.name}",
        instantiationToken=token,
        description=f"camt-cosim system FMU (plant + shift controller) of {scenario.name}",
        generationTool="camt-cosim export-fmu (fmpy container FMU)",
        coSimulation=CoSimulation(modelIdentifier="container_fmu"),
        defaultExperiment=DefaultExperiment(
            startTime="0.0", stopTime=repr(scenario.stop_time), stepSize=repr(scenario.step)
        ),
    )
    units = {}
    for component in mds.values():
        for unit in component.unitDefinitions:
            units.setdefault(unit.name, unit)
    md.unitDefinitions = list(units.values())
    config = {
        "containerVersion": "0.1.0",  # the configuration format fmpy 0.3.32's binary reads
        "instantiationToken": token,
        "fixedStepSize": scenario.step,
        "parallelDoStep": False,  # a Python-written FMU shares its host's interpreter: serial steps
        "components": [
            {
                # the container's binary loads FMI 2 and FMI 3 components
                "fmiMajorVersion": str(mds[role].fmiVersion).split(".")[0],
                "name": role,
                "instantiationToken": mds[role].guid,
                "modelIdentifier": mds[role].coSimulation.modelIdentifier,
                "path": paths[role].stem,  # under resources/
            }
            for role in roles
        ],
        "variables": [],
        "connections": [],
    }

    def expose(container_var, role: str, source) -> None:
        # value reference 0 is the container's time; variable k has value reference k + 1
        container_var.valueReference = len(md.modelVariables) + 1
        md.modelVariables.append(container_var)
        entry = {
            "variableType": _JSON_TYPES[contract_type(source.type)],
            "mappings": [[roles.index(role), source.valueReference]],
        }
        if container_var.start is not None:
            entry["start"] = [container_var.start]
        config["variables"].append(entry)

    demand, grade = scenario.torque_demand, scenario.grade
    input_starts = {
        "torque_demand": demand if isinstance(demand, float) else demand(0.0),
        "gear_request": 0,
        "road_grade": grade if isinstance(grade, float) else grade(0.0),
    }
    if driver is None:
        for name, (role, port) in INPUTS.items():
            source = component_variable(role, port)
            expose(_variable(source, name, "input", input_starts[name]), role, source)
    outputs = [("plant", PLANT_OUT), ("controller", CTL_OUT)]
    if driver is not None:
        outputs.append(("driver", EXTERNAL))
    for role, names in outputs:
        for name in names:
            source = component_variable(role, name)
            expose(_variable(source, name, "output"), role, source)
    # every parameter of both components, the scenario's values as start values
    chosen = {"plant": plant_parameter_values(scenario),
              "controller": scenario.controller.parameters}  # fmt: skip
    for role in ("plant", "controller"):
        comp = getattr(scenario, role)
        values = {comp.port_map.get(k, k): v for k, v in chosen[role].items()}
        for key in values:
            component_variable(role, key)  # a scenario parameter the FMU lacks is an error
        for source in mds[role].modelVariables:
            if source.causality == "parameter":
                start = values.get(source.name, _parse_start(source))
                name = f"{role}.{source.name}"
                expose(_variable(source, name, "parameter", start), role, source)
    from fmpy.model_description import Unknown

    # no direct feedthrough: an output at t_k follows from the inputs of earlier steps (the
    # components' own declaration); in initialization every output may depend on everything
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    md.outputs = [Unknown(variable=v, dependencies=[]) for v in outputs]
    md.initialUnknowns = [Unknown(variable=v) for v in outputs if v.initial == "calculated"]
    # plant → controller first: the container copies the connections in this order before
    # the components leave initialization, so the controller's holding command is computed
    # from the plant's initial outputs before it is handed to the plant; the driver's values
    # at t0 (from the plant's initial outputs) before both
    connections = sorted(CONNECTIONS, key=lambda c: c[0] != "plant")
    if driver is not None:
        reads = [("plant", n, "driver", n) for n in driver_fmu.tables(scenario).inputs]
        connections = reads + list(driver_fmu.CONNECTIONS) + connections
    for a, out, b, inp in connections:
        src, dst = component_variable(a, out), component_variable(b, inp)
        config["connections"].append({
            "variableType": _JSON_TYPES[contract_type(src.type)],
            "srcComponent": roles.index(a),
            "dstComponent": roles.index(b),
            "srcValueReferences": [src.valueReference],
            "dstValueReferences": [dst.valueReference],
            "size": 1,
        })  # fmt: skip
    return md, config


def export_system_fmu(scenario: Scenario, out: Path, driver: bool = True) -> Path:
    """Write the scenario's system as one co-simulation FMU at `out`; return the path.

    driver=True: the scenario's driver FMU inside (no inputs: the FMU runs the scenario);
    False: torque_demand, gear_request and road_grade are inputs of the FMU.

    The archive is assembled here rather than by fmpy.container_fmu.cli: fmpy 0.3.32 writes
    FMI 2 connections with the type name "Real" (its binary expects "Float64"), numbers the
    variables from 0 (its binary reserves 0 for time) and zips its own output file into the
    archive. The binary and the modelDescription writer are fmpy's.
    """
    import json
    import zipfile

    import fmpy.container_fmu
    from fmpy.model_description import write_model_description

    ensure_default_fmus(scenario, quiet=True)
    if scenario.plant.fmu.stem == scenario.controller.fmu.stem:
        raise ScenarioError(
            f"{scenario.path}", "plant and controller FMU files must have different names"
        )
    binaries = Path(fmpy.container_fmu.__file__).parent / "binaries"
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="camt-container-") as tmp:
        components = [scenario.plant.fmu, scenario.controller.fmu]
        if driver:
            components.append(driver_fmu.build(scenario, Path(tmp) / "driver"))
        md, config = system_description(scenario, components[2] if driver else None)
        xml = Path(tmp) / "modelDescription.xml"
        write_model_description(md, xml)
        staged = Path(tmp) / "system.fmu"
        with zipfile.ZipFile(staged, "w", zipfile.ZIP_DEFLATED) as z:
            z.write(xml, "modelDescription.xml")
            z.writestr("resources/container.json", json.dumps(config, indent=2))
            for fmu in components:
                with zipfile.ZipFile(fmu) as nested:
                    for item in nested.infolist():
                        if not item.is_dir():
                            z.writestr(f"resources/{fmu.stem}/{item.filename}",
                                       nested.read(item))  # fmt: skip
            for platform, (folder, library) in _BINARIES.items():
                z.write(binaries / folder / library, f"binaries/{platform}/{library}")
        shutil.move(staged, out)
    return out
