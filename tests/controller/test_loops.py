"""Current and speed loops against their designed behaviour on small exact test plants."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _controller_plants import KE, InertiaLoad, MotorInertia, RLCircuit

from camt.controller import ControllerParameters
from camt.controller.loops import CurrentLoop, SpeedLoop
from camt.controller.profiles import speed_reference

P = ControllerParameters()
W_C, W_S, ZETA = P.omega_c, P.omega_s, P.zeta


def current_step_response(params, h, n, speed=300.0, i_ref=200.0, delay=False):
    """I_k for a current-reference step on the RL circuit (optionally one sample of delay)."""
    loop = CurrentLoop(params)
    plant = RLCircuit(h, speed=speed)
    held = KE * speed  # with a delay, the first interval sees the pre-step holding voltage
    out = []
    for _ in range(n):
        current = plant.current
        out.append(current)
        v = loop.voltage(i_ref * params.KT, current, speed, h)
        plant.step(held if delay else v)
        held = v
    return np.array(out)


# ----------------------------------------------------------------- current loop
def test_current_loop_matches_the_exact_discrete_closed_loop():
    """Second construction: the closed loop as a linear map z_k+1 = A z_k + b (state I, ∫)."""
    h, n, i_ref = 1e-4, 60, 200.0
    Kp, Ki = P.current_gains
    plant = RLCircuit(h)
    a, b = plant.a, plant.b
    A = np.array([[a - b * Kp, b], [-Ki * h, 1.0]])
    c = np.array([b * Kp * i_ref, Ki * h * i_ref])
    z = np.zeros(2)
    expected = []
    for _ in range(n):
        expected.append(z[0])
        z = A @ z + c
    got = current_step_response(P, h, n, i_ref=i_ref)
    assert np.max(np.abs(got - np.array(expected))) <= 1e-9 * i_ref


@pytest.mark.parametrize("h", [5e-6, 1e-5, 2e-5])
def test_current_loop_converges_to_the_first_order_design(h):
    """I/I_ref → 1 − exp(−ω_c t); the discrete loop has its pole at 1 − ω_c h, so the largest
    deviation is max_x x·e^(−x)/2 · ω_c h = ω_c h/(2e) = 0.184 ω_c h to first order."""
    n = round(5.0 / W_C / h)
    t = np.arange(n) * h
    got = current_step_response(P, h, n) / 200.0
    err = np.max(np.abs(got - (1.0 - np.exp(-W_C * t))))
    assert err / (W_C * h) == pytest.approx(1.0 / (2.0 * math.e), rel=0.06)


def test_current_loop_time_constant_at_the_nominal_step():
    """At ω_c h = 0.2 the 63 % point is within one sample of the designed 1/ω_c = 0.5 ms."""
    h = 1e-4
    got = current_step_response(P, h, 40) / 200.0
    k63 = int(np.argmax(got >= 1.0 - math.exp(-1.0)))
    assert abs(k63 * h - 1.0 / W_C) <= h
    assert abs(got[-1] - 1.0) < 1e-3


def test_current_loop_with_one_sample_delay_is_stable_below_and_unstable_above_one():
    """PHYSICS.md §3: with one sample of delay the loop goes unstable near ω_c·Ts ≈ 1."""
    linear = ControllerParameters(V_dc=1e9)  # no saturation: the linear loop
    for wch, stable in ((0.2, True), (0.3, True), (0.8, True), (1.2, False)):
        h = wch / linear.omega_c
        got = current_step_response(linear, h, 400, delay=True)
        tail = np.max(np.abs(got[-50:] - 200.0))
        if stable:
            assert tail < 0.5, wch
        else:
            assert tail > 1e3, wch


def test_current_loop_back_emf_feed_forward():
    """With the feed-forward the response does not depend on the rotor speed."""
    a = current_step_response(P, 1e-4, 50, speed=0.0)
    b = current_step_response(P, 1e-4, 50, speed=500.0)
    assert np.max(np.abs(a - b)) < 1e-9


def test_current_loop_voltage_limit_and_anti_windup():
    """At 650 rad/s the back-EMF is 325 V: a 600 A step saturates V at V_dc for a while.
    Conditional integration keeps the overshoot below 0.5 %; the same PI without it (the
    integral summed during saturation) overshoots by more than 10 %."""
    h, speed, i_ref = 1e-4, 650.0, 600.0

    def run(anti_windup):
        loop = CurrentLoop(P)
        plant = RLCircuit(h, speed=speed)
        peak, vmax = 0.0, 0.0
        for _ in range(400):
            current = plant.current
            if anti_windup:
                v = loop.voltage(i_ref * P.KT, current, speed, h)
            else:
                e = i_ref - current
                v = min(P.V_dc, loop.Kp * e + loop.integral + KE * speed)
                loop.integral += loop.Ki * h * e
            vmax = max(vmax, abs(v))
            peak = max(peak, plant.step(v))
        return peak / i_ref - 1.0, vmax, plant.current

    overshoot, vmax, final = run(True)
    assert vmax <= P.V_dc
    assert overshoot < 0.005
    assert final == pytest.approx(i_ref, rel=2e-3)
    naive_overshoot, _, _ = run(False)
    assert naive_overshoot > 0.10


def test_current_loop_start_holds_a_steady_current():
    loop = CurrentLoop(P)
    loop.start(400.0)
    v = loop.voltage(200.0, 400.0, 420.0, 1e-4)
    assert v == pytest.approx(P.R * 400.0 + P.Ke * 420.0, rel=1e-15)


# ----------------------------------------------------------------- speed loop
def speed_design_step(t):
    """Step response of (2ζω s + ω²)/(s² + 2ζω s + ω²): the PI speed loop on J_m."""
    wd = W_S * math.sqrt(1.0 - ZETA**2)
    return 1.0 - np.exp(-ZETA * W_S * t) * (np.cos(wd * t) - ZETA * W_S / wd * np.sin(wd * t))


def speed_step_error(h, r=10.0, duration=0.06):
    loop = SpeedLoop(P)
    plant = InertiaLoad(h)
    loop.start(0.0, 0.0, 0.0, 0.0)
    n = round(duration / h)
    got = np.empty(n)
    for k in range(n):
        w = plant.speed
        got[k] = w
        torque = loop.torque(r, 0.0, w)
        loop.integrate(h, 0)
        plant.step(torque)
    t = np.arange(n) * h
    return np.max(np.abs(got / r - speed_design_step(t)))


def test_speed_loop_converges_to_the_second_order_design():
    """Error vs the continuous design is first order in ω_s·h (ZOH + forward-Euler sum):
    ten times smaller h, ten times smaller error, and below 0.5·ω_s·h."""
    e1, e2 = speed_step_error(1e-4), speed_step_error(1e-5)
    assert e1 < 0.5 * W_S * 1e-4 and e2 < 0.5 * W_S * 1e-5
    assert e1 / e2 == pytest.approx(10.0, rel=0.05)


def test_speed_loop_matches_the_exact_discrete_closed_loop():
    """State (ω, ∫): ω_k+1 = a ω + b (Kp (r − ω) + x + c_m ω), x_k+1 = x + Ki h (r − ω)."""
    h, r, n = 1e-4, 10.0, 500
    Kp, Ki = P.speed_gains
    plant = InertiaLoad(h)
    a, b = plant.a, plant.b
    A = np.array([[a + b * (P.c_m - Kp), b], [-Ki * h, 1.0]])
    c = np.array([b * Kp * r, Ki * h * r])
    z = np.zeros(2)
    loop = SpeedLoop(P)
    loop.start(0.0, 0.0, 0.0, 0.0)
    for _ in range(n):
        w = plant.speed
        assert w == pytest.approx(z[0], abs=1e-9 * r)
        plant.step(loop.torque(r, 0.0, w))
        loop.integrate(h, 0)
        z = A @ z + c


def test_speed_loop_rejects_a_load_torque():
    """A 20 N·m load step: peak error (T_d/J) e^(−ζωt*) sin(ω_d t*)/ω_d, then zero (integral)."""
    h, load, w0 = 1e-5, 20.0, 100.0
    loop = SpeedLoop(P)
    plant = InertiaLoad(h, speed=w0, load=load)
    loop.start(P.c_m * w0, w0, 0.0, w0)
    errors = []
    for _ in range(round(0.1 / h)):
        w = plant.speed
        errors.append(w0 - w)
        plant.step(loop.torque(w0, 0.0, w))
        loop.integrate(h, 0)
    wd = W_S * math.sqrt(1 - ZETA**2)
    t_pk = math.atan(wd / (ZETA * W_S)) / wd
    e_pk = load / P.J_m * math.exp(-ZETA * W_S * t_pk) * math.sin(wd * t_pk) / wd
    assert max(errors) == pytest.approx(e_pk, rel=W_S * h)
    assert abs(errors[-1]) < 1e-4


def test_speed_loop_feed_forward_tracks_the_sync_profile():
    """The 1→2 sync profile (Δω0 = −140 rad/s in 0.2 s) on the inertia: with the J_m ω_ref'
    feed-forward the error stays below 0.05 rad/s; without it, above 1 rad/s."""
    h, i_T, wf = 1e-4, 8.4, 33.3
    dw0 = 420.0 - i_T * wf

    def peak_error(feed_forward):
        loop = SpeedLoop(P)
        plant = InertiaLoad(h, speed=420.0)
        loop.start(P.c_m * 420.0, 420.0, 0.0, 420.0)
        peak = 0.0
        for k in range(round(0.3 / h)):
            w = plant.speed
            ref, rate = speed_reference(k * h, 0.0, 0.2, i_T, wf, dw0)
            peak = max(peak, abs(ref - w))
            plant.step(loop.torque(ref, rate if feed_forward else 0.0, w))
            loop.integrate(h, 0)
        return peak

    assert peak_error(True) < 0.05
    assert peak_error(False) > 1.0


def test_speed_loop_torque_limit_and_anti_windup():
    """A 300 rad/s step saturates T at KT·I_max = 300 N·m for ~60 ms. Conditional integration
    keeps the overshoot at the linear design's level (< 2 %); without it, > 50 %."""
    h = 1e-4

    def overshoot(anti_windup):
        loop = SpeedLoop(P)
        plant = InertiaLoad(h)
        loop.start(0.0, 0.0, 0.0, 0.0)
        peak = 0.0
        for _ in range(round(0.2 / h)):
            w = plant.speed
            torque = loop.torque(300.0, 0.0, w)
            assert abs(torque) <= P.max_torque
            if anti_windup:
                loop.integrate(h, 0)
            else:
                loop.integral += loop.Ki * h * loop.error
            plant.step(torque)
            peak = max(peak, w)
        return peak / 300.0 - 1.0

    assert overshoot(True) < 0.02
    assert overshoot(False) > 0.5


