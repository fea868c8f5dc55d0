"""Half-bump profile identities (PHYSICS.md §3 and §6 invariant 9)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from camt.controller import PSI_MAX_SLOPE, psi, psi_and_slope, psi_slope
from camt.controller.profiles import (
    PSI_STEEPEST_S,
    speed_reference,
    torque_reinstate,
    torque_release,
)


def test_endpoints_are_exact():
    assert psi(0.0) == 1.0
    assert psi(1.0) == 0.0
    assert psi(-1e-300) == 1.0
    assert psi_and_slope(0.0) == (1.0, 0.0)
    assert psi_and_slope(1.0) == (0.0, 0.0)


def test_value_matches_formula_inside():
    for s in (1e-9, 0.1, 0.5, 0.7598, 0.9, 0.99):
        assert psi(s) == pytest.approx(math.e * math.exp(-1.0 / (1.0 - s * s)), rel=1e-15)


def test_continuous_at_both_ends():
    # all derivatives vanish at s = 1 and ψ(s) = 1 − s² + O(s⁴) near 0
    assert 1.0 - psi(1e-6) == pytest.approx(1e-12, rel=1e-3)
    assert psi(1.0 - 1e-3) < 1e-200
    assert abs(psi_slope(1e-8)) < 1e-7
    assert abs(psi_slope(1.0 - 1e-3)) < 1e-190


def test_strictly_decreasing_on_the_open_interval():
    s = np.linspace(0.0, 0.95, 20001)  # beyond 0.95 ψ < 1e-4 and the steps underflow
    values = np.array([psi(x) for x in s])
    assert np.all(np.diff(values) < 0.0)
    s_tail = np.linspace(0.95, 1.0, 2001)
    tail = np.array([psi(x) for x in s_tail])
    assert np.all(np.diff(tail) <= 0.0)


def test_max_slope_and_where():
    assert abs(PSI_STEEPEST_S - 3.0**-0.25) < 1e-15
    assert abs(PSI_MAX_SLOPE - 2.17036) < 5e-6
    s = np.linspace(0.0, 1.0, 200001)
    slopes = np.array([psi_slope(x) for x in s])
    k = int(np.argmin(slopes))
    assert -slopes[k] == pytest.approx(PSI_MAX_SLOPE, rel=1e-9)
    assert s[k] == pytest.approx(0.7598, abs=1e-4)
    assert np.all(slopes <= 0.0)


def test_slope_matches_central_difference():
    for s in (0.05, 0.3, 0.6, 0.7598, 0.85, 0.95):
        d = 1e-6
        numeric = (psi(s + d) - psi(s - d)) / (2 * d)
        assert psi_slope(s) == pytest.approx(numeric, rel=1e-7)
        assert psi_and_slope(s)[0] == psi(s)


@pytest.mark.parametrize(
    "s",
    [
        -math.inf,
        -1e308,
        -1.0,
        math.nextafter(0.0, 1.0),
        math.nextafter(1.0, 0.0),
        1.0 - 1e-16,
        1.0,
        math.nextafter(1.0, 2.0),
        1.5,
        2.0,
        1e308,
        math.inf,
    ],
)
def test_no_nan_or_overflow_anywhere(s):
    p, dp = psi_and_slope(s)
    assert math.isfinite(p) and math.isfinite(dp)
    assert 0.0 <= p <= 1.0
    assert math.isfinite(psi(s))
    if s >= 1.0:
        assert p == 0.0 and dp == 0.0 and psi(s) == 0.0
    if s <= 0.0:
        assert p == 1.0 and dp == 0.0


def test_nan_is_refused():
    with pytest.raises(ValueError, match="NaN"):
        psi(math.nan)
    with pytest.raises(ValueError, match="NaN"):
        psi_and_slope(math.nan)


def test_torque_release_and_reinstate_profiles():
    T0, t0, tD = 200.0, 0.3, 0.2
    assert torque_release(t0, t0, tD, T0) == T0
    assert torque_release(t0 + tD, t0, tD, T0) == 0.0
    assert torque_release(t0 + 5 * tD, t0, tD, T0) == 0.0
    assert torque_reinstate(t0, t0, tD, T0) == 0.0
    assert torque_reinstate(t0 + tD, t0, tD, T0) == T0
    assert torque_reinstate(t0 + 5 * tD, t0, tD, T0) == T0
    # max slope of the torque profile is 2.17036·T0/t_D (it drives the peak jerk)
    t = np.linspace(t0, t0 + tD, 100001)
    T = np.array([torque_release(x, t0, tD, T0) for x in t])
    slope = np.max(np.abs(np.diff(T) / np.diff(t)))
    assert slope == pytest.approx(PSI_MAX_SLOPE * T0 / tD, rel=1e-6)
    # release and reinstatement are mirror images that sum to T0
    for x in t[::997]:
        total = torque_release(x, t0, tD, T0) + torque_reinstate(x, t0, tD, T0)
        assert total == pytest.approx(T0, abs=1e-12)


def test_speed_reference_starts_at_motor_speed_and_ends_synchronous():
    i_T, wf, w1_0 = 8.4, 33.3, 420.0
    dw0 = w1_0 - i_T * wf
    t0, t_spd = 1.0, 0.2
    w, rate = speed_reference(t0, t0, t_spd, i_T, wf, dw0)
    assert w == pytest.approx(w1_0, abs=1e-12) and rate == 0.0
    w, rate = speed_reference(t0 + t_spd, t0, t_spd, i_T, wf, dw0)
    assert w == i_T * wf and rate == 0.0
    # the rate is the derivative of the profile part
    t = t0 + 0.37 * t_spd
    d = 1e-7
    numeric = (
        speed_reference(t + d, t0, t_spd, i_T, wf, dw0)[0]
        - speed_reference(t - d, t0, t_spd, i_T, wf, dw0)[0]
    ) / (2 * d)
    assert speed_reference(t, t0, t_spd, i_T, wf, dw0)[1] == pytest.approx(numeric, rel=1e-6)
