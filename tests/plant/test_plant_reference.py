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

from plant.continuous_reference import ReferencePlant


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
    assert np.max(np.abs(v - v_ref) / np.abs(v_ref)) < 1e-6


def test_peak_jerk_agrees_to_half_percent(shift_run, reference):
    _, samples = reference
    j = shift_run.series("vehicle_jerk")
    j_ref = np.array([s.vehicle_jerk for s in samples])
    peak, peak_ref = np.max(np.abs(j)), np.max(np.abs(j_ref))
    assert peak_ref > 50.0  # the sequence really shifts (a trivial run would pass anything)
    assert abs(peak / peak_ref - 1.0) < 5e-3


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
