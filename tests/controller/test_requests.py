"""Shift-request rules: nonexistent, same-gear, queued, over-speed, automatic schedule."""

from __future__ import annotations

import pytest
from _controller_plants import MiniDriveline, run

from camt.controller import ControllerInputs, ControllerParameters, ShiftController, Stage
from camt.controller.schedule import scheduled_gear

H = 1e-4


def shifts(ctl):
    return [e.reason for e in ctl.events if e.from_stage == Stage.DRIVING and e.to_stage != 0]


def logged(ctl):
    return [e.reason for e in ctl.events if e.from_stage == e.to_stage]


def steps(ctl, requests, engaged=1, t0=0.0):
    """Step a controller directly with a sequence of gear_request values (plant frozen)."""
    out = []
    for k, req in enumerate(requests):
        out.append(
            ctl.step(
                t0 + k * H, H, ControllerInputs(420.0, 400.0, 33.3, 33.3, engaged, 9e-3, 200.0, req)
            )
        )
    return out


@pytest.mark.parametrize("gear", [5, -1, 99])
def test_nonexistent_gear_is_rejected_and_logged(gear):
    ctl = ShiftController()
    out = steps(ctl, [0, gear, gear, gear])
    assert all(u.shift_stage == Stage.DRIVING for u in out)
    assert logged(ctl) == [f"request for gear {gear} rejected: no such gear (1..4)"]


def test_request_for_the_engaged_gear_is_ignored_and_logged():
    ctl = ShiftController()
    out = steps(ctl, [1, 1, 0, 1])  # two edges to 1: both logged, no shift
    assert all(u.shift_stage == Stage.DRIVING for u in out)
    assert logged(ctl) == ["request for gear 1 ignored: already engaged"] * 2


def test_holding_a_request_is_not_a_new_request():
    ctl = ShiftController()
    trace = run(ctl, MiniDriveline(), 1.5, H, 200.0, lambda t: 2 if t >= 0.05 else 0)
    assert shifts(ctl) == ["shift 1->2 started"]
    assert trace.outputs[-1].shift_stage == Stage.DRIVING
    assert logged(ctl) == []


def test_request_during_a_shift_is_queued_latest_wins():
    ctl = ShiftController()
    plant = MiniDriveline()

    def request(t):
        if t < 0.05:
            return 0
        if t < 0.1:
            return 2
        if t < 0.2:
            return 3  # during the 1->2 shift: queued
        return 4  # replaces the queued 3

    run(ctl, plant, 2.0, H, 200.0, request)
    assert shifts(ctl) == ["shift 1->2 started", "shift 2->4 started"]
    assert logged(ctl) == [
        "request for gear 3 queued until the shift to gear 2 completes",
        "request for gear 4 queued (replaces gear 3) until the shift to gear 2 completes",
    ]
    # the queued shift starts one sample after the first one completes (one stage change
    # per sample)
    done = next(e for e in ctl.events if e.reason.startswith("shift 1->2 complete"))
    start = next(e for e in ctl.events if e.reason == "shift 2->4 started")
    assert start.time - done.time == pytest.approx(H, rel=1e-6)
    assert plant.outputs().engaged_gear == 4


def test_request_for_the_running_target_cancels_the_queue():
    ctl = ShiftController()
    plant = MiniDriveline()
    request = lambda t: 0 if t < 0.05 else 2 if t < 0.1 else 3 if t < 0.2 else 2  # noqa: E731
    run(ctl, plant, 1.5, H, 200.0, request)
    assert shifts(ctl) == ["shift 1->2 started"]
    assert logged(ctl)[-1] == (
        "request for gear 2: the running shift targets it; queued request for gear 3 cancelled"
    )
    assert plant.outputs().engaged_gear == 2


def test_queued_request_for_the_gear_reached_is_ignored():
    ctl = ShiftController()
    # during 1->2: request 3 (queued), then 1 (replaces it) -> after 2 is reached: 2->1 runs
    request = lambda t: 0 if t < 0.05 else 2 if t < 0.1 else 3 if t < 0.2 else 1  # noqa: E731
    plant = MiniDriveline()
    run(ctl, plant, 2.5, H, 200.0, request)
    assert shifts(ctl) == ["shift 1->2 started", "shift 2->1 started"]
    assert plant.outputs().engaged_gear == 1


def test_over_speed_shift_is_rejected():
    # 30 m/s in gear 4: gear 1 would need 12.6·100 = 1260 rad/s at the motor
    ctl = ShiftController()
    out = [
        ctl.step(k * H, H, ControllerInputs(420.0, 0.0, 100.0, 100.0, 4, 9e-3, 0.0, req))
        for k, req in enumerate([0, 1, 1])
    ]
    assert all(u.shift_stage == Stage.DRIVING for u in out)
    assert logged(ctl) == [
        "request for gear 1 rejected: synchronous motor speed 1260 rad/s exceeds "
        "max_motor_speed = 680 rad/s"
    ]


def test_scheduled_gear_hysteresis():
    up, down = (40.0, 60.0, 85.0), (30.0, 45.0, 65.0)
    assert scheduled_gear(1, 39.9, up, down) == 0
    assert scheduled_gear(1, 40.1, up, down) == 2
    assert scheduled_gear(2, 40.1, up, down) == 0  # after the upshift: inside the band
    assert scheduled_gear(2, 30.1, up, down) == 0
    assert scheduled_gear(2, 29.9, up, down) == 1
    assert scheduled_gear(1, 29.9, up, down) == 0  # nothing below gear 1
    assert scheduled_gear(4, 1000.0, up, down) == 0  # nothing above gear 4
    assert scheduled_gear(4, 64.0, up, down) == 3
    assert scheduled_gear(0, 50.0, up, down) == 0  # not in neutral


def test_automatic_schedule_is_off_by_default():
    ctl = ShiftController()
    run(ctl, MiniDriveline(wheel_speed=45.0, road_torque=0.0), 0.3, H, 200.0)
    assert shifts(ctl) == []


def test_automatic_upshift_then_no_downshift_inside_the_band():
    ctl = ShiftController(ControllerParameters(auto_shift=True))
    plant = MiniDriveline(wheel_speed=39.5, road_torque=65.0)
    run(ctl, plant, 1.5, H, 200.0)
    assert shifts(ctl) == ["shift 1->2 started"]
    assert logged(ctl)[0].startswith("automatic schedule requests gear 2 at wheel speed 40")
    assert plant.outputs().engaged_gear == 2
    assert 30.0 < plant.outputs().wheel_speed < 60.0


def test_automatic_downshift_when_decelerating():
    ctl = ShiftController(ControllerParameters(auto_shift=True))
    plant = MiniDriveline(gear=2, wheel_speed=30.5, current=-200.0)
    run(ctl, plant, 1.5, H, -100.0)  # regenerative braking
    assert shifts(ctl) == ["shift 2->1 started"]
    assert plant.outputs().engaged_gear == 1


def test_explicit_request_takes_precedence_over_the_schedule():
    ctl = ShiftController(ControllerParameters(auto_shift=True))
    # wheel speed above the 1->2 threshold, but the driver asks for gear 3 in that sample
    out = [
        ctl.step(k * H, H, ControllerInputs(504.0, 0.0, 41.0, 41.0, 1, 9e-3, 0.0, req))
        for k, req in enumerate([3, 3])
    ]
    assert out[0].shift_stage == Stage.RELEASE
    assert ctl.target_gear == 3
