"""The native FMUs' value-reference tables and modelDescription, generated from the one port
declaration per component (``src/plant/ports.py``, ``src/controller/ports.py``) at build time.

Value references are the declaration order of ``PORTS`` (inputs, outputs, parameters), as
they were for the pythonfmu FMUs. Each row of the C table (``camt_<c>_fmu.h``) says where the
FMI layer keeps the value: an input or output index (the cores' ``inputs[]`` / ``outputs[]``
order, which :mod:`camt.native.codegen` generates from the same declaration), or the offset
of a member of the parameter block ``Camt<C>FmuParams`` — the core's parameter struct
``core`` (a port named like a dataclass field, or ``<singular>_<k>`` for entry k of a tuple
field) plus a member for every parameter only the FMU has (the plant's ``initial_*``).
"""

from __future__ import annotations

import hashlib
import math
import uuid
import xml.etree.ElementTree as ET
from dataclasses import dataclass

from . import model_description

_TYPE = {"Real": "CAMT_REAL", "Integer": "CAMT_INTEGER", "Boolean": "CAMT_BOOLEAN"}
_CAUSALITY = {"input": "CAMT_INPUT", "output": "CAMT_OUTPUT", "parameter": "CAMT_PARAMETER"}
_VARIABILITY = {"continuous": "CAMT_CONTINUOUS", "discrete": "CAMT_DISCRETE",
                "fixed": "CAMT_FIXED", "tunable": "CAMT_TUNABLE"}  # fmt: skip
LOG_CATEGORIES = ("logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal",
                  "logAll")  # fmt: skip


@dataclass(frozen=True)
class Component:
    """What the generator needs to know of one component."""

    name: str  # "plant" | "controller" (camt.native's component name)
    model: str  # the FMU's model identifier
    description: str
    variable_step: bool  # canHandleVariableCommunicationStepSize

    @property
    def ports(self):
        if self.name == "plant":
            from camt.plant.ports import PORTS
        else:
            from camt.controller.ports import PORTS
        return PORTS

    @property
    def struct(self) -> str:
        return f"Camt{self.name.capitalize()}FmuParams"


@dataclass(frozen=True)
class Member:
    """Where a parameter lives in the parameter block."""

    expression: str  # C member designator inside the block, e.g. core.gear_ratios[1]
    storage: str  # "CAMT_STORE_DOUBLE" | "CAMT_STORE_INT"
    extra: str | None = None  # the C declaration of a member only the FMU has


def parameter_members(component: Component) -> dict[str, Member]:
    """Port name → member of the parameter block, for every parameter port."""
    from camt.native.codegen import param_fields

    fields = {f.name: f for f in param_fields(component.name)}
    tuples = {}
    for f in fields.values():
        if f.kind == "tuple":
            singular = f.name[:-1] if f.name.endswith("s") else f.name
            for k in range(len(f.default)):
                tuples[f"{singular}_{k + 1}"] = f"core.{f.name}[{k}]"
    members = {}
    for port in component.ports:
        if port.causality != "parameter":
            continue
        f = fields.get(port.name)
        if f is not None and f.kind != "tuple":
            storage = "CAMT_STORE_INT" if f.kind == "bool" else "CAMT_STORE_DOUBLE"
            members[port.name] = Member(f"core.{port.name}", storage)
        elif port.name in tuples:
            members[port.name] = Member(tuples[port.name], "CAMT_STORE_DOUBLE")
        else:  # a parameter of the FMU only: a member of its own
            ctype = "double" if port.type == "Real" else "int"
            storage = "CAMT_STORE_DOUBLE" if port.type == "Real" else "CAMT_STORE_INT"
            members[port.name] = Member(port.name, storage, f"{ctype} {port.name};")
    return members


def _c_double(value) -> str:
    if value is None:
        return "0.0"
    value = float(value)
    if math.isinf(value):
        return "INFINITY" if value > 0 else "-INFINITY"
    return repr(value)


def _bound(value, default: str) -> str:
    return default if value is None else _c_double(value)


def make_guid(component: Component, version: str, sources: dict[str, bytes]) -> str:
    """A GUID that changes whenever the declaration, the version or a source file does (an
    FMU state or a modelDescription of another build is then refused)."""
    h = hashlib.sha256()
    h.update(f"{component.model}\0{version}\0{component.variable_step}\0".encode())
    h.update(repr(tuple(component.ports)).encode())
    for name in sorted(sources):
        h.update(name.encode() + b"\0" + sources[name] + b"\0")
    return "{" + str(uuid.UUID(bytes=h.digest()[:16], version=4)) + "}"


