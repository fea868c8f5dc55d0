"""Synchronizer behaviour: sleeve timing, blocker ring, cone direction and capacity, dog clutch."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from camt.plant import Plant, PlantInputs, consistent_initial_state
from camt.plant import PlantParameters as _PlantParameters
from camt.plant.synchronizer import SleeveModel, SleeveServo, free_fly_frequency

#: The kinematic engagement model's synchronizer (PHYSICS.md §3: timed servos, the dog held
#: while |λ| > dog_release_torque); the force model's (§7, the default) is tested in
#: test_engagement_force.py.
PlantParameters = functools.partial(_PlantParameters, engagement_model=0.0)

H = 1e-4


def _neutral_plant(p, slip=20.0, speed=10.0, target=2):
    """Neutral at `speed` with the motor `slip` rad/s above gear `target`'s synchronous speed."""
    w_sync = p.total_ratio(target) * speed / p.r_t
    init = consistent_initial_state(p, 0, speed, 0.0, motor_speed=w_sync + slip)
    return Plant(p, init)


def _run(plant, u, seconds, torque=0.0):
    """Step with `u`; a voltage of None holds the motor torque at `torque` (V = Ke ω1 + R I)."""
    p = plant.p
    outs = []
    for _ in range(round(seconds / H)):
        if u.motor_voltage is None:
            o = plant.outputs
            v = p.Ke * o.motor_speed + p.R * torque / p.KT + 0.1 * (torque / p.KT - o.motor_current)
            step_u = u._replace(motor_voltage=v)
        else:
            step_u = u
        outs.append(plant.step(plant.time, H, step_u))
    return outs


def test_free_fly_reaches_the_cone_at_t_free_fly():
    p = PlantParameters()
    servo = SleeveServo(p.sleeve_travel, free_fly_frequency(p))
    x, _ = servo.advance(0.0, 0.0, p.t_free_fly)
    assert x == pytest.approx(p.free_fly_gap, rel=1e-12)
    t = servo.crossing(0.0, 0.0, p.free_fly_gap, 1.0)
    assert t == pytest.approx(p.t_free_fly, rel=1e-12)


def test_servo_closed_form_solves_the_ode():
    """x'' = ω²(x_ref − x) − 2ω x' : compare with a fine RK4 integration."""
    servo = SleeveServo(9e-3, 158.0)
    x, v = 1e-3, 0.2
    h, n = 1e-6, 30000
    for _ in range(n):

        def f(x, v):
            return v, servo.omega**2 * (servo.target - x) - 2 * servo.omega * v

        k1 = f(x, v)
        k2 = f(x + h / 2 * k1[0], v + h / 2 * k1[1])
        k3 = f(x + h / 2 * k2[0], v + h / 2 * k2[1])
        k4 = f(x + h * k3[0], v + h * k3[1])
        x += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        v += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    xc, vc = servo.advance(1e-3, 0.2, h * n)
    assert xc == pytest.approx(x, rel=1e-10) and vc == pytest.approx(v, rel=1e-8, abs=1e-12)


def test_hub_and_return_reach_95_percent_in_their_times():
    p = PlantParameters()
    m = SleeveModel(p)
    x, _ = m.hub.advance(p.free_fly_gap, 0.0, p.t_hub)
    assert (x - p.free_fly_gap) / (p.sleeve_travel - p.free_fly_gap) == pytest.approx(
        0.95, abs=1e-9
    )
    x, _ = m.ret.advance(p.sleeve_travel, 0.0, p.t_disengage)
    assert x / p.sleeve_travel == pytest.approx(0.05, abs=1e-9)


def test_sleeve_is_blocked_at_the_cone_until_synchronized():
    p = PlantParameters()
    plant = _neutral_plant(p, slip=30.0)
    outs = _run(plant, PlantInputs(None, 2, 500.0, 0.0), 0.3)
    kinds = [e.kind for e in plant.events]
    assert kinds[:3] == ["contact", "lock", "mesh"]
    contact, lock = plant.events[0].time, plant.events[1].time
    blocked = [o for o in outs if contact + H < o.time < lock]
    assert blocked and all(o.sleeve_position == p.free_fly_gap for o in blocked)
    assert all(o.engaged_gear == 0 for o in blocked)
    # the cone slowed the motor side (30 rad/s at T_c = 17.7 N·m on ~J1+J2)
    expected = 30.0 * (p.J1 + p.J2) / p.cone_torque_dynamic(500.0)
    assert lock - contact == pytest.approx(expected, rel=0.15)
    assert outs[-1].engaged_gear == 2
    assert outs[-1].sleeve_position > 0.99 * p.sleeve_travel


