"""The controller's ports, declared once as data.

:data:`PORTS` is the single declaration the FMU adapter, the SSP connectors, the connection
checks and the docs derive from (STYLE.md rule 2). :class:`ControllerInputs` and
:class:`ControllerOutputs` are NamedTuples whose fields are exactly the input and output port
names in declaration order; a test pins them to :data:`PORTS`.

Required and optional (`Port.required`): a controller FMU must read the measurements and
driver inputs the stage machine needs and publish the plant's commands and `shift_stage`
(the metrics find the shifts by it); `output_speed` (unused here), `torque_reference` and
`speed_reference` (diagnostics) and every parameter (a third party's controller has its own)
are optional.

Timing: the outputs returned by ``ShiftController.step(t, h, inputs)`` are computed from the
inputs measured at t and are meant to be applied by the plant over [t, t + h].
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

from .parameters import ControllerParameters


class Port(NamedTuple):
    """One port, with the FMI 2.0 attributes the modelDescription needs (the same record as
    the plant's, so that one builder and one connection check serve both)."""

    name: str
    causality: str  # "input" | "output" | "parameter"
    type: str  # "Real" | "Integer" | "Boolean"
    unit: str
    description: str
    start: float | int | bool = 0
    #: names of the inputs whose value at t this output's value at t depends on
    depends_on: tuple[str, ...] = ()
    variability: str = "continuous"  # "continuous" | "discrete" | "fixed" | "tunable"
    minimum: float | None = None
    maximum: float | None = None
    #: whether every FMU in this role must have the port (see camt.plant.ports.Port.required): a
    #: missing optional output is recorded as absent (NaN), a missing optional input is not
    #: set, and `camt check-fmu` notes either instead of refusing the FMU
    required: bool = True


# Everything that can move the stage machine; torque_demand only shapes the torque command.
_STAGE_INPUTS = (
    "motor_speed",
    "motor_current",
    "wheel_speed",
    "engaged_gear",
    "sleeve_position",
    "gear_request",
)
_TORQUE_INPUTS = (*_STAGE_INPUTS, "torque_demand")


def _variability(type_: str) -> str:
    return "continuous" if type_ == "Real" else "discrete"


def _in(name: str, type_: str, unit: str, description: str, required: bool = True) -> Port:
    start = 0 if type_ == "Integer" else 0.0
    return Port(name, "input", type_, unit, description, start, (), _variability(type_),
                required=required)  # fmt: skip


def _out(
    name: str, type_: str, unit: str, description: str, depends: tuple[str, ...],
    required: bool = True,
) -> Port:  # fmt: skip
    start = 0 if type_ == "Integer" else 0.0
    return Port(name, "output", type_, unit, description, start, depends, _variability(type_),
                required=required)  # fmt: skip


INPUT_PORTS: tuple[Port, ...] = (
    _in("motor_speed", "Real", "rad/s", "measured motor rotor speed ω1"),
    _in("motor_current", "Real", "A", "measured motor current I"),
    _in("wheel_speed", "Real", "rad/s",
        "measured mean wheel-hub speed (ω4+ω6)/2, filtered to ω_f for the synchronous speed"),
    _in("output_speed", "Real", "rad/s",
        "measured transmission output speed ω3 at differential speed; validated but unused by "
        "this controller (θ3 rings in neutral, PHYSICS.md §3), kept for drop-in controllers",
        required=False),
    _in("engaged_gear", "Integer", "",
        "gear whose dog teeth carry torque, 0 = none (neutral or synchronizing)"),
    _in("sleeve_position", "Real", "m",
        "synchronizer sleeve travel from neutral toward the selected gear (0 … 9e-3)"),
    _in("torque_demand", "Real", "N.m", "driver's motor torque demand"),
    _in("gear_request", "Integer", "",
        "requested gear: a change of value to g >= 1 requests gear g; 0 = no request (hold)"),
)  # fmt: skip

OUTPUT_PORTS: tuple[Port, ...] = (
    _out("motor_voltage", "Real", "V", "motor terminal voltage command, |V| <= V_dc",
         _TORQUE_INPUTS),
    _out("gear_select", "Integer", "",
         "synchronizer command: 0 = pull the sleeve to neutral, g = move it toward gear g",
         _STAGE_INPUTS),
    _out("sleeve_force", "Real", "N",
         "axial actuator force >= 0 (0 = actuator off, the sleeve holds its position)",
         _STAGE_INPUTS),
    _out("shift_stage", "Integer", "",
         "0 driving, 1 torque release, 2 disengage, 3 speed sync, 4 engage, "
         "5 torque reinstatement, -1 fault",
         _STAGE_INPUTS),
    _out("torque_reference", "Real", "N.m",
         "motor torque reference KT·I_ref given to the current loop (after the current limit)",
         _TORQUE_INPUTS, required=False),
    _out("speed_reference", "Real", "rad/s",
         "motor speed reference ω1_ref in stage 3; the measured motor speed otherwise",
         _STAGE_INPUTS, required=False),
)  # fmt: skip


def _parameter_ports() -> tuple[Port, ...]:
    """Every ControllerParameters field as a fixed parameter (tuples as name_1 … name_n)."""
    ports = []
    for f in dataclasses.fields(ControllerParameters):
        meta = f.metadata
        unit = "" if meta["unit"] in ("1", "") else meta["unit"]
        if f.type in ("bool", bool):
            ports.append(Port(f.name, "parameter", "Boolean", "", meta["description"],
                              f.default, (), "fixed", required=False))  # fmt: skip
            continue
        if isinstance(f.default, tuple):
            singular = f.name[:-1] if f.name.endswith("s") else f.name
            for k, value in enumerate(f.default, start=1):
                ports.append(Port(f"{singular}_{k}", "parameter", "Real", unit,
                                  f"{meta['description']} (entry {k})", value, (), "fixed",
                                  meta["minimum"], required=False))  # fmt: skip
            continue
        maximum = meta["maximum"] if math.isfinite(meta["maximum"]) else None
        ports.append(Port(f.name, "parameter", "Real", unit, meta["description"], f.default,
                          (), "fixed", meta["minimum"], maximum, required=False))  # fmt: skip
    return tuple(ports)


PARAMETER_PORTS: tuple[Port, ...] = _parameter_ports()
PORTS: tuple[Port, ...] = INPUT_PORTS + OUTPUT_PORTS + PARAMETER_PORTS


#: the Boolean parameters (an FMU hands them over as 0/1 or True/False)
_BOOLEANS = {f.name for f in dataclasses.fields(ControllerParameters) if f.type in ("bool", bool)}


def parameters_from_ports(values: dict[str, Any]) -> ControllerParameters:
    """ControllerParameters from parameter-port values (name_k entries gathered into tuples)."""
    tuples = {
        f.name: (f.name[:-1] if f.name.endswith("s") else f.name)
        for f in dataclasses.fields(ControllerParameters)
        if isinstance(f.default, tuple)
    }
    overrides: dict[str, Any] = {}
    gathered: dict[str, dict[int, float]] = {name: {} for name in tuples}
    for name, value in values.items():
        for field_name, singular in tuples.items():
            prefix = f"{singular}_"
            if name.startswith(prefix) and name[len(prefix) :].isdigit():
                gathered[field_name][int(name[len(prefix) :])] = value
                break
        else:
            overrides[name] = bool(value) if name in _BOOLEANS else value
    for field_name, entries in gathered.items():
        if entries:
            overrides[field_name] = tuple(entries[k] for k in sorted(entries))
    return ControllerParameters.from_mapping(overrides)


class ControllerInputs(NamedTuple):
    """Inputs of one controller step (units as in :data:`INPUT_PORTS`)."""

    motor_speed: float
    motor_current: float
    wheel_speed: float
    output_speed: float
    engaged_gear: int
    sleeve_position: float
    torque_demand: float
    gear_request: int


class ControllerOutputs(NamedTuple):
    """Outputs of one controller step, applied by the plant over [t, t + h]."""

    motor_voltage: float
    gear_select: int
    sleeve_force: float
    shift_stage: int
    torque_reference: float
    speed_reference: float


def inputs_from_plant(
    plant_outputs: Any, torque_demand: float, gear_request: int = 0
) -> ControllerInputs:
    """Controller inputs from any object with the plant's output attributes (duck-typed).

    Takes motor_speed, motor_current, wheel_speed, output_speed, engaged_gear and
    sleeve_position from `plant_outputs`; `torque_demand` [N·m] and `gear_request` come from
    the scenario.
    """
    o = plant_outputs
    return ControllerInputs(
        o.motor_speed,
        o.motor_current,
        o.wheel_speed,
        o.output_speed,
        o.engaged_gear,
        o.sleeve_position,
        torque_demand,
        gear_request,
    )