def variables_header(component: Component, guid: str) -> str:
    """The text of ``camt_<c>_fmu.h``: the parameter block, the value-reference table."""
    c = component.name
    upper = c.upper()
    members = parameter_members(component)
    extras = [m.extra for m in members.values() if m.extra]
    inputs = [p.name for p in component.ports if p.causality == "input"]
    outputs = [p.name for p in component.ports if p.causality == "output"]
    lines = [
        f"/* Generated by camt.fmus.native_codegen from src/{c}/ports.py for "
        f"{component.model}.fmu.",
        " * Do not edit: the build regenerates it. Value reference = row of the table. */",
        f"#ifndef CAMT_{upper}_FMU_H",
        f"#define CAMT_{upper}_FMU_H",
        "",
        "#include <math.h>",
        "#include <stddef.h>",
        "",
        '#include "model.h"',
        f'#include "camt_{c}_ports.h"',
        "",
        f'#define CAMT_{upper}_FMU_MODEL_IDENTIFIER "{component.model}"',
        f'#define CAMT_{upper}_FMU_GUID "{guid}"',
        f"#define CAMT_{upper}_FMU_VARIABLE_STEP {int(component.variable_step)}",
        f"#define CAMT_{upper}_FMU_N_VARIABLES {len(component.ports)}",
        "",
        "/* The parameters of the FMU: the core's struct and those only the FMU has. */",
        "typedef struct {",
        f"    Camt{c.capitalize()}Params core;",
        *(f"    {e}" for e in extras),
        f"}} {component.struct};",
        "",
        f"static const CamtVariable camt_{c}_fmu_variables[CAMT_{upper}_FMU_N_VARIABLES] = {{",
    ]
    for vr, p in enumerate(component.ports):
        if p.causality == "input":
            index, offset, storage = inputs.index(p.name), "0", "CAMT_STORE_NONE"
        elif p.causality == "output":
            index, offset, storage = outputs.index(p.name), "0", "CAMT_STORE_NONE"
        else:
            m = members[p.name]
            index, offset, storage = -1, f"offsetof({component.struct}, {m.expression})", m.storage
        start = float(p.start) if not isinstance(p.start, bool) else float(int(p.start))
        lines.append(
            f'    /* {vr} */ {{"{p.name}", {_TYPE[p.type]}, {_CAUSALITY[p.causality]}, '
            f"{_VARIABILITY[p.variability]}, {storage}, {index}, {offset}, "
            f"{_bound(p.minimum, '-INFINITY')}, {_bound(p.maximum, 'INFINITY')}, "
            f"{_c_double(start)}}},"
        )
    lines += ["};", "", f"#endif /* CAMT_{upper}_FMU_H */", ""]
    # the cores index inputs/outputs in the same order: a mismatch is a generator bug
    from camt.native.codegen import ports_header

    header = ports_header(c)
    for k, name in enumerate(inputs):
        assert f"_IN_{name.upper()} = {k}," in header, name
    for k, name in enumerate(outputs):
        assert f"_OUT_{name.upper()} = {k}," in header, name
    return "\n".join(lines)


def model_description_xml(
    component: Component, guid: str, version: str, source_files: list[str]
) -> bytes:
    """modelDescription.xml of the native FMU, completed from the port declaration."""
    root = ET.Element(
        "fmiModelDescription",
        fmiVersion="2.0",
        modelName=component.model,
        guid=guid,
        description=component.description,
        author="camt-cosim",
        version=version,
        generationTool="camt-cosim camt.fmus.build (native C core)",
        variableNamingConvention="flat",
        numberOfEventIndicators="0",
    )
    cs = ET.SubElement(
        root,
        "CoSimulation",
        modelIdentifier=component.model,
        needsExecutionTool="false",
        canHandleVariableCommunicationStepSize="true" if component.variable_step else "false",
        canInterpolateInputs="false",
        maxOutputDerivativeOrder="0",
        canRunAsynchronuously="false",
        canBeInstantiatedOnlyOncePerProcess="false",
        canNotUseMemoryManagementFunctions="false",
        canGetAndSetFMUstate="true",
        canSerializeFMUstate="true",
        providesDirectionalDerivative="false",
    )
    files = ET.SubElement(cs, "SourceFiles")
    for name in source_files:
        ET.SubElement(files, "File", name=name)
    categories = ET.SubElement(root, "LogCategories")
    for name in LOG_CATEGORIES:
        ET.SubElement(categories, "Category", name=name)
    variables = ET.SubElement(root, "ModelVariables")
    for vr, p in enumerate(component.ports):
        sv = ET.SubElement(variables, "ScalarVariable", name=p.name, valueReference=str(vr),
                           causality=p.causality)  # fmt: skip
        ET.SubElement(sv, p.type)
    xml = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
    return model_description.complete(xml, component.ports, version, feedthrough=False)


def build_description_xml(component: Component, source_files: list[str]) -> bytes:
    """sources/buildDescription.xml (the FMI 3 build description; FMI 2 tools read the
    modelDescription's SourceFiles, FMI 3-aware tools this)."""
    root = ET.Element("fmiBuildDescription", fmiVersion="3.0")
    bc = ET.SubElement(root, "BuildConfiguration", modelIdentifier=component.model)
    fs = ET.SubElement(bc, "SourceFileSet", language="C99")
    for name in source_files:
        ET.SubElement(fs, "SourceFile", name=name)
    ET.SubElement(bc, "Library", name="m")
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)
