"""`camt export-ssp SCENARIO -o system.ssp`: the system as an SSP 1.0 archive.

The archive holds SystemStructure.ssd (the two components with their connectors — units
included — and the connections of the coupling contract), the two FMUs under resources/, one
parameter set per component (resources/plant.ssv, resources/controller.ssv: the scenario's
parameters, the initial operating point, and the driver's constant torque demand as the start
value of the controller's input) and the scenario's default experiment. It is checked against
the SSP XSD that fmpy ships.

SSP 1.0 has no notion of timed events: shift requests and tabulated inputs of the scenario
are not part of the exported system (an SSP host runs it with the torque demand held). The
same values are also bound at system level (resources/parameters.ssv, names prefixed with the
component) for hosts that read system-level parameter sets only. Checked here: the Ecos CLI
runs the archive, but applied neither binding in that test (it ran on the FMUs' start
values) — a follow-up for the interoperability issue.
"""

from __future__ import annotations

import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from .runner import plant_parameter_values
from .scenario import Scenario
from .slaves import ROLES

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
ET.register_namespace("ssd", SSD)
ET.register_namespace("ssc", SSC)
ET.register_namespace("ssv", SSV)

#: SI base-unit exponents (kg, m, s, A, rad) of every unit the port declarations use
BASE_UNITS = {
    "A": {"A": 1},
    "H": {"kg": 1, "m": 2, "s": -2, "A": -2},
    "J": {"kg": 1, "m": 2, "s": -2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "N.m/A": {"kg": 1, "m": 2, "s": -2, "A": -1},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1},
    "Ohm": {"kg": 1, "m": 2, "s": -3, "A": -2},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
    "V.s/rad": {"kg": 1, "m": 2, "s": -2, "A": -1, "rad": -1},
    "kg": {"kg": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "kg/m3": {"kg": 1, "m": -3},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "m/s3": {"m": 1, "s": -3},
    "m2": {"m": 2},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "s": {"s": 1},
}

#: (from component, output) → (to component, input) of the coupling contract
CONNECTIONS = [
    ("controller", n, "plant", n) for n in ("motor_voltage", "gear_select", "sleeve_force")
]
CONNECTIONS += [
    ("plant", n, "controller", n)
    for n in ("motor_speed", "motor_current", "wheel_speed", "output_speed", "engaged_gear",
              "sleeve_position")
]  # fmt: skip


def _q(ns: str, tag: str) -> str:
    return f"{{{ns}}}{tag}"


def _connectors(role: str, parent: ET.Element) -> set[str]:
    units = set()
    node = ET.SubElement(parent, _q(SSD, "Connectors"))
    inputs, outputs = ROLES[role]
    for port in (*inputs, *outputs):
        c = ET.SubElement(node, _q(SSD, "Connector"), name=port.name, kind=port.causality)
        attrib = {"unit": port.unit} if port.type == "Real" and port.unit else {}
        ET.SubElement(c, _q(SSC, port.type), attrib)
        if attrib:
            units.add(port.unit)
    return units


def parameter_set(name: str, values: dict, types: dict[str, str]) -> bytes:
    root = ET.Element(_q(SSV, "ParameterSet"), version="1.0", name=name)
    params = ET.SubElement(root, _q(SSV, "Parameters"))
    for key, value in values.items():
        p = ET.SubElement(params, _q(SSV, "Parameter"), name=key)
        kind = types.get(key, "Real")
        text = ("true" if value else "false") if kind == "Boolean" else repr(value)
        ET.SubElement(p, _q(SSV, kind), value=text if kind != "Integer" else str(int(value)))
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def system_structure(scenario: Scenario) -> bytes:
    root = ET.Element(_q(SSD, "SystemStructureDescription"), version="1.0", name=scenario.name)
    system = ET.SubElement(root, _q(SSD, "System"), name=scenario.name)
    # the same values once more at system level, names prefixed with the component: hosts that
    # apply system-level parameter sets only find them there
    bindings = ET.SubElement(system, _q(SSD, "ParameterBindings"))
    ET.SubElement(bindings, _q(SSD, "ParameterBinding"), source="resources/parameters.ssv")
    elements = ET.SubElement(system, _q(SSD, "Elements"))
    units: set[str] = set()
    for role, component in (("plant", scenario.plant), ("controller", scenario.controller)):
        c = ET.SubElement(
            elements, _q(SSD, "Component"), name=role,
            source=f"resources/{component.fmu.name}", type="application/x-fmu-sharedlibrary",
        )  # fmt: skip
        units |= _connectors(role, c)
        bindings = ET.SubElement(c, _q(SSD, "ParameterBindings"))
        ET.SubElement(bindings, _q(SSD, "ParameterBinding"), source=f"resources/{role}.ssv")
    connections = ET.SubElement(system, _q(SSD, "Connections"))
    for a, out, b, inp in CONNECTIONS:
        ET.SubElement(connections, _q(SSD, "Connection"), startElement=a, startConnector=out,
                      endElement=b, endConnector=inp)  # fmt: skip
    unit_node = ET.SubElement(root, _q(SSD, "Units"))
    for unit in sorted(units):
        u = ET.SubElement(unit_node, _q(SSC, "Unit"), name=unit)
        ET.SubElement(u, _q(SSC, "BaseUnit"), {k: str(v) for k, v in BASE_UNITS[unit].items()})
    ET.SubElement(
        root, _q(SSD, "DefaultExperiment"), startTime="0.0", stopTime=repr(scenario.stop_time)
    )
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def export(scenario: Scenario, out: Path) -> Path:
    """Write the SSP archive for `scenario` to `out`; return it."""
    from fmpy import read_model_description

    demand = scenario.torque_demand
    controller_values = dict(scenario.controller.parameters)
    controller_values["torque_demand"] = float(demand if isinstance(demand, float) else demand(0.0))
    plant_values = plant_parameter_values(scenario)
    out.parent.mkdir(parents=True, exist_ok=True)
    system_values: dict = {}
    system_types: dict[str, str] = {}
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", system_structure(scenario))
        for role, component, values in (
            ("plant", scenario.plant, plant_values),
            ("controller", scenario.controller, controller_values),
        ):
            md = read_model_description(str(component.fmu))
            types = {v.name: v.type for v in md.modelVariables}
            z.writestr(f"resources/{role}.ssv", parameter_set(role, values, types))
            z.write(component.fmu, f"resources/{component.fmu.name}")
            system_values.update({f"{role}.{k}": v for k, v in values.items()})
            system_types.update({f"{role}.{k}": t for k, t in types.items()})
        z.writestr(
            "resources/parameters.ssv", parameter_set("parameters", system_values, system_types)
        )
    return out


def validate(ssp: Path) -> list[str]:
    """Problems of the archive's SystemStructure.ssd and .ssv files against the SSP 1.0 XSD."""
    import fmpy
    from lxml import etree

    schema_dir = Path(fmpy.__file__).parent / "ssp" / "schema"
    ssd_schema = etree.XMLSchema(etree.parse(str(schema_dir / "SystemStructureDescription.xsd")))
    ssv_schema = etree.XMLSchema(
        etree.parse(str(schema_dir / "SystemStructureParameterValues.xsd"))
    )
    problems = []
    with zipfile.ZipFile(ssp) as z:
        for name in z.namelist():
            if name.endswith(".ssd") or name.endswith(".ssv"):
                schema = ssd_schema if name.endswith(".ssd") else ssv_schema
                doc = etree.fromstring(z.read(name))
                if not schema.validate(doc):
                    problems += [f"{name}:{e.line}: {e.message}" for e in schema.error_log]
    return problems
