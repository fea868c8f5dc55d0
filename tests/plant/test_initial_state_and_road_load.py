"""Consistent initial states (no start-up ringing) and the sign-correct road load (eq 15)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from camt.plant import (
    ParameterError,
    Plant,
    PlantInitialState,
    PlantInputs,
    PlantParameters,
    consistent_initial_state,
    driveline,
    road_load,
)
from camt.plant.state import N_STATES, W1, W2, W3, W4, W5, W6, W7

H = 1e-4


def _hold_torque_run(p, init, torque, seconds=0.3):
    """Drive with a sampled current loop that holds `torque`; return the jerk trace."""
    plant = Plant(p, init)
    i_ref = torque / p.KT
    jerk = []
    for k in range(round(seconds / H)):
        o = plant.outputs
        v = p.Ke * o.motor_speed + p.R * i_ref + 0.1 * (i_ref - o.motor_current)
        jerk.append(plant.step(k * H, H, PlantInputs(v, 1, 0.0, 0.0)).vehicle_jerk)
    return np.array(jerk)


@pytest.mark.parametrize("gear", [1, 2, 3, 4])
def test_state_moves_rigidly_with_a_common_acceleration(gear):
    p = PlantParameters()
    init = consistent_initial_state(p, gear, 15.0, 150.0)
    x = init.state
    i = p.total_ratio(gear)
    T_V = road_load.road_torque(p, 15.0, 0.0)
    dx = driveline.derivatives(p, x, init.motor_voltage, 0.0, T_V, True, i)
    assert abs(dx[0]) < 1e-9  # dI/dt = 0: the voltage holds the current
    for w in (W4, W5, W6, W7):
        assert dx[w] == pytest.approx(dx[W3], rel=1e-10)
    assert dx[W1] == pytest.approx(i * dx[W3], rel=1e-10)
    assert np.max(np.abs(dx[8:13])) < 1e-12  # twist rates
    assert x[0] * p.KT == pytest.approx(150.0)


def test_no_start_up_ringing_compared_with_a_naive_start():
    p = PlantParameters()
    init = consistent_initial_state(p, 1, 10.0, 200.0)
    good = _hold_torque_run(p, init, 200.0)
    naive_state = init.state.copy()
    naive_state[8:13] = 0.0  # unloaded springs: what a careless initial state does
    naive = _hold_torque_run(
        p, PlantInitialState(naive_state, init.sleeve, init.motor_voltage), 200.0
    )
    assert np.max(np.abs(good)) < 2.0  # m/s³: drag and back-EMF drift only
    assert np.max(np.abs(naive)) > 50.0 * np.max(np.abs(good))


def test_equilibrium_torque_and_neutral_state():
    p = PlantParameters()
    init = consistent_initial_state(p, 2, 20.0, motor_torque=None, road_grade=0.05)
    T_V = road_load.road_torque(p, 20.0, 0.05)
    i = p.total_ratio(2)
    losses = p.C_T * 20.0 / p.r_t + p.c_m * i**2 * 20.0 / p.r_t
    assert init.state[0] * p.KT * i == pytest.approx(T_V + losses, rel=1e-9)
    neutral = consistent_initial_state(p, 0, 20.0, 0.0, motor_speed=100.0)
    assert neutral.state[W1] == neutral.state[W2] == 100.0
    assert neutral.sleeve.side == 0 and not neutral.sleeve.meshed


def test_initial_state_errors():
    p = PlantParameters()
    with pytest.raises(ParameterError, match="gear = 7"):
        consistent_initial_state(p, 7, 10.0)
    with pytest.raises(ParameterError, match="not finite"):
        consistent_initial_state(p, 1, math.nan)
    with pytest.raises(ParameterError, match="beyond V_dc"):
        consistent_initial_state(p, 1, 40.0, 200.0)  # 1680 rad/s in gear 1: 840 V of back-EMF
    with pytest.raises(ParameterError, match="beyond I_max"):
        consistent_initial_state(p, 1, 5.0, 400.0)
    assert consistent_initial_state(p, 1, 10.0).state.shape == (N_STATES,)


def test_road_load_is_sign_correct():
    p = PlantParameters()
    assert road_load.resistance_torque(p, 0.0, 0.0) == 0.0  # at rest: no rolling resistance
    fwd = road_load.resistance_torque(p, 20.0, 0.0)
    assert road_load.resistance_torque(p, -20.0, 0.0) == pytest.approx(-fwd)  # reverse
    rolling = p.r_t * p.C_R * p.M * p.g
    drag = p.r_t * 0.5 * p.rho * p.C_D * p.A_V * 400.0
    assert fwd == pytest.approx(rolling + drag, rel=1e-12)
    assert road_load.grade_torque(p, math.atan(0.1)) == pytest.approx(
        p.r_t * p.M * p.g * math.sin(math.atan(0.1))
    )
    # the slope is the derivative
    for v in (-3.0, 0.004, 0.5, 25.0):
        d = 1e-6
        numeric = (
            road_load.resistance_torque(p, v + d, 0.1) - road_load.resistance_torque(p, v - d, 0.1)
        ) / (2 * d)
        assert road_load.resistance_torque_slope(p, v, 0.1) == pytest.approx(numeric, rel=1e-6)
