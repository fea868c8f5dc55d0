"""PHYSICS.md section 6, the invariants that concern the plant (1–8, 15)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from plant_runs import H, run_scripted

from camt.plant import (
    Plant,
    PlantInputError,
    PlantInputs,
    consistent_initial_state,
    driveline,
    energy,
    road_load,
)
from camt.plant.state import PHI1, PHI2, PHI3, PHI4, PHI5, W2, W3, W4, W5, W6, W7


# ---------------------------------------------------------------- 1–3 energy
def test_1_energy_balance_over_a_shift_sequence(shift_run):
    acc = shift_run.plant.energy
    assert acc.electrical_input > 1e4  # J: a real run, not an idle one
    assert acc.grade_work > 0.0 and acc.road_work > 0.0 and acc.dissipated > 0.0
    assert acc.as_dict()["cone_slip"] > 0.0  # the cone did work
    assert acc.relative_residual < 1e-6


def test_1_stored_energy_is_recomputed_from_the_state(shift_run, params):
    """The account's stored energy is the formula of the final state, not an integral."""
    kinetic, elastic, magnetic = energy.stored_energy(params, shift_run.states[-1])
    assert shift_run.plant.energy.stored == pytest.approx(kinetic + elastic + magnetic, rel=1e-14)


def test_2_ke_not_equal_kt_breaks_the_balance(params):
    bad = params.replace(KT=0.52, allow_ke_kt_mismatch=True)
    run = run_scripted(bad, gears=(2,), seconds=0.3)
    good = run_scripted(params, gears=(2,), seconds=0.3)
    assert good.plant.energy.relative_residual < 1e-9
    assert run.plant.energy.relative_residual > 1e-3


def test_3_every_dissipation_is_nonnegative_pointwise(shift_run):
    flows = np.array(shift_run.flows)
    increments = np.diff(flows, axis=0)
    for name in energy.DISSIPATIONS:
        k = energy.FLOWS.index(name)
        scale = max(1.0, flows[-1, k])
        assert np.min(increments[:, k]) >= -1e-12 * scale, name
    assert shift_run.plant.energy.lock >= 0.0


def test_3_cone_slip_power_nonnegative_for_either_slip_direction(params):
    """An up- and a downshift slip the cone in opposite directions; both dissipate."""
    for gears, offset in (((2,), 8.0), ((2,), -8.0)):
        run = run_scripted(params, gears=gears, seconds=0.8, sync_offset=offset)
        k = energy.FLOWS.index("cone_slip")
        inc = np.diff(np.array(run.flows)[:, k])
        assert inc.max() > 0.0
        assert inc.min() >= -1e-15


# ---------------------------------------------------------------- 4–5 lock
@pytest.mark.parametrize("gear", [1, 2, 3, 4])
def test_4_lock_conserves_momentum_and_books_the_formula(params, gear):
    rng = np.random.default_rng(gear)
    i = params.total_ratio(gear)
    x = rng.normal(size=14) * 50.0
    w3_plus, loss = driveline.lock_momentum(params, x, i)
    J = params.Jeq + i**2 * params.J2
    momentum_before = params.Jeq * x[W3] + i * params.J2 * x[W2]
    assert J * w3_plus == pytest.approx(momentum_before, rel=1e-12)
    # independent: kinetic energy of the two bodies before and after
    before = 0.5 * params.Jeq * x[W3] ** 2 + 0.5 * params.J2 * x[W2] ** 2
    after = 0.5 * J * w3_plus**2
    assert before - after == pytest.approx(loss, rel=1e-12)
    expected = 0.5 * params.J2 * params.Jeq / J * (x[W2] - i * x[W3]) ** 2
    assert loss == pytest.approx(expected, rel=1e-12)
    assert loss >= 0.0


def test_4_lock_with_residual_slip_books_the_loss(params):
    """A cone that touches with slip below the lock tolerance locks at once, booking ΔE_lock."""
    p = params.replace(lock_slip_tolerance=5.0)
    run = run_scripted(p, gears=(2,), seconds=0.8, sync_offset=0.0)
    locks = [e for e in run.plant.events if e.kind == "lock"]
    assert len(locks) == 1 and 0.01 < abs(locks[0].detail) < 5.0
    acc = run.plant.energy
    i = p.total_ratio(2)
    formula = 0.5 * p.J2 * p.Jeq / (p.Jeq + i**2 * p.J2) * locks[0].detail ** 2
    assert acc.lock == pytest.approx(formula, rel=1e-12)  # the slip the plant locked at
    assert abs(acc.residual) < 1e-3 * acc.lock  # a dropped or doubled loss would show
    assert acc.relative_residual < 1e-6


