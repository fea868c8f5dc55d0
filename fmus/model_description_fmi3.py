"""The FMI 3.0 modelDescription of a native FMU, generated from the component's one port
declaration (``src/plant/ports.py``, ``src/controller/ports.py``) like the FMI 2 one
(:func:`camt.fmus.native_codegen.model_description_xml`), whose helpers it reuses.

Mapping of the declaration onto FMI 3:

- value references are the FMI 2 FMU's (the row of the generated table,
  :func:`camt.fmus.native_codegen.variables_header`); the independent variable FMI 3 requires,
  ``time``, gets the value reference one past the table (``fmi3_functions.c`` reads it so);
- ``Real`` ports are ``<Float64>`` with their unit, ``Integer`` ports ``<Int32>``,
  ``Boolean`` ports ``<Boolean>``; min/max and start as in the FMI 2 description (outputs are
  ``initial="calculated"`` by default and carry no start);
- ``<Output>``: every output, ``dependencies=""``: a native FMU computes its outputs only
  inside ``fmi3DoStep``, so at a communication point no output depends directly on an input
  (the same statement as the FMI 2 FMU's ``feedthrough=False``);
- ``<InitialUnknown>``: every output (initial = calculated), depending on the knowns of
  initialization mode (FMI 3.0 "Model Structure": inputs, variables with initial = exact, the
  independent variable). The initial outputs are built from the parameters (every parameter
  is listed: the declaration does not say which parameter feeds which output) and from the
  inputs the port's ``depends_on`` names (the controller's holding command reads its
  measurements; the plant's initial state reads no input, its ``depends_on`` is empty). Not
  from ``time``: the initial outputs do not change with the start time.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

from . import model_description, native_codegen

#: the FMI 3 element of each port type
FMI3_TYPE = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}
TIME = "time"


def time_value_reference(component: native_codegen.Component) -> int:
    """The value reference of the independent variable: one past the port table."""
    return len(component.ports)


def _typed_attributes(port) -> dict[str, str]:
    attrib = {}
    if port.type == "Real" and port.unit:
        attrib["unit"] = port.unit
    if port.type in ("Real", "Integer"):
        cast = float if port.type == "Real" else int
        if port.minimum is not None:
            attrib["min"] = model_description._fmt(cast(port.minimum))
        if port.maximum is not None:
            attrib["max"] = model_description._fmt(cast(port.maximum))
    if port.causality in ("input", "parameter"):
        start = port.start
        if port.type == "Boolean":
            start = bool(start)
        elif port.type == "Integer":
            start = int(start)
        else:
            start = float(start)
        attrib["start"] = model_description._fmt(start)
    return attrib


def initial_dependencies(component: native_codegen.Component, port) -> list[int]:
    """Value references of the knowns the output `port` depends on in initialization mode."""
    vr = {p.name: k for k, p in enumerate(component.ports)}
    known = {vr[name] for name in port.depends_on}
    known |= {vr[p.name] for p in component.ports if p.causality == "parameter"}
    return sorted(known)


#: the components whose glue fills model.h's do_step_to_event (plant_model.c): their FMI 3
#: FMU may return early from fmi3DoStep at a located event and has an event mode
RETURNS_EARLY = frozenset({"plant"})


def model_description_xml(component: native_codegen.Component, guid: str, version: str) -> bytes:
    """modelDescription.xml (FMI 3.0 co-simulation) of the native FMU of `component`."""
    ports = component.ports
    early = "true" if component.name in RETURNS_EARLY else "false"
    root = ET.Element(
        "fmiModelDescription",
        fmiVersion="3.0",
        modelName=component.model,
        instantiationToken=guid,
        description=component.description,
        author="camt-cosim",
        version=version,
        generationTool="camt-cosim camt.fmus.build_fmi3 (native C core)",
        variableNamingConvention="flat",
    )
    ET.SubElement(
        root,
        "CoSimulation",
        modelIdentifier=component.model,
        needsExecutionTool="false",
        canBeInstantiatedOnlyOncePerProcess="false",
        canGetAndSetFMUState="true",
        canSerializeFMUState="true",
        providesDirectionalDerivatives="false",
        providesAdjointDerivatives="false",
        providesPerElementDependencies="false",
        canHandleVariableCommunicationStepSize="true" if component.variable_step else "false",
        maxOutputDerivativeOrder="0",
        providesIntermediateUpdate="false",
        mightReturnEarlyFromDoStep=early,
        canReturnEarlyAfterIntermediateUpdate="false",
        hasEventMode=early,
        providesEvaluateDiscreteStates="false",
    )
    units = ET.SubElement(root, "UnitDefinitions")
    for unit in sorted({"s"} | {p.unit for p in ports if p.type == "Real" and p.unit}):
        ET.SubElement(units, "Unit", name=unit)
    categories = ET.SubElement(root, "LogCategories")
    for name in native_codegen.LOG_CATEGORIES:
        ET.SubElement(categories, "Category", name=name)
    ET.SubElement(
        root,
        "DefaultExperiment",
        startTime="0.0",
        stopTime="10.0",
        stepSize=model_description._fmt(model_description.DEFAULT_STEP),
    )
    variables = ET.SubElement(root, "ModelVariables")
    time_vr = str(time_value_reference(component))
    ET.SubElement(variables, "Float64", name=TIME, valueReference=time_vr, causality="independent",
                  variability="continuous", description="simulation time", unit="s")  # fmt: skip
    for vr, p in enumerate(ports):
        attrib = {"name": p.name, "valueReference": str(vr), "description": p.description,
                  "causality": p.causality, "variability": p.variability}  # fmt: skip
        attrib.update(_typed_attributes(p))
        ET.SubElement(variables, FMI3_TYPE[p.type], attrib)
    structure = ET.SubElement(root, "ModelStructure")
    outputs = [(vr, p) for vr, p in enumerate(ports) if p.causality == "output"]
    for vr, _ in outputs:
        ET.SubElement(structure, "Output", valueReference=str(vr), dependencies="")
    for vr, p in outputs:
        deps = " ".join(map(str, initial_dependencies(component, p)))
        ET.SubElement(structure, "InitialUnknown", valueReference=str(vr), dependencies=deps)
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)