def test_speed_loop_freezes_on_inner_voltage_saturation():
    loop = SpeedLoop(P)
    loop.start(0.0, 10.0, 0.0, 0.0)
    x = loop.integral
    loop.torque(10.0, 0.0, 0.0)  # e > 0
    loop.integrate(1e-4, +1)  # the current loop cannot deliver more
    assert loop.integral == x
    loop.integrate(1e-4, -1)  # limited the other way: integrating helps, so it integrates
    assert loop.integral > x


def test_speed_loop_start_is_bumpless():
    loop = SpeedLoop(P)
    for torque_now, ref, rate, w in ((0.0, 420.0, 0.0, 420.0), (37.5, 300.0, -900.0, 301.0)):
        loop.start(torque_now, ref, rate, w)
        assert loop.torque(ref, rate, w) == pytest.approx(torque_now, abs=1e-12)


def test_cascade_tracks_the_sync_profile_within_limits():
    """Speed loop → current loop → RL motor on J_m (exact 2-state plant): the 1→2 profile is
    tracked within 0.25 rad/s (the current loop's 0.5 ms lag adds to the ideal-torque case),
    |V| <= V_dc, and the error settles after the profile."""
    h, i_T, wf = 1e-4, 8.4, 33.3
    dw0 = 420.0 - i_T * wf
    speed_loop, current_loop = SpeedLoop(P), CurrentLoop(P)
    plant = MotorInertia(h, current=0.0, speed=420.0)
    current_loop.start(0.0)
    speed_loop.start(0.0, 420.0, 0.0, 420.0)
    current, w = 0.0, 420.0
    peak, vmax = 0.0, 0.0
    for k in range(round(0.3 / h)):
        ref, rate = speed_reference(k * h, 0.0, 0.2, i_T, wf, dw0)
        peak = max(peak, abs(ref - w))
        torque = speed_loop.torque(ref, rate, w)
        v = current_loop.voltage(torque, current, w, h)
        speed_loop.integrate(h, current_loop.saturation)
        vmax = max(vmax, abs(v))
        current, w = plant.step(v)
    assert peak < 0.25
    assert vmax <= P.V_dc
    assert abs(ref - w) < 1e-3