@pytest.mark.parametrize("slip", [25.0, -25.0])
def test_cone_torque_opposes_the_slip(slip):
    p = PlantParameters()
    plant = _neutral_plant(p, slip=slip)
    outs = _run(plant, PlantInputs(None, 2, 500.0, 0.0), 0.05)
    sliding = [
        o for o in outs if o.cone_torque != 0.0 and o.engaged_gear == 0 and o.sync_slip_speed != 0
    ]
    assert sliding
    for o in sliding:
        if abs(o.sync_slip_speed) > 1e-6:
            assert o.cone_torque * o.sync_slip_speed > 0.0  # T_SYN = T_c sgn(slip)
            assert abs(o.cone_torque) == pytest.approx(p.cone_torque_dynamic(500.0))


def test_a_cone_too_weak_for_the_load_cannot_hold_the_speeds_together():
    """20 N·m of motor torque against a 2.1 N·m static capacity (P = 50 N): stick–slip.

    The cone may stick for a moment where the shaft oscillation leaves the required torque
    within its capacity, but then slips out at exactly the capacity, and the teeth never mesh.
    """
    p = PlantParameters()
    plant = _neutral_plant(p, slip=-15.0)  # the motor torque closes the slip after contact
    outs = _run(plant, PlantInputs(None, 2, 50.0, 0.0), 0.1, torque=20.0)
    kinds = [e.kind for e in plant.events]
    assert kinds[0] == "contact"
    assert kinds.count("lock") == kinds.count("cone_slip") >= 1
    for e in plant.events:
        if e.kind == "cone_slip":
            assert abs(e.detail) == pytest.approx(p.cone_torque_static(50.0), rel=1e-9)
    assert all(o.engaged_gear == 0 for o in outs)
    assert outs[-1].sync_slip_speed > 10.0  # driven through: the slip keeps growing


def test_cone_slips_out_when_the_load_exceeds_its_capacity():
    """Locked on the cone (teeth not yet meshed), a torque step beyond μ_S R_C P/sin α unlocks."""
    p = PlantParameters(t_hub=10.0)  # a very slow hub: the teeth stay out for the whole test
    plant = _neutral_plant(p, slip=5.0)
    _run(plant, PlantInputs(None, 2, 500.0, 0.0), 0.06)
    assert [e.kind for e in plant.events][:2] == ["contact", "lock"]
    assert plant.sleeve.cone_locked and not plant.sleeve.meshed
    _run(plant, PlantInputs(None, 2, 500.0, 0.0), 0.02, torque=100.0)  # ≫ 21 N·m capacity
    slips = [e for e in plant.events if e.kind == "cone_slip"]
    assert slips
    assert abs(slips[0].detail) == pytest.approx(p.cone_torque_static(500.0), rel=1e-9)


def test_dog_clutch_cannot_be_pulled_out_under_load():
    p = PlantParameters()
    init = consistent_initial_state(p, 1, 10.0, 150.0)
    plant = Plant(p, init)
    u = PlantInputs(init.motor_voltage, 0, 500.0, 0.0)  # ask for neutral, keep the torque on
    outs = _run(plant, u, 0.1)
    assert all(abs(o.dog_torque) > p.dog_release_torque for o in outs)
    assert all(o.sleeve_position == p.sleeve_travel for o in outs)
    assert all(o.engaged_gear == 1 for o in outs)


def test_actuator_off_freezes_the_sleeve():
    p = PlantParameters()
    plant = _neutral_plant(p)
    _run(plant, PlantInputs(None, 2, 500.0, 0.0), 0.01)
    x = plant.outputs.sleeve_position
    assert 0.0 < x < p.free_fly_gap
    outs = _run(plant, PlantInputs(None, 2, 0.0, 0.0), 0.05)
    assert all(o.sleeve_position == x for o in outs)


def test_selecting_another_gear_goes_through_neutral():
    p = PlantParameters()
    init = consistent_initial_state(p, 2, 10.0, 0.0)
    plant = Plant(p, init)
    outs = _run(plant, PlantInputs(None, 3, 500.0, 0.0), 0.4)
    kinds = [(e.kind, e.gear) for e in plant.events]
    assert kinds.index(("unmesh", 2)) < kinds.index(("neutral", 2)) < kinds.index(("contact", 3))
    assert outs[-1].engaged_gear == 3


def test_sleeve_events_are_located_inside_the_step():
    p = PlantParameters()
    plant = _neutral_plant(p)
    _run(plant, PlantInputs(None, 2, 500.0, 0.0), 0.1)
    contact = plant.events[0]
    assert contact.kind == "contact"
    assert contact.time == pytest.approx(p.t_free_fly, rel=1e-9)  # from neutral at rest
    times = np.array([e.time for e in plant.events])
    assert np.any(np.abs(times / H - np.round(times / H)) > 1e-3)  # not on the grid
