"""ShiftController.get_state / set_state: the complete state, JSON-safe, bit-for-bit restart."""

from __future__ import annotations

import json

import pytest

from camt.controller import (
    ControllerInputError,
    ControllerParameters,
    ShiftController,
    inputs_from_plant,
)
from camt.plant import Plant, PlantInputs, PlantParameters, consistent_initial_state

H = 1e-4


def _closed_loop(ctl, plant, steps, start):
    outs = []
    y = plant.outputs
    for k in range(start, start + steps):
        u = ctl.step(k * H, H, inputs_from_plant(y, 200.0, 2 if k >= 100 else 0))
        y = plant.step(k * H, H, PlantInputs(u.motor_voltage, u.gear_select, u.sleeve_force, 0.0))
        outs.append((u, y))
    return outs


def test_save_restore_mid_shift_is_bit_for_bit():
    p = PlantParameters()
    plant = Plant(p, consistent_initial_state(p, 1, 10.0, 200.0))
    ctl = ShiftController(ControllerParameters.from_plant(p))
    _closed_loop(ctl, plant, 2500, 0)  # into the shift (release done, disengaging)
    assert ctl.stage != 0
    saved_ctl = json.loads(json.dumps(ctl.get_state()))
    saved_plant = plant.get_state()
    first = _closed_loop(ctl, plant, 4000, 2500)
    ctl.set_state(saved_ctl)
    plant.set_state(saved_plant)
    second = _closed_loop(ctl, plant, 4000, 2500)
    assert first == second
    assert {u.shift_stage for u, _ in first} >= {3, 4, 5}


def test_fresh_state_round_trips_non_finite_markers():
    ctl = ShiftController()
    state = json.loads(json.dumps(ctl.get_state(), allow_nan=False))  # strict JSON
    other = ShiftController()
    other.set_state(state)
    assert other.get_state() == ctl.get_state()


def test_set_state_rejects_garbage():
    with pytest.raises(ControllerInputError, match="not a controller state"):
        ShiftController().set_state({"_stage": 1})
