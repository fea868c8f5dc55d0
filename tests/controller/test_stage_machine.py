"""Stage transitions, per-stage commands, timeouts and the fault stage (mini test plant)."""

from __future__ import annotations

import pytest
from _controller_plants import RATIOS, MiniDriveline, run

from camt.controller import ControllerParameters, ShiftController, Stage

H = 1e-4
#: The stage machine of PHYSICS.md §3 on the mini driveline, which has no engagement teeth:
#: issue 15's engagement slip and blocked-engagement pulses off (no torque in stage 4, the
#: speed reference ends at the synchronous speed), and the anti-jerk and the stage-2 hold on
#: the dog torque estimate off; those policies are tested in test_policies.py with the plant.
P = ControllerParameters(engage_slip=0.0, block_detect_time=0.0, anti_jerk_gain=0.0,
                         disengage_torque=0.0)  # fmt: skip


def upshift(t):
    return 2 if t >= 0.05 else 0


def stage_sequence(trace):
    seq = []
    for u in trace.outputs:
        if not seq or seq[-1] != u.shift_stage:
            seq.append(u.shift_stage)
    return seq


def entry_index(trace, stage, occurrence=0):
    found = -1
    for k, u in enumerate(trace.outputs):
        if u.shift_stage == stage and (k == 0 or trace.outputs[k - 1].shift_stage != stage):
            found += 1
            if found == occurrence:
                return k
    raise AssertionError(f"stage {stage} never entered")


@pytest.fixture(scope="module")
def nominal():
    ctl = ShiftController(P)
    plant = MiniDriveline()
    trace = run(ctl, plant, 1.0, H, 200.0, upshift)
    return ctl, plant, trace


def test_upshift_passes_every_stage_in_order(nominal):
    ctl, plant, trace = nominal
    assert stage_sequence(trace) == [0, 1, 2, 3, 4, 5, 0]
    assert [(e.from_stage, e.to_stage) for e in ctl.events] == [
        (0, 1), (1, 2), (2, 3), (3, 4), (4, 5), (5, 0)
    ]  # fmt: skip
    assert plant.outputs().engaged_gear == 2
    assert ctl.last_shift_duration < 1.0
    assert "complete" in ctl.events[-1].reason


def test_stage_durations(nominal):
    ctl, _, _ = nominal
    t = {(e.from_stage, e.to_stage): e.time for e in ctl.events}
    assert t[(0, 1)] == pytest.approx(0.05, abs=1e-12)
    # profile stages last their duration, to the sample
    assert t[(1, 2)] - t[(0, 1)] == pytest.approx(P.t_release, abs=H * 1.0001)
    assert t[(5, 0)] - t[(4, 5)] == pytest.approx(P.t_reinstate, abs=H * 1.0001)
    assert P.t_speed <= t[(3, 4)] - t[(2, 3)] <= P.t_speed + 2 * H
    # the mini plant's sleeve takes 30 ms to neutral; to engage, 30 ms of free fly, the
    # cone (the slip left is < 0.1 rad/s: < 1 ms) and 5.5 mm at 0.3 m/s to the 8.5 mm mark
    assert 0.029 <= t[(2, 3)] - t[(1, 2)] <= 0.0302
    assert 0.0483 <= t[(4, 5)] - t[(3, 4)] <= 0.0495


def test_commands_per_stage(nominal):
    _, _, trace = nominal
    expected = {  # stage: (gear_select, sleeve_force)
        Stage.DRIVING: None,
        Stage.RELEASE: (1, 0.0),
        Stage.DISENGAGE: (0, P.sleeve_force_command),
        Stage.SPEED_SYNC: (0, P.sleeve_force_command),
        Stage.ENGAGE: (2, P.sleeve_force_command),
        Stage.REINSTATE: (2, P.sleeve_force_command),
    }
    for u, y in zip(trace.outputs, trace.plant, strict=True):
        want = expected[u.shift_stage]
        if want is None:
            assert (u.gear_select, u.sleeve_force) == (y.engaged_gear, 0.0)
        else:
            assert (u.gear_select, u.sleeve_force) == want
        if u.shift_stage in (Stage.DISENGAGE, Stage.ENGAGE):
            assert u.torque_reference == 0.0
        if u.shift_stage != Stage.SPEED_SYNC:
            assert u.speed_reference == y.motor_speed
        assert abs(u.motor_voltage) <= P.V_dc


