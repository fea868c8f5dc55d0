"""`camt export-ssp SCENARIO -o system.ssp`: the system as an SSP 1.0 archive that runs the
scenario on its own.

The archive holds SystemStructure.ssd (three components with their connectors — units
included — and the connections), the FMUs under resources/ and the scenario's default
experiment; it is checked against the SSP XSD that fmpy ships. The components:

* `plant`, `controller`: the project's FMUs, wired by the coupling contract (CONNECTIONS);
* `driver`: CamtDriver.fmu, generated from the scenario (orchestration/interop/driver_fmu.py): its
  torque-demand and grade tables and its shift requests by time and by threshold, feeding
  the controller's `torque_demand`, `gear_request` and the plant's `road_grade`, and reading
  the plant outputs its triggers (and a grade over distance) need.

One parameter set per component (resources/plant.ssv, resources/controller.ssv: the
scenario's parameters, the initial operating point, the torque demand at t = 0 as the start
value of the controller's input), both named PARAMETER_SET. SSP 1.0 applies every
ParameterBinding of a component; what the tools here do with them (read from their source,
checked by tests/interop/test_ssp_hosts.py):

* libcosim (`from_ssp_file`) applies the first parameter set of each component by default;
* Ecos (CLI and ecospy) gathers the components' sets by their ParameterSet name and applies
  one only when asked by name (`ecos simulate --parameterSet scenario`, `init(parameter_set=
  "scenario")`); without it the FMUs run on their start values. The sets share one name so
  that one option applies all of them;
* fmu-manipulation-toolbox 2.0's SSP import (alpha) reads Components and Connections only:
  no ParameterBindings, and only connections to the system's own connectors become
  container ports — which Ecos and libcosim reject (both require startElement and
  endElement), so the archive has none. Give its container the values with its own start
  rules and expose the outputs to read with output rules (the test does).
"""

from __future__ import annotations

import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from camt.orchestration.cosim.slaves import ROLES
from camt.orchestration.interop import driver_fmu
from camt.orchestration.interop.conformance import contract_type
from camt.orchestration.running.runner import plant_parameter_values
from camt.orchestration.scenario.language import Scenario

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


#: the name of every component's parameter set (Ecos applies sets by name: one for all)
PARAMETER_SET = "scenario"


def connections(scenario: Scenario) -> list[tuple[str, str, str, str]]:
    """Every connection of the exported system: the driver's to the controller and the plant,
    the coupling contract, and the plant outputs the driver reads."""
    out = list(driver_fmu.CONNECTIONS) + list(CONNECTIONS)
    out += [("plant", n, "driver", n) for n in driver_fmu.tables(scenario).inputs]
    return out


def _q(ns: str, tag: str) -> str:
    return f"{{{ns}}}{tag}"


def _connectors(ports, parent: ET.Element) -> set[str]:
    units = set()
    node = ET.SubElement(parent, _q(SSD, "Connectors"))
    for port in ports:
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


def system_structure(scenario: Scenario, driver_fmu_name: str = "CamtDriver.fmu") -> bytes:
    from camt.fmus.driver_codegen import ports as driver_ports

    root = ET.Element(_q(SSD, "SystemStructureDescription"), version="1.0", name=scenario.name)
    system = ET.SubElement(root, _q(SSD, "System"), name=scenario.name)
    elements = ET.SubElement(system, _q(SSD, "Elements"))
    units: set[str] = set()
    components = [
        ("plant", scenario.plant.fmu.name, (*ROLES["plant"][0], *ROLES["plant"][1]), True),
        ("controller", scenario.controller.fmu.name,
         (*ROLES["controller"][0], *ROLES["controller"][1]), True),
        ("driver", driver_fmu_name, driver_ports(driver_fmu.tables(scenario)), False),
    ]  # fmt: skip
    for role, fmu_name, ports, parameters in components:
        c = ET.SubElement(
            elements, _q(SSD, "Component"), name=role,
            source=f"resources/{fmu_name}", type="application/x-fmu-sharedlibrary",
        )  # fmt: skip
        units |= _connectors(ports, c)
        if parameters:
            bindings = ET.SubElement(c, _q(SSD, "ParameterBindings"))
            ET.SubElement(bindings, _q(SSD, "ParameterBinding"), source=f"resources/{role}.ssv")
    node = ET.SubElement(system, _q(SSD, "Connections"))
    for a, out, b, inp in connections(scenario):
        ET.SubElement(node, _q(SSD, "Connection"), startElement=a, startConnector=out,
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
    import tempfile

    from fmpy import read_model_description

    demand = scenario.torque_demand
    controller_values = dict(scenario.controller.parameters)
    controller_values["torque_demand"] = float(demand if isinstance(demand, float) else demand(0.0))
    plant_values = plant_parameter_values(scenario)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="camt-driver-") as tmp:
        driver = driver_fmu.build(scenario, Path(tmp))
        with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("SystemStructure.ssd", system_structure(scenario, driver.name))
            for role, component, values in (
                ("plant", scenario.plant, plant_values),
                ("controller", scenario.controller, controller_values),
            ):
                md = read_model_description(str(component.fmu))
                # SSP 1.0 knows FMI 2's types: an FMI 3 Float64 is an ssv:Real, Int32 Integer
                types = {v.name: contract_type(v.type) for v in md.modelVariables}
                z.writestr(f"resources/{role}.ssv", parameter_set(PARAMETER_SET, values, types))
                z.write(component.fmu, f"resources/{component.fmu.name}")
            z.write(driver, f"resources/{driver.name}")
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
