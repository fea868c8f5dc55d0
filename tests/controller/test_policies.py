"""The controller's in-gear policies of issue 15 with the project's plant: anti-jerk active
damping (PHYSICS.md §8), overspeed protection, and stage 2's hold of the gear; and the
force engagement model (PHYSICS.md §7) driven by the unchanged stage machine."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from camt.controller import ControllerParameters, ShiftController, Stage, inputs_from_plant

plant_pkg = pytest.importorskip("camt.plant")
Plant = plant_pkg.Plant
PlantInputs = plant_pkg.PlantInputs
PlantParameters = plant_pkg.PlantParameters
consistent_initial_state = plant_pkg.consistent_initial_state

H = 1e-4


def _drive(p, ctl_params, gear, speed, demand, requests=(), seconds=0.5, torque0=None):
    """Closed loop; demand(t) [N·m]; requests: (time, gear). Returns (controller, outputs,
    torque references)."""
    init = consistent_initial_state(
        p, gear=gear, vehicle_speed=speed, motor_torque=demand(0.0) if torque0 is None else torque0
    )
    plant = Plant(p, init)
    ctl = ShiftController(ctl_params)
    y = plant.outputs
    outs, refs = [], []
    for k in range(round(seconds / H)):
        t = k * H
        request = 0
        for at, g in requests:
            if t >= at:
                request = g
        u = ctl.step(t, H, inputs_from_plant(y, demand(t), request))
        y = plant.step(t, H, PlantInputs(u.motor_voltage, u.gear_select, u.sleeve_force, 0.0))
        outs.append(y)
        refs.append(u.torque_reference)
    return ctl, outs, refs


def _tip_in(gain: float):
    """A 0 → 150 N·m step of the demand in gear 1 at 10 m/s: the shuffle mode rings."""
    p = PlantParameters()
    params = ControllerParameters.from_plant(p, anti_jerk_gain=gain)
    _, outs, refs = _drive(p, params, 1, 10.0, lambda t: 150.0 if t >= 0.05 else 0.0, seconds=0.6)
    t = np.array([o.time for o in outs])
    j = np.array([o.vehicle_jerk for o in outs])
    ringing = (t >= 0.25) & (t < 0.6)  # after the step's first 0.2 s (two shuffle periods)
    return float(np.sqrt(np.mean(j[ringing] ** 2))), float(np.max(np.abs(j))), refs[-1]


def test_anti_jerk_damps_the_shuffle_ringing_after_a_tip_in():
    rms_off, peak_off, _ = _tip_in(0.0)
    rms_on, peak_on, torque_on = _tip_in(10.0)
    assert rms_off > 1.0  # it rings without the damping: the comparison means something
    assert rms_on <= rms_off / 3.0
    assert peak_on <= peak_off
    # a damper across the shafts: once the ringing is gone the demand is delivered as asked
    assert torque_on == pytest.approx(150.0, abs=1.0)


def test_overspeed_protection_holds_the_motor_below_its_limit():
    """Full demand in gear 1 from 640 rad/s: the torque is cut back toward max_motor_speed,
    and the shuffle swing the cut starts stays within the margin."""
    p = PlantParameters()
    params = ControllerParameters.from_plant(p)
    speed = 640.0 / p.total_ratio(1) * p.r_t
    _, outs, refs = _drive(p, params, 1, speed, lambda t: 200.0, seconds=1.0)
    w = np.array([o.motor_speed for o in outs])
    assert np.max(w) <= params.max_motor_speed
    assert refs[-1] < 50.0  # the demand of 200 N·m is not delivered at the limit
    unprotected = ControllerParameters.from_plant(p, overspeed_gain=0.0)
    _, outs, _ = _drive(p, unprotected, 1, speed, lambda t: 200.0, seconds=1.0)
    assert max(o.motor_speed for o in outs) > params.max_motor_speed  # it would get there


def test_disengage_hold_keeps_the_gear_for_the_hold_time():
    p = PlantParameters(engagement_model=1.0)
    hold = 0.04
    params = ControllerParameters.from_plant(p, t_D=0.02, anti_jerk_gain=10.0,
                                             disengage_hold_time=hold)  # fmt: skip
    ctl, outs, _ = _drive(p, params, 1, 4.0, lambda t: 200.0, requests=((0.05, 2),), seconds=0.4)
    events = [(e.time, e.to_stage) for e in ctl.events]
    t2 = next(t for t, s in events if s == Stage.DISENGAGE)
    gears = [(o.time, o.engaged_gear) for o in outs]
    out_of_gear = next(t for t, g in gears if t > t2 and g == 0)
    assert out_of_gear >= t2 + hold
    assert outs[-1].engaged_gear == 2
    assert Stage.FAULT not in [s for _, s in events]


@functools.cache
def _upshift_td20_run(**ctl):
    """Issue 15's case: 1→2 at t_D = 20 ms, 200 N·m, from 4 m/s, the default (force)
    engagement model, run once per set of controller overrides. Returns the stage events
    [(t, stage)] and the time [s], jerk [m/s³] and acceleration [m/s²] arrays."""
    p = PlantParameters()
    params = ControllerParameters.from_plant(p, t_D=0.02, **ctl)
    ctl_, outs, _ = _drive(p, params, 1, 4.0, lambda t: 200.0, requests=((0.05, 2),),
                           seconds=0.7)  # fmt: skip
    events = [(e.time, e.to_stage) for e in ctl_.events]
    assert Stage.FAULT not in [s for _, s in events]
    assert outs[-1].engaged_gear == 2
    t = np.array([o.time for o in outs])
    jerk = np.array([o.vehicle_jerk for o in outs])
    acceleration = np.array([o.vehicle_acceleration for o in outs])
    return events, t, jerk, acceleration


def _upshift_td20(**ctl):
    """The shift time, the disengage delay (stage 2 to 3), the rms of the jerk over the 0.3 s
    after stage 1 and the peak jerk from the request on [m/s³] of _upshift_td20_run."""
    events, t, jerk, _ = _upshift_td20_run(**ctl)
    start = next(t for t, s in events if s == Stage.RELEASE)
    t2 = next(t for t, s in events if s == Stage.DISENGAGE)
    t3 = next(t for t, s in events if s == Stage.SPEED_SYNC)
    end = next(t for t, s in events if s == Stage.DRIVING and t > start)
    window = (t >= t2) & (t < t2 + 0.3)
    rms = float(np.sqrt(np.mean(jerk[window] ** 2)))
    return end - start, t3 - t2, rms, float(np.max(np.abs(jerk[t > start])))


def test_force_model_upshift_at_t_d_20_ms_is_fast():
    """The sleeve leaves under load instead of waiting ~0.33 s for |λ| < 5 N·m as the
    kinematic model does (0.441 s): with the defaults the shift takes <= 0.25 s (0.157 s
    measured), without the anti-jerk too; with stage 2 damped (disengage_damping) as well
    (0.166 s)."""
    for ctl in ({}, {"anti_jerk_gain": 0.0}, {"disengage_damping": True}):
        shift, _, _, _ = _upshift_td20(**ctl)
        assert shift <= 0.25, ctl


def test_force_model_upshift_disengages_within_40_ms_with_the_defaults():
    """Issue 15's disengage delay: the undamped shafts carry λ through 0 a quarter shuffle
    period (43 ms in gear 1) after the release began, and the sleeve leaves there: stage 2
    takes 39 ms. Damped (disengage_damping), λ creeps out of its twist: 88 ms."""
    _, disengage, _, _ = _upshift_td20()
    assert disengage <= 0.04
    _, damped, _, _ = _upshift_td20(disengage_damping=True)
    assert damped > 0.06


def test_anti_jerk_lowers_the_ringing_after_the_release_at_t_d_20_ms():
    """Issue 15's anti-jerk figure, anti-jerk on (default) vs off, everything else default:
    the rms of the jerk over the 0.3 s after stage 1 falls from 87 to 64 m/s³ (1.36x: the
    new gear's ringing is damped, the release's unwinding is not), the peak from 190 to 179
    m/s³. With stage 2 damped too (disengage_damping): 47 m/s³ (1.85x), peak 108 m/s³, at
    the cost of 49 ms more in stage 2."""
    _, _, rms_on, peak_on = _upshift_td20()
    _, _, rms_off, peak_off = _upshift_td20(anti_jerk_gain=0.0)
    _, _, rms_damped, peak_damped = _upshift_td20(disengage_damping=True)
    assert rms_off > 50.0  # it rings without the damping: the comparison means something
    assert rms_on <= rms_off / 1.3
    assert peak_on <= peak_off
    assert rms_damped <= rms_off / 1.8
    assert peak_damped <= 0.6 * peak_off


def test_no_controller_lowers_the_ringing_3x_with_the_sleeve_out_within_40_ms():
    """Why issue 15's two figures exclude each other. Stage 2 out within 40 ms means the
    vehicle's acceleration falls from a(t2) to the coast value a_c within ~50 ms of the end
    of stage 1 (40 ms, then the hub and tyre modes, ~25 Hz, release the wheels' twist in a
    quarter period), and within the same 0.3 s window it rises again to a_end in the new
    gear. By Cauchy–Schwarz ∫j² ≥ Δa²/T for a change Δa over a time T, whatever the jerk's
    shape, so any controller has rms ≥ √((Δa_r²/0.05 s + Δa_i²/0.25 s)/0.3 s): 42 m/s³,
    about half the undamped 87 m/s³, not a third. (The defaults reach 64 m/s³; the damped
    stage 2 47 m/s³ because it takes 88 ms.)"""
    events, t, _, a = _upshift_td20_run()
    t2 = next(t for t, s in events if s == Stage.DISENGAGE)
    t3 = next(t for t, s in events if s == Stage.SPEED_SYNC)
    t4 = next(t for t, s in events if s == Stage.ENGAGE)
    a2 = float(a[t >= t2][0])
    a_coast = float(np.median(a[(t >= t3) & (t < t4)]))  # neutral: the road load alone
    a_end = float(a[t < t2 + 0.3][-1])
    dr, di = a2 - a_coast, a_end - a_coast
    assert dr > 4.0 and di > 3.0  # the shift's two changes of acceleration [m/s²]
    bound = math.sqrt((dr**2 / 0.05 + di**2 / 0.25) / 0.3)
    _, _, rms_off, _ = _upshift_td20(anti_jerk_gain=0.0)
    _, disengage, rms_on, _ = _upshift_td20()
    assert disengage <= 0.04
    assert rms_on >= bound  # the bound holds for the controller at hand
    assert rms_off / bound < 3.0  # so 3x cannot be reached


@pytest.mark.xfail(strict=True, reason="issue 15's 3x is not reached (1.36x; 1.85x with "
                   "disengage_damping): with stage 2 out within 40 ms no controller can "
                   "(test_no_controller_lowers_the_ringing_3x_with_the_sleeve_out_within_"
                   "40_ms)")  # fmt: skip
def test_anti_jerk_lowers_the_ringing_after_the_release_3x():
    _, _, rms_on, _ = _upshift_td20()
    _, _, rms_off, _ = _upshift_td20(anti_jerk_gain=0.0)
    assert rms_on <= rms_off / 3.0


def _scenario(name: str, plant_parameters=None, **controller):
    """The scenario's monolithic run (controller parameters overridden by `controller`):
    (signals by name, the controller's event reasons)."""
    import dataclasses
    import warnings
    from pathlib import Path

    from camt.orchestration.cosim import master
    from camt.orchestration.running.runner import make_slaves
    from camt.orchestration.scenario.language import load

    root = Path(__file__).resolve().parents[2]
    scenario = load(root / "scenarios" / f"{name}.yaml")
    if plant_parameters:
        pl = scenario.plant
        pl = dataclasses.replace(pl, parameters={**pl.parameters, **plant_parameters})
        scenario = dataclasses.replace(scenario, plant=pl)
    if controller:
        ctl = scenario.controller
        ctl = dataclasses.replace(ctl, parameters={**ctl.parameters, **controller})
        scenario = dataclasses.replace(scenario, controller=ctl)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plant, ctl_slave = make_slaves(scenario, "monolithic")
        result = master.run(scenario, plant, ctl_slave)
    assert result.error is None, result.error
    return {n: result.trace[:, k] for k, n in enumerate(master.SIGNALS)}


def test_tooth_on_tooth_scenario_is_blocked_then_freed_and_engages():
    c = _scenario("tooth_on_tooth_1_2")
    t, state, stage = c["time"], c["engagement_state"], c["shift_stage"]
    blocked = t[state == 1]
    assert blocked.size > 0  # it really met the flat tips
    # detected after 10 ms and freed within 100 ms (11.0 ms measured: the first pulse)
    assert blocked[-1] - blocked[0] <= 0.1
    pulse = (t >= blocked[0]) & (t <= blocked[-1]) & (np.abs(c["torque_reference"]) == 10.0)
    assert np.any(pulse)
    after = t > blocked[-1]
    assert np.any(state[after] == 2) and state[-1] == 3  # indexed, then engaged
    assert c["engaged_gear"][-1] == 2
    assert not np.any(stage == int(Stage.FAULT))


def test_downshift_scenario_stays_below_the_motor_speed_limit():
    c = _scenario("downshift_overspeed_2_1")
    limit = ControllerParameters().max_motor_speed
    assert np.nanmax(c["motor_speed"]) <= limit
    assert np.nanmax(c["motor_speed"]) > limit - 10.0  # it was pressed against the limit
    assert c["engaged_gear"][-1] == 2  # the last request (back to gear 1) was refused


def test_a_block_that_pulses_cannot_free_is_a_fault():
    # flat tips of 8° instead of 0.8° (centred where the sleeve meets them, as before): the
    # residual slip alone frees the 0.8° tips in 12 ms, which the pulses cannot be told from
    c = _scenario("tooth_on_tooth_1_2", {"flat_tip_width": np.radians(8.0)},
                  block_free_torque=1e-9)  # fmt: skip
    stage, state = c["shift_stage"], c["engagement_state"]
    assert np.any(state == 1)
    assert np.any(stage == int(Stage.FAULT))
    t = c["time"]
    fault_at = t[np.argmax(stage == int(Stage.FAULT))]
    first_block = t[np.argmax(state == 1)]
    # three pulses of 10 ms, each after 10 ms of standing still, then the fault
    assert fault_at - first_block == pytest.approx(4 * 0.01 + 3 * 0.01, abs=3e-3)


def _fast_upshift(**ctl):
    p = PlantParameters(engagement_model=1.0)
    params = ControllerParameters.from_plant(p, t_D=0.02, **ctl)
    c, outs, _ = _drive(p, params, 1, 4.0, lambda t: 200.0, requests=((0.05, 2),), seconds=0.5)
    events = [(e.time, e.to_stage) for e in c.events]
    start = next(t for t, s in events if s == Stage.RELEASE)
    end = next(t for t, s in events if s == Stage.DRIVING and t > start)
    peak = max(abs(o.vehicle_jerk) for o in outs if o.time > start)
    return peak, end - start, outs[-1].engaged_gear


def test_waiting_for_a_small_dog_torque_estimate_lowers_the_opening_spike():
    """Pulling at once opens at |λ| ≈ 86 N·m (a jerk spike); waiting until the estimate
    KT·I − c_m ω1 − J_m ω1' is below 50 N·m more than halves the peak; the shift, ~25 ms
    longer, still ends within the issue's 0.25 s."""
    # the anti-jerk off: this is the opening policy alone (the anti-jerk's own figure is
    # test_anti_jerk_lowers_the_ringing_after_the_release_at_t_d_20_ms)
    peak_now, time_now, gear_now = _fast_upshift(disengage_torque=0.0, anti_jerk_gain=0.0)
    peak_wait, time_wait, gear_wait = _fast_upshift(disengage_torque=50.0, anti_jerk_gain=0.0)
    assert gear_now == gear_wait == 2
    assert peak_wait <= 0.5 * peak_now
    assert time_now < time_wait <= 0.25


def _engagement(demand: float, **ctl):
    """A 1→2 at t_D = 0.2 s from 10 m/s under `demand` [N·m]: (stage-3 exit slip from the
    controller's event, the plant's slip ω2 − i·ω3 just before the first flank impact)."""
    import re

    p = PlantParameters()
    params = ControllerParameters.from_plant(p, t_D=0.2, **ctl)
    c, outs, _ = _drive(p, params, 1, 10.0, lambda t: demand, requests=((0.05, 2),),
                        seconds=1.0)  # fmt: skip
    assert outs[-1].engaged_gear == 2
    assert Stage.FAULT not in [e.to_stage for e in c.events]
    synced = next(e.reason for e in c.events if e.to_stage == Stage.ENGAGE)
    slip = float(re.search(r"slip (\S+) rad/s", synced).group(1))
    impact = np.array([o.energy_impact for o in outs])
    first = int(np.flatnonzero(np.diff(impact) > 0)[0])
    return slip, outs[first].sync_slip_speed


@pytest.mark.parametrize("demand", [200.0, -80.0])
def test_engagement_slip_has_the_demands_sign_at_the_flanks(demand):
    """Issue 15 item 3: stage 3 ends with the slip in the window (0, 2·engage_slip) signed as
    the torque demand, and the flanks meet with the slip of that sign (the stage-4 hold);
    without the slip target the 200 N·m case meets them the other way (checked below)."""
    slip, at_contact = _engagement(demand)
    sign = 1.0 if demand > 0 else -1.0
    assert 0.0 < sign * slip < 2.0 * ControllerParameters().engage_slip
    assert sign * at_contact > 0.0
    # too small against the ringing that a damped stage 2 leaves (undamped, the shafts'
    # ringing at the contact has the demand's sign here anyway)
    _, without = _engagement(demand, engage_slip=1.0, disengage_damping=True)
    assert sign * without < 0.0
