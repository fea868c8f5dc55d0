"""The port declaration is the single source of the controller's interface."""

from __future__ import annotations

from types import SimpleNamespace

from camt.controller import (
    INPUT_PORTS,
    OUTPUT_PORTS,
    PARAMETER_PORTS,
    PORTS,
    ControllerInputs,
    ControllerOutputs,
    ShiftController,
    inputs_from_plant,
)

EXPECTED_INPUTS = (
    "motor_speed",
    "motor_current",
    "wheel_speed",
    "output_speed",
    "engaged_gear",
    "sleeve_position",
    "torque_demand",
    "gear_request",
)
EXPECTED_OUTPUTS = (
    "motor_voltage",
    "gear_select",
    "sleeve_force",
    "shift_stage",
    "torque_reference",
    "speed_reference",
)
INTEGERS = {"engaged_gear", "gear_request", "gear_select", "shift_stage"}


def test_names_and_order_are_pinned():
    assert tuple(p.name for p in INPUT_PORTS) == EXPECTED_INPUTS
    assert tuple(p.name for p in OUTPUT_PORTS) == EXPECTED_OUTPUTS
    assert ControllerInputs._fields == EXPECTED_INPUTS
    assert ControllerOutputs._fields == EXPECTED_OUTPUTS
    assert PORTS == INPUT_PORTS + OUTPUT_PORTS + PARAMETER_PORTS


def test_every_parameter_is_a_port_and_round_trips():
    from camt.controller import ControllerParameters
    from camt.controller.ports import parameters_from_ports

    values = {p.name: p.start for p in PARAMETER_PORTS}
    assert parameters_from_ports(values) == ControllerParameters()
    changed = parameters_from_ports({**values, "upshift_wheel_speed_2": 70.0, "auto_shift": 1})
    assert changed.upshift_wheel_speeds == (40.0, 70.0, 85.0) and changed.auto_shift is True
    assert all(p.variability == "fixed" for p in PARAMETER_PORTS)


def test_declarations_are_complete():
    for p in INPUT_PORTS + OUTPUT_PORTS:
        assert p.causality == ("input" if p in INPUT_PORTS else "output")
        assert p.type == ("Integer" if p.name in INTEGERS else "Real")
        assert p.description
        assert isinstance(p.start, int if p.type == "Integer" else float)
        if p.type == "Real":
            assert p.unit, p.name
        assert set(p.depends_on) <= set(EXPECTED_INPUTS)
    for p in OUTPUT_PORTS:
        assert p.depends_on, p.name
    assert not INPUT_PORTS[0].depends_on


def test_output_types_match_the_declaration():
    out = ShiftController().step(
        0.0, 1e-4, ControllerInputs(420.0, 400.0, 33.3, 33.3, 1, 9e-3, 200.0, 0)
    )
    for port, value in zip(OUTPUT_PORTS, out, strict=True):
        assert type(value) is (int if port.type == "Integer" else float), port.name


def test_inputs_from_plant_outputs():
    y = SimpleNamespace(
        motor_speed=1.0,
        motor_current=2.0,
        wheel_speed=3.0,
        output_speed=4.0,
        engaged_gear=1,
        sleeve_position=5e-3,
        vehicle_jerk=99.0,
    )
    assert inputs_from_plant(y, 150.0, 2) == ControllerInputs(1.0, 2.0, 3.0, 4.0, 1, 5e-3, 150.0, 2)
    assert inputs_from_plant(y, 150.0).gear_request == 0
