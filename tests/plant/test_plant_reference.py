"""The fixed-step plant against a high-accuracy continuous-time integration (scipy).

Both get exactly the same input history (the scripted driver's samples, held for 1 ms); the
reference integrates the nonlinear road load continuously, the sleeve as an ODE, and locates
every mode switch with solve_ivp's event finder. Goals (issue 2): vehicle speed within 1e-6
relative, peak |jerk| within 0.5 %, lock times within one step.
"""

from __future__ import annotations

import numpy as np
import pytest
from plant_runs import SAMPLE, H

from camt.plant.continuous_reference import ReferencePlant


@pytest.fixture(scope="module")
def reference(shift_run, params):
    ref = ReferencePlant(params, shift_run.initial)
    samples = []
    for n, u in enumerate(shift_run.inputs):
        t0, t1 = n * SAMPLE * H, (n + 1) * SAMPLE * H
        times = [(n * SAMPLE + i) * H for i in range(1, SAMPLE + 1)]
        samples += ref.advance(t0, t1, u, times)
    return ref, samples


def test_reference_covers_every_step(shift_run, reference):
    _, samples = reference
    assert len(samples) == len(shift_run.outputs)
    t_plant = shift_run.series("time")
    t_ref = np.array([s.time for s in samples])
    np.testing.assert_allclose(t_ref, t_plant, rtol=0, atol=1e-12)


def test_vehicle_speed_agrees_to_1e6_relative(shift_run, reference):
    _, samples = reference
    v = shift_run.series("vehicle_speed")
    v_ref = np.array([s.vehicle_speed for s in samples])
    error = np.max(np.abs(v - v_ref) / np.abs(v_ref))
    assert error < 1e-6  # the goal
    # what the exact discretization achieves (6.8e-12 measured): tight enough that dropping
    # or flipping the road load's first-order hold (~5e-8) fails
    assert error < 1e-9


def test_peak_jerk_agrees_to_half_percent(shift_run, reference):
    _, samples = reference
    j = shift_run.series("vehicle_jerk")
    j_ref = np.array([s.vehicle_jerk for s in samples])
    peak, peak_ref = np.max(np.abs(j)), np.max(np.abs(j_ref))
    assert peak_ref > 50.0  # the sequence really shifts (a trivial run would pass anything)
    assert abs(peak / peak_ref - 1.0) < 5e-3  # the goal
    # measured 7e-12; dropping ½dT_V/dt from the jerk or the first-order hold moves it ~2e-5
    assert abs(peak / peak_ref - 1.0) < 1e-7
    assert np.max(np.abs(j - j_ref)) < 1e-5 * peak_ref


def test_same_events_and_lock_times_within_one_step(shift_run, reference):
    ref, _ = reference
    plant_events = [(e.kind, e.gear) for e in shift_run.plant.events]
    ref_events = [(e.kind, e.gear) for e in ref.events]
    assert plant_events == ref_events
    kinds = {k for k, _ in plant_events}
    assert {"lock", "mesh", "unmesh", "contact", "dog_release", "neutral"} <= kinds
    for a, b in zip(shift_run.plant.events, ref.events, strict=True):
        assert abs(a.time - b.time) < H, (a, b)
    locks = [
        (a.time, b.time)
        for a, b in zip(shift_run.plant.events, ref.events, strict=True)
        if a.kind == "lock"
    ]
    assert len(locks) == 2


def test_motor_and_sleeve_traces_agree(shift_run, reference):
    _, samples = reference
    for name, scale in (("motor_speed", 1.0), ("motor_current", 1.0), ("sleeve_position", 1e-3)):
        x = shift_run.series(name)
        x_ref = np.array([getattr(s, name) for s in samples])
        assert np.max(np.abs(x - x_ref)) < 1e-6 * max(scale, np.max(np.abs(x_ref))), name


def _replay(params, initial, inputs, h):
    """The reference driven with the plant's per-step inputs; samples at every step end."""
    ref = ReferencePlant(params, initial)
    samples = []
    for k, u in enumerate(inputs):
        samples += ref.advance(k * h, (k + 1) * h, u, [(k + 1) * h])
    return ref, samples


def test_slip_reversal_keeps_the_cone_opposing_the_slip(params):
    """The sleeve at the cone with slip −10 rad/s and a shaft preloaded to T1 = −200 N·m:
    at zero slip the holding torque (~35 N·m) exceeds the static capacity (21 N·m), the lock
    is refused and the slip reverses — and the cone torque must follow it (never feed energy
    into the driveline), then lock and slip out as in the reference."""
    from camt.plant import Plant, PlantInitialState, PlantInputs, SleeveState
    from camt.plant.energy import FLOWS
    from camt.plant.state import PHI1, W1, W2, W3, W4, W5, W6, W7

    p = params
    i = p.total_ratio(2)
    x = np.zeros(14)
    x[[W3, W4, W5, W6, W7]] = 10.0 / p.r_t
    x[W2] = x[W1] = i * x[W3] - 10.0
    x[PHI1] = -200.0 / p.K1
    init = PlantInitialState(x, SleeveState(p.free_fly_gap, 0.0, 2, False, False), 0.0)
    plant = Plant(p, init)
    inputs, cone = [], []
    k_cone = FLOWS.index("cone_slip")
    for k in range(60):
        u = PlantInputs(p.Ke * plant.outputs.motor_speed, 2, 500.0, 0.0)
        inputs.append(u)
        before = plant.energy.flows[k_cone]
        plant.step(k * H, H, u)
        cone.append(plant.energy.flows[k_cone] - before)
    kinds = [e.kind for e in plant.events]
    assert kinds[:3] == ["slip_reversal", "lock", "cone_slip"]
    assert min(cone) >= 0.0  # slip power T_SYN·slip >= 0 at every step
    ref, samples = _replay(p, init, inputs, H)
    assert [(e.kind, e.gear) for e in plant.events] == [(e.kind, e.gear) for e in ref.events]
    for a, b in zip(plant.events, ref.events, strict=True):
        assert abs(a.time - b.time) < 1e-9
    assert plant.outputs.vehicle_speed == pytest.approx(samples[-1].vehicle_speed, rel=1e-9)
    assert plant.outputs.motor_speed == pytest.approx(samples[-1].motor_speed, rel=1e-9)


def test_low_speed_coast_down_in_the_tanh_region(params):
    """Neutral coast from 0.05 m/s: the rolling resistance's tanh is steep here; the road
    load's first-order hold must follow the continuous law (a zero-order hold misses by
    ~2e-6 m/s)."""
    from camt.plant import Plant, PlantInputs, consistent_initial_state

    init = consistent_initial_state(params, 0, 0.05, 0.0, motor_speed=0.0)
    plant = Plant(params, init)
    u = PlantInputs(0.0, 0, 0.0, 0.0)
    inputs, speeds = [], []
    for k in range(400):
        inputs.append(u)
        speeds.append(plant.step(k * H, H, u).vehicle_speed)
    _, samples = _replay(params, init, inputs, H)
    v_ref = np.array([s.vehicle_speed for s in samples])
    assert v_ref[-1] < 0.049  # it does decelerate
    assert np.max(np.abs(np.array(speeds) - v_ref)) < 1e-8
