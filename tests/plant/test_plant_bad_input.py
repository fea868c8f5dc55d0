"""Bad input: a typed error naming what was wrong, and the plant unchanged afterwards."""

from __future__ import annotations

import math

import numpy as np
import pytest

from camt.plant import (
    Plant,
    PlantInputError,
    PlantInputs,
    PlantParameters,
    consistent_initial_state,
)

H = 1e-4


@pytest.fixture
def plant():
    p = PlantParameters()
    init = consistent_initial_state(p, 1, 10.0, 100.0)
    pl = Plant(p, init)
    u = PlantInputs(init.motor_voltage, 1, 0.0, 0.0)
    for k in range(10):
        pl.step(k * H, H, u)
    return pl


def _snapshot(pl: Plant):
    return (pl.time, pl.state.tolist(), pl.sleeve, pl.outputs, pl.energy.as_dict(), len(pl.events))


GOOD = PlantInputs(200.0, 1, 0.0, 0.0)


@pytest.mark.parametrize(
    ("t_offset", "h", "inputs", "message"),
    [
        (0.0, H, GOOD._replace(motor_voltage=math.nan), "motor_voltage = nan"),
        (0.0, H, GOOD._replace(motor_voltage=math.inf), "motor_voltage = inf"),
        (0.0, H, GOOD._replace(sleeve_force=-math.inf), "sleeve_force"),
        (0.0, H, GOOD._replace(sleeve_force=-1.0), "sleeve_force = -1.0 N .* must be >= 0"),
        (0.0, H, GOOD._replace(road_grade=math.nan), "road_grade = nan"),
        (0.0, H, GOOD._replace(road_grade=2.0), "road_grade = 2.0 rad"),
        (0.0, H, GOOD._replace(motor_voltage=400.0), "exceeds the supply"),
        (0.0, H, GOOD._replace(gear_select=5), r"gear_select = 5 .* integer in 0\.\.4"),
        (0.0, H, GOOD._replace(gear_select=-1), "gear_select = -1"),
        (0.0, H, GOOD._replace(gear_select=1.5), "gear_select = 1.5"),
        (0.0, H, GOOD._replace(gear_select=True), "gear_select = True"),
        (0.0, H, GOOD._replace(motor_voltage="200"), "motor_voltage = '200'"),
        (0.0, 0.0, GOOD, "step size h = 0.0"),
        (0.0, -H, GOOD, "step size h = -0.0001"),
        (0.0, math.nan, GOOD, "step size h = nan"),
        (-H, H, GOOD, "goes backwards"),
        (5 * H, H, GOOD, "skips ahead"),
        (math.nan, H, GOOD, "not a finite number"),
        (0.0, H, (1.0, 2.0), "inputs must be PlantInputs"),
    ],
)
def test_rejected_step_names_the_problem_and_leaves_the_plant_unchanged(
    plant, t_offset, h, inputs, message
):
    before = _snapshot(plant)
    with pytest.raises(PlantInputError, match=message):
        plant.step(plant.time + t_offset, h, inputs)
    assert _snapshot(plant) == before
    # and the plant goes on as if nothing happened
    out = plant.step(plant.time, H, GOOD)
    assert math.isfinite(out.vehicle_speed)


def test_integral_float_gear_and_numpy_scalars_are_accepted(plant):
    out = plant.step(plant.time, H, PlantInputs(np.float64(200.0), 1.0, np.float32(0.0), 0))
    assert out.engaged_gear == 1


def test_time_within_round_off_of_the_grid_is_accepted(plant):
    t = plant.time * (1 + 1e-12)
    plant.step(t, H, GOOD)


def test_initial_state_must_be_finite():
    from camt.plant import PlantInitialState, SleeveState

    state = np.zeros(14)
    state[3] = math.nan
    with pytest.raises(PlantInputError, match="finite"):
        Plant(PlantParameters(), PlantInitialState(state, SleeveState()))


def test_get_state_set_state_reproduces_bit_for_bit():
    import json

    from plant_runs import run_scripted

    p = PlantParameters()
    run = run_scripted(p, gears=(2,), seconds=0.15)  # mid-shift: sleeve returning, cone soon
    plant, driver = run.plant, run.driver
    saved = json.loads(json.dumps(plant.get_state()))
    first = []
    y = plant.outputs
    for _ in range(6000):  # through contact, lock and mesh
        y = plant.step(plant.time, H, driver.inputs(plant.time, y))
        first.append(y)
    kinds = [e.kind for e in plant.events]
    assert "lock" in kinds
    plant.set_state(saved)
    driver2 = run_scripted(p, gears=(2,), seconds=0.15).driver
    second = []
    y = plant.outputs
    for _ in range(6000):
        y = plant.step(plant.time, H, driver2.inputs(plant.time, y))
        second.append(y)
    assert first == second
    assert [e.kind for e in plant.events] == kinds


def test_set_state_rejects_garbage():
    plant = Plant(PlantParameters())
    with pytest.raises(PlantInputError, match="not a plant state"):
        plant.set_state({"x": [1.0]})


def test_coupled_state_must_satisfy_the_gear_constraint():
    from camt.plant import PlantInitialState

    p = PlantParameters()
    init = consistent_initial_state(p, 1, 10.0, 0.0)
    bad = init.state.copy()
    bad[2] += 5.0  # ω2 off i·ω3 by 5 rad/s in gear 1
    with pytest.raises(PlantInputError, match="coupled in gear 1 needs sync speed"):
        Plant(p, PlantInitialState(bad, init.sleeve, init.motor_voltage))