def test_torque_reference_continuous_at_stage_borders(nominal):
    """PHYSICS.md §6 invariant 9: no step in T_ref at any border that reaches the wheels.
    3 -> 4 is the documented exception: the speed loop's holding torque (≈ c_m·ω1 on the
    free motor in neutral) steps to the engage stage's 0."""
    _, _, trace = nominal
    T = [u.torque_reference for u in trace.outputs]
    stages = [u.shift_stage for u in trace.outputs]
    borders = [k for k in range(1, len(T)) if stages[k] != stages[k - 1]]
    assert len(borders) == 6
    for k in borders:
        jump = abs(T[k] - T[k - 1])
        if (stages[k - 1], stages[k]) == (3, 4):
            w1 = trace.plant[k].motor_speed
            assert jump < 2.0 * P.c_m * w1 + 0.5
        else:
            assert jump <= 1e-9, (stages[k - 1], stages[k], jump)


def test_reinstatement_follows_a_changing_demand_continuously():
    """B is the live demand, so the hand-over to driving is continuous even if it changes."""
    ctl = ShiftController(P)
    trace = run(ctl, MiniDriveline(), 1.0, H, lambda t: 200.0 if t < 0.6 else 120.0, upshift)
    k = entry_index(trace, Stage.DRIVING, occurrence=1)
    T = [u.torque_reference for u in trace.outputs]
    assert T[k] == 120.0
    assert abs(T[k] - T[k - 1]) <= 1e-9


def test_speed_sync_reference_profile(nominal):
    _, _, trace = nominal
    k0 = entry_index(trace, Stage.SPEED_SYNC)
    k1 = entry_index(trace, Stage.ENGAGE)
    first = trace.outputs[k0]
    assert first.speed_reference == pytest.approx(trace.plant[k0].motor_speed, abs=1e-9)
    last = trace.outputs[k1 - 1]
    synchronous = RATIOS[1] * trace.plant[k1 - 1].wheel_speed
    assert last.speed_reference == pytest.approx(synchronous, abs=0.05)
    slip = trace.plant[k1].motor_speed - synchronous
    assert abs(slip) < P.sync_slip_tolerance


# ----------------------------------------------------------------- timeouts and faults
def assert_fault_outputs(trace, k_fault):
    for u in trace.outputs[k_fault:]:
        assert u.shift_stage == Stage.FAULT
        assert u.torque_reference == 0.0
        assert u.gear_select == 0
        assert u.sleeve_force == P.sleeve_force_command


def fault_time(ctl):
    faults = [e for e in ctl.events if e.to_stage == Stage.FAULT]
    assert len(faults) == 1
    return faults[0]


def test_sleeve_that_never_reaches_neutral_times_out():
    ctl = ShiftController(P)
    trace = run(ctl, MiniDriveline(stuck_in_gear=True), 1.0, H, 200.0, upshift)
    assert stage_sequence(trace) == [0, 1, 2, -1]
    fault = fault_time(ctl)
    entered = next(e.time for e in ctl.events if e.to_stage == Stage.DISENGAGE)
    assert fault.time - entered == pytest.approx(P.disengage_timeout, abs=1.0001 * H)
    assert fault.from_stage == Stage.DISENGAGE
    assert "sleeve did not reach neutral" in fault.reason and "engaged_gear = 1" in fault.reason
    assert ctl.fault_reason == fault.reason
    assert_fault_outputs(trace, entry_index(trace, Stage.FAULT))


def test_synchronizer_that_never_locks_times_out():
    ctl = ShiftController(P)
    plant = MiniDriveline(never_lock=True)
    trace = run(ctl, plant, 1.2, H, 200.0, upshift)
    assert stage_sequence(trace) == [0, 1, 2, 3, 4, -1]
    fault = fault_time(ctl)
    entered = next(e.time for e in ctl.events if e.to_stage == Stage.ENGAGE)
    assert fault.time - entered == pytest.approx(P.engage_timeout, abs=1.0001 * H)
    assert "gear 2 not engaged" in fault.reason and "sleeve_position = 0.003" in fault.reason
    assert_fault_outputs(trace, entry_index(trace, Stage.FAULT))
    # the safe action worked: the sleeve went back to neutral and stays there
    assert plant.outputs().sleeve_position == 0.0 and plant.outputs().engaged_gear == 0


