"""Closed loop with the real plant: the 1→2 upshift of the paper (200 N·m, t_D = 0.2 s).

Coupling: at t_k = k·h the controller steps first on the plant outputs at t_k; the plant
then integrates [t_k, t_k + h] with the controller outputs held (the loop closes over one
sample, as in the co-simulation).
"""

from __future__ import annotations

from typing import NamedTuple

import pytest

from camt.controller import ControllerParameters, ShiftController, Stage, inputs_from_plant

plant_pkg = pytest.importorskip("camt.plant")
Plant = plant_pkg.Plant
PlantInputs = plant_pkg.PlantInputs
PlantParameters = plant_pkg.PlantParameters
consistent_initial_state = plant_pkg.consistent_initial_state

H = 1e-4
T_DEMAND = 200.0
T_REQUEST = 0.1


class Result(NamedTuple):
    ctl: ShiftController
    peak_jerk: float
    peak_jerk_before_request: float
    max_voltage: float
    max_current: float
    final: object  # plant outputs at the end


def shift(t_D: float, start_gear=1, target=2, speed=10.0, duration=None) -> Result:
    p = PlantParameters()
    plant = Plant(p, consistent_initial_state(p, gear=start_gear, vehicle_speed=speed,
                                              motor_torque=T_DEMAND))  # fmt: skip
    ctl = ShiftController(ControllerParameters.from_plant(p, t_D=t_D))
    y = plant.outputs
    peak = peak_before = v_max = i_max = 0.0
    duration = duration if duration is not None else T_REQUEST + 5 * t_D + 0.6
    for k in range(round(duration / H)):
        t = k * H
        u = ctl.step(t, H, inputs_from_plant(y, T_DEMAND, target if t >= T_REQUEST else 0))
        v_max = max(v_max, abs(u.motor_voltage))
        y = plant.step(t, H, PlantInputs(u.motor_voltage, u.gear_select, u.sleeve_force, 0.0))
        jerk = abs(y.vehicle_jerk)
        peak = max(peak, jerk)
        if t + H <= T_REQUEST:
            peak_before = max(peak_before, jerk)
        i_max = max(i_max, abs(y.motor_current))
    return Result(ctl, peak, peak_before, v_max, i_max, y)


def jerk_estimate(t_D: float, gear: int = 1, torque: float = T_DEMAND) -> float:
    """PHYSICS.md §6 invariant 10: 2.17·T0·i_A/(t_D·r_t·M_eff)."""
    p = PlantParameters()
    m_eff = p.effective_vehicle_inertia(gear) / p.r_t**2
    return 2.17 * torque * p.total_ratio(gear) / (t_D * p.r_t * m_eff)


@pytest.fixture(scope="module")
def nominal() -> Result:
    return shift(0.2)


def test_upshift_completes_in_under_one_second(nominal):
    ctl = nominal.ctl
    # the stage changes (a blocked-engagement pulse is logged within stage 4)
    assert [(e.from_stage, e.to_stage) for e in ctl.events if e.from_stage != e.to_stage] == [
        (0, 1), (1, 2), (2, 3), (3, 4), (4, 5), (5, 0)
    ]  # fmt: skip
    assert ctl.last_shift_duration < 1.0
    assert nominal.final.engaged_gear == 2
    assert ctl.stage == Stage.DRIVING


def test_peak_jerk_matches_the_slow_release_estimate(nominal):
    ratio = nominal.peak_jerk / jerk_estimate(0.2)
    assert 0.95 <= ratio <= 1.30, (nominal.peak_jerk, jerk_estimate(0.2), ratio)


def test_limits_hold_throughout(nominal):
    p = PlantParameters()
    assert nominal.max_voltage <= p.V_dc
    assert nominal.max_current <= p.I_max


def test_no_startup_transient_from_a_consistent_state(nominal):
    """The controller's first sample holds the plant's current: the vehicle only feels the
    slow growth of the drag while it accelerates (|jerk| well below 0.1 m/s³)."""
    assert nominal.peak_jerk_before_request < 0.1


@pytest.fixture(scope="module")
def sweep() -> dict[float, Result]:
    return {t_D: shift(t_D) for t_D in (0.02, 0.4)}


def test_fast_and_slow_shifts_complete(sweep):
    for t_D, r in sweep.items():
        assert r.ctl.fault_reason == "", t_D
        assert r.final.engaged_gear == 2, t_D
        assert r.max_voltage <= PlantParameters().V_dc


def test_peak_jerk_falls_as_the_stage_duration_grows(nominal, sweep):
    """PHYSICS.md invariants 11 and 13: monotone in t_D; 15–60 m/s³ at t_D = 0.4 s."""
    assert sweep[0.02].peak_jerk > nominal.peak_jerk > sweep[0.4].peak_jerk
    assert 15.0 <= sweep[0.4].peak_jerk <= 60.0
