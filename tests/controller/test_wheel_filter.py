"""The wheel-speed filter ω_f that gives the synchronous speed (PHYSICS.md §3)."""

from __future__ import annotations

import math

import pytest

from camt.controller import ControllerInputs, ControllerParameters, ShiftController

H = 1e-4


def filtered(params, wheel):
    ctl = ShiftController(params)
    out = []
    for k, w in enumerate(wheel):
        ctl.step(k * H, H, ControllerInputs(420.0, 0.0, w, w, 1, 9e-3, 0.0, 0))
        out.append(ctl.filtered_wheel_speed)
    return out


def test_first_order_step_response_with_the_set_time_constant():
    """Starts at the first measurement (no transient), then ω_f = w0 + Δ(1 − e^(−k h/τ)):
    the exact discretization of the first-order lag for a wheel speed held over each step."""
    tau = ControllerParameters().wheel_filter_time_constant
    wheel = [30.0] + [31.0] * 500
    got = filtered(ControllerParameters(), wheel)
    assert got[0] == 30.0
    for k in range(1, 501):
        assert got[k] == pytest.approx(30.0 + 1.0 - math.exp(-k * H / tau), abs=1e-12)
    k63 = next(k for k, w in enumerate(got) if w - 30.0 >= 1.0 - math.exp(-1.0))
    assert k63 * H == pytest.approx(tau, abs=1.5 * H)  # 63 % at t = τ, to the sample


def test_zero_time_constant_passes_the_measurement_through():
    wheel = [30.0, 31.0, 29.5, 40.0]
    assert filtered(ControllerParameters(wheel_filter_time_constant=0.0), wheel) == wheel


def test_hub_ringing_is_attenuated():
    """A 25 Hz hub oscillation is cut to 1/sqrt(1 + (2π·25·τ)²) = 0.54 of its amplitude."""
    f = 25.0
    wheel = [30.0 + math.sin(2 * math.pi * f * k * H) for k in range(4000)]
    got = filtered(ControllerParameters(), wheel)
    amplitude = (max(got[2000:]) - min(got[2000:])) / 2
    tau = ControllerParameters().wheel_filter_time_constant
    assert amplitude == pytest.approx(1 / math.sqrt(1 + (2 * math.pi * f * tau) ** 2), rel=0.01)