def test_5_spring_torques_continuous_across_lock_and_unmesh(shift_run, params):
    K = {PHI1: params.K1, PHI2: params.K2, PHI3: params.K3, PHI4: params.K4, PHI5: params.K5}
    states = np.array(shift_run.states)
    events = [e for e in shift_run.plant.events if e.kind in ("lock", "unmesh", "mesh")]
    assert len(events) >= 4
    for e in events:
        k = int(e.time / H)  # the step [k h, (k+1) h] holds the event: states[k] is after it
        for j, stiffness in K.items():
            torque = stiffness * states[k - 6 : k + 6, j]
            steps = np.abs(np.diff(torque))
            across = steps[5]  # states[k-1] → states[k]
            neighbours = np.delete(steps, 5)
            assert across <= 3.0 * neighbours.max() + 1e-9, (e.kind, j, across, neighbours.max())


# ---------------------------------------------------------------- 6–8 steady cases
def test_6_equilibrium_on_a_ten_percent_grade(params):
    grade = math.atan(0.10)
    init = consistent_initial_state(params, 1, 10.0, motor_torque=None, road_grade=grade)
    plant = Plant(params, init)
    u = PlantInputs(init.motor_voltage, 1, 0.0, grade)
    acc = []
    for k in range(20000):
        out = plant.step(k * H, H, u)
        acc.append(out.vehicle_acceleration)
    assert out.motor_torque > 35.0  # a real hill hold: 10 % grade needs ~41 N·m in gear 1
    assert np.max(np.abs(acc)) < 1e-6
    assert abs(out.vehicle_speed - 10.0) < 1e-6
    assert abs(out.vehicle_jerk) < 1e-6


def test_7_neutral_coast_down_independent_of_motor_state(params):
    p = params
    traces = []
    for motor_speed, voltage in ((0.0, 0.0), (500.0, 250.0)):
        init = consistent_initial_state(p, 0, 20.0, 0.0, motor_speed=motor_speed)
        plant = Plant(p, init)
        u = PlantInputs(voltage, 0, 0.0, 0.0)
        out_v, out_a, expected = [], [], []
        for k in range(10000):
            out = plant.step(k * H, H, u)
            v = out.vehicle_speed
            T_V = road_load.road_torque(p, v, 0.0)
            w3 = out.output_speed
            expected.append(-p.r_t * (T_V + p.C_T * w3) / (p.M * p.r_t**2 + 2 * p.J4 + p.Jeq))
            out_v.append(v)
            out_a.append(out.vehicle_acceleration)
        assert plant.outputs.engaged_gear == 0
        # the formula is the rigid-body limit; the compliant shafts lag the slowly changing
        # road load by O(compliance · dT_V/dt), a few 1e-6 relative here
        np.testing.assert_allclose(out_a, expected, rtol=1e-5)
        traces.append(np.array(out_v))
    np.testing.assert_allclose(traces[0], traces[1], rtol=1e-13, atol=0)


def test_8_left_right_symmetry(shift_run):
    s = np.array(shift_run.states)
    assert np.max(np.abs(s[:, W4] - s[:, W6])) < 1e-9
    assert np.max(np.abs(s[:, W5] - s[:, W7])) < 1e-9
    assert np.max(np.abs(s[:, PHI2] - s[:, PHI4])) < 1e-12


def test_8_asymmetry_shows(params):
    """Negative control: a stiffer right half shaft breaks the symmetry (the test can fail)."""
    run = run_scripted(params.replace(K4=1.5e4), gears=(2,), seconds=0.3)
    s = np.array(run.states)
    assert np.max(np.abs(s[:, W4] - s[:, W6])) > 1e-3


# ---------------------------------------------------------------- 15 limits
def test_15_voltage_beyond_the_supply_is_rejected(params):
    plant = Plant(params, consistent_initial_state(params, 1, 10.0, 0.0))
    with pytest.raises(PlantInputError, match="V_dc"):
        plant.step(0.0, H, PlantInputs(params.V_dc * 1.001, 1, 0.0, 0.0))
    plant.step(0.0, H, PlantInputs(params.V_dc, 1, 0.0, 0.0))  # the limit itself is allowed


def test_15_scripted_sequence_respects_the_limits(shift_run, params):
    assert np.max(np.abs(shift_run.series("motor_current"))) <= params.I_max
    assert max(abs(u.motor_voltage) for u in shift_run.inputs) <= params.V_dc