def test_motor_that_cannot_synchronize_times_out():
    ctl = ShiftController(P)
    trace = run(ctl, MiniDriveline(dead_torque=True), 1.0, H, 200.0, upshift)
    assert stage_sequence(trace) == [0, 1, 2, 3, -1]
    fault = fault_time(ctl)
    entered = next(e.time for e in ctl.events if e.to_stage == Stage.SPEED_SYNC)
    limit = P.t_speed + P.speed_sync_timeout_margin
    assert fault.time - entered == pytest.approx(limit, abs=1.0001 * H)
    assert "not within 2 rad/s" in fault.reason


def test_torque_that_does_not_release_times_out():
    """A stuck current sensor: the measured torque never falls below the tolerance."""
    ctl = ShiftController(P)
    trace = run(
        ctl, MiniDriveline(), 0.6, H, 200.0, upshift,
        sensor=lambda t, y: y._replace(motor_current=400.0),
    )  # fmt: skip
    assert stage_sequence(trace) == [0, 1, -1]
    fault = fault_time(ctl)
    assert fault.time - 0.05 == pytest.approx(
        P.t_release + P.release_timeout_margin, abs=1.0001 * H
    )
    assert "did not fall below 5 N.m" in fault.reason


def test_gear_lost_during_reinstatement_is_a_fault(nominal):
    _, _, trace_ok = nominal
    t5 = trace_ok.t[entry_index(trace_ok, Stage.REINSTATE)]
    ctl = ShiftController(P)

    def drop_gear(t, y):
        return y._replace(engaged_gear=0) if t > t5 + 0.05 else y

    trace = run(ctl, MiniDriveline(), 1.0, H, 200.0, upshift, sensor=drop_gear)
    assert stage_sequence(trace) == [0, 1, 2, 3, 4, 5, -1]
    assert "gear 2 lost" in fault_time(ctl).reason


def test_wrong_gear_engaged_is_a_fault():
    ctl = ShiftController(P)
    trace = run(
        ctl, MiniDriveline(), 1.0, H, 200.0, upshift,
        sensor=lambda t, y: y._replace(engaged_gear=3) if y.engaged_gear == 2 else y,
    )  # fmt: skip
    assert stage_sequence(trace) == [0, 1, 2, 3, 4, -1]
    assert "wrong gear 3 engaged" in fault_time(ctl).reason


def test_fault_persists_until_reset_then_shifts_from_neutral():
    ctl = ShiftController(P)
    plant = MiniDriveline(never_lock=True)
    trace = run(ctl, plant, 1.2, H, 200.0, upshift)
    assert trace.outputs[-1].shift_stage == Stage.FAULT
    # a new request while in fault is rejected and logged
    more = run(ctl, plant, 0.3, H, 200.0, lambda t: 3, start=1.2)
    assert all(u.shift_stage == Stage.FAULT for u in more.outputs)
    assert "rejected: in fault" in ctl.events[-1].reason
    # the cone is repaired; reset() is the way out
    plant.never_lock = False
    ctl.reset()
    assert ctl.stage == Stage.DRIVING and ctl.fault_reason == ""
    assert ctl.events[-1].reason == "reset" and ctl.events[-1].from_stage == Stage.FAULT
    after = run(ctl, plant, 1.0, H, 200.0, lambda t: 2 if t >= 1.6 else 0, start=1.5)
    # in neutral the demand is not applied (it would only race the motor)
    assert after.outputs[0].torque_reference == 0.0
    assert stage_sequence(after) == [0, 3, 4, 5, 0]
    assert "from neutral" in next(e.reason for e in ctl.events if e.time >= 1.6)
    assert plant.outputs().engaged_gear == 2
    assert after.outputs[-1].torque_reference == 200.0
