"""Bad input is rejected with a typed error and no state change; stepping is deterministic."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from _controller_plants import MiniDriveline, run

from camt.controller import (
    ControllerError,
    ControllerInputError,
    ControllerInputs,
    ControllerParameters,
    SampleRateWarning,
    ShiftController,
)

H = 1e-4
GOOD = ControllerInputs(420.0, 400.0, 33.3, 33.3, 1, 9e-3, 200.0, 0)
REAL_FIELDS = [
    "motor_speed",
    "motor_current",
    "wheel_speed",
    "output_speed",
    "sleeve_position",
    "torque_demand",
]


def snapshot(ctl):
    """Everything that can change in a step, as comparable values."""
    state = {k: v for k, v in vars(ctl).items() if k not in ("_current", "_speed", "events")}
    for name in ("_current", "_speed"):
        loop = getattr(ctl, name)
        state[name] = tuple(getattr(loop, s) for s in type(loop).__slots__)
    state["events"] = tuple(ctl.events)
    return repr(state)  # repr: NaN-valued fields compare equal, floats exactly (repr round-trips)


def warmed_up():
    """A controller in the middle of a shift (so that every kind of state is non-trivial)."""
    ctl = ShiftController()
    trace = run(ctl, MiniDriveline(), 0.4, H, 200.0, lambda t: 2 if t >= 0.05 else 0)
    return ctl, trace


def assert_rejected_without_change(t, h, inputs, match):
    ctl, trace = warmed_up()
    twin, _ = warmed_up()
    before = snapshot(ctl)
    with pytest.raises(ControllerInputError, match=match) as info:
        ctl.step(t, h, inputs)
    assert isinstance(info.value, ControllerError) and isinstance(info.value, ValueError)
    assert snapshot(ctl) == before
    # and the next good step gives exactly what a controller that never saw it gives
    t_next = 0.4
    y = trace.plant[-1]
    good = ControllerInputs(
        y.motor_speed, y.motor_current, y.wheel_speed, y.output_speed, y.engaged_gear,
        y.sleeve_position, 200.0, 2,
    )  # fmt: skip
    assert ctl.step(t_next, H, good) == twin.step(t_next, H, good)


@pytest.mark.parametrize("field", REAL_FIELDS)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_real_input(field, bad):
    inputs = GOOD._replace(**{field: bad})
    assert_rejected_without_change(0.4, H, inputs, f"input '{field}' = {bad!r}.* is not finite")


@pytest.mark.parametrize(
    ("t", "h", "match"),
    [
        (math.nan, H, r"input 't' = nan s is not finite"),
        (0.4, 0.0, r"step size h = 0.0 s must be > 0"),
        (0.4, -H, r"step size h = -0.0001 s must be > 0"),
        (0.4, math.nan, r"input 'h' = nan s is not finite"),
        (0.4, math.inf, r"input 'h' = inf s is not finite"),
        (0.3, H, r"t = 0.3 s is before the end of the previous step"),
        (0.39995, H, r"time must not go backwards"),
        (0.3999, H, r"before the end of the previous step \(t = 0.3999\d* s \+ h = 0.0001 s"),
    ],
)
def test_bad_time_or_step(t, h, match):
    assert_rejected_without_change(t, h, GOOD, match)


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("engaged_gear", 5, r"'engaged_gear' = 5 is out of range: allowed 0 \(none\) .. 4"),
        ("engaged_gear", -1, r"'engaged_gear' = -1 is out of range"),
        ("engaged_gear", 1.5, r"'engaged_gear' must be an integer, got 1.5"),
        ("engaged_gear", "1", r"'engaged_gear' must be an integer, got '1'"),
        ("engaged_gear", True, r"'engaged_gear' must be an integer, got True"),
        ("gear_request", 2.5, r"'gear_request' must be an integer, got 2.5"),
        ("gear_request", math.nan, r"'gear_request' must be an integer, got nan"),
        ("gear_request", None, r"'gear_request' must be an integer, got None"),
        ("motor_speed", "420", r"'motor_speed' must be a real number in rad/s, got '420'"),
        ("torque_demand", None, r"'torque_demand' must be a real number in N.m"),
        ("sleeve_position", b"1", r"'sleeve_position' must be a real number in m, got b'1'"),
        ("gear_request", False, r"'gear_request' must be an integer, got False"),
    ],
)
def test_bad_typed_input(field, value, match):
    assert_rejected_without_change(0.4, H, GOOD._replace(**{field: value}), match)


@pytest.mark.parametrize("inputs", [GOOD[:7], (*GOOD, 0), None, 3.0, "abc"])
def test_malformed_inputs(inputs):
    assert_rejected_without_change(0.4, H, inputs, r"inputs must be a ControllerInputs")


def test_first_step_may_start_at_any_time_and_equal_time_is_refused():
    ctl = ShiftController()
    ctl.step(-5.0, H, GOOD)
    with pytest.raises(ControllerInputError, match="time must not go backwards"):
        ctl.step(-5.0, H, GOOD)
    ctl.step(-5.0 + H, H, GOOD)
    ctl.step(-4.0, H, GOOD)  # a gap is allowed (the previous output was held longer)


def test_equivalent_numeric_types_are_accepted_and_give_the_same_result():
    a, b = ShiftController(), ShiftController()
    as_numpy = ControllerInputs(
        *(np.float64(v) for v in GOOD[:4]), np.int64(1), np.float64(9e-3), np.float64(200.0), 2.0
    )
    for k in range(3):
        ua = a.step(k * H, H, GOOD._replace(gear_request=2))
        ub = b.step(np.float64(k * H), np.float64(H), as_numpy)
        assert ua == ub
        assert type(ub.gear_select) is int and type(ub.shift_stage) is int
    as_ints = GOOD._replace(motor_speed=420, motor_current=400, torque_demand=200)
    assert ShiftController().step(0.0, H, as_ints) == ShiftController().step(0.0, H, GOOD)


def test_determinism_bit_for_bit():
    def scenario():
        ctl = ShiftController()
        trace = run(ctl, MiniDriveline(), 1.0, H, 200.0, lambda t: 2 if t >= 0.05 else 0)
        return ctl, [tuple(float(v).hex() for v in u) for u in trace.outputs]

    (c1, a), (c2, b) = scenario(), scenario()
    assert a == b
    assert c1.events == c2.events


def test_reset_restores_a_new_controller():
    ctl = ShiftController()
    request = lambda t: 2 if t >= 0.05 else 0  # noqa: E731
    first = run(ctl, MiniDriveline(), 0.8, H, 200.0, request).outputs
    ctl.reset()
    again = run(ctl, MiniDriveline(), 0.8, H, 200.0, request).outputs
    assert first == again
    n = len(ctl.events) // 2
    assert ctl.events[n].reason == "reset"
    assert ctl.events[:n] == ctl.events[n + 1 :]


def test_sample_rate_warning():
    fast = ControllerParameters().max_omega_c_h / ControllerParameters().omega_c  # 0.15 ms
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ctl = ShiftController()
        ctl.step(0.0, H, GOOD)
        ctl.step(H, fast, GOOD)  # ω_c·h = 0.3 exactly: allowed
    with pytest.warns(SampleRateWarning, match=r"omega_c\*h = 0.4 exceeds max_omega_c_h = 0.3"):
        ctl.step(H + fast, 2e-4, GOOD)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ctl.step(H + fast + 2e-4, 2e-4, GOOD)  # once per step-size change, not every step


def test_sample_rate_warning_promoted_to_error_leaves_the_state_unchanged():
    ctl = ShiftController()
    ctl.step(0.0, H, GOOD)
    before = snapshot(ctl)
    with warnings.catch_warnings():
        warnings.simplefilter("error", SampleRateWarning)
        with pytest.raises(SampleRateWarning):
            ctl.step(H, 1e-3, GOOD)
    assert snapshot(ctl) == before


def test_params_must_be_controller_parameters():
    with pytest.raises(TypeError, match="ControllerParameters"):
        ShiftController({"omega_c": 1000.0})  # type: ignore[arg-type]
