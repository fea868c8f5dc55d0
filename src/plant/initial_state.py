"""A consistent initial state: "gear g at speed v under motor torque T", without start-up ringing.

Every body moves rigidly (all twist rates zero), every spring already carries the torque the
common acceleration needs, and the current is steady (dI/dt = 0), so the motor voltage that
holds it is V = R I + Ke ω1. Unknowns are the five twists, the rigid accelerations and (for an
equilibrium, torque=None) the current; the conditions are that the derivative of every speed
equals the common acceleration of its side. Solved as one linear system built from the
model's own right-hand side (:func:`plant.driveline.derivatives`).
"""

from __future__ import annotations

import math

import numpy as np

from . import driveline, road_load
from .errors import ParameterError
from .parameters import PlantParameters
from .plant import PlantInitialState
from .state import N_STATES, PHI1, PHI2, PHI3, PHI4, PHI5, W1, W2, W3, W4, W5, W6, W7, I
from .synchronizer import SleeveState

_TWISTS = (PHI1, PHI2, PHI3, PHI4, PHI5)
_WHEEL_SIDE = (W3, W4, W5, W6, W7)


def consistent_initial_state(
    p: PlantParameters,
    gear: int,
    vehicle_speed: float,
    motor_torque: float | None = 0.0,
    road_grade: float = 0.0,
    motor_speed: float | None = None,
) -> PlantInitialState:
    """Initial state for `gear` (0 = neutral) at `vehicle_speed` [m/s] under `motor_torque` [N·m].

    Args:
        motor_torque: T_EM [N·m]; None solves for the torque that holds the speed (zero
            acceleration, e.g. on a grade). In neutral the torque accelerates the motor side.
        road_grade: road incline φ [rad].
        motor_speed: ω1 [rad/s] in neutral (default: synchronous with gear 1); ignored in gear.

    Returns:
        A :class:`PlantInitialState` with the sleeve fully engaged in `gear` (or at neutral),
        and the motor voltage that keeps dI/dt = 0.
    """
    for name, value in (("vehicle_speed", vehicle_speed), ("road_grade", road_grade)):
        if not math.isfinite(value):
            raise ParameterError(f"initial {name} = {value!r} is not finite")
    if isinstance(gear, bool) or not isinstance(gear, int) or not 0 <= gear <= p.n_gears:
        raise ParameterError(f"initial gear = {gear!r} must be an integer in 0..{p.n_gears}")
    closed = gear != 0
    if not closed and motor_torque is None:
        raise ParameterError("an equilibrium torque (motor_torque=None) needs a gear, not neutral")
    ratio = p.total_ratio(gear if closed else 1)
    w_wheel = vehicle_speed / p.r_t
    if closed:
        w_motor = ratio * w_wheel
    else:
        w_motor = ratio * w_wheel if motor_speed is None else float(motor_speed)
    x0 = np.zeros(N_STATES)
    x0[[W1, W2]] = w_motor
    x0[list(_WHEEL_SIDE)] = w_wheel
    if motor_torque is not None:
        x0[I] = motor_torque / p.KT
    T_road = road_load.road_torque(p, vehicle_speed, road_grade)

    def rhs(x):
        return driveline.derivatives(p, x, 0.0, 0.0, T_road, closed, ratio)

    # unknown columns: twists, [current], accelerations (one rigid group in gear, two in neutral)
    unknowns = list(_TWISTS) + ([I] if motor_torque is None else [])
    base = rhs(x0)
    # dI/dt is excluded: the voltage is chosen to make it zero
    rows = [W1, W2, W3, W4, W5, W6, W7]
    n_acc = 0 if motor_torque is None else (1 if closed else 2)
    n = len(unknowns) + n_acc
    M = np.zeros((len(rows), n))
    for k, j in enumerate(unknowns):
        e = np.zeros(N_STATES)
        e[j] = 1.0
        M[:, k] = (rhs(x0 + e) - base)[rows]
    # acceleration coefficients: motor side follows ratio·α in gear (α2 in neutral)
    if n_acc:
        col_wheel = len(unknowns)
        col_motor = col_wheel if closed else col_wheel + 1
        for r, state in enumerate(rows):
            if state in (W1, W2):
                M[r, col_motor] -= ratio if closed else 1.0
            else:
                M[r, col_wheel] -= 1.0
    target = -base[rows]
    if closed:
        # ω2 ≡ i ω3 in the closed equations: its row duplicates ω3's; drop it
        keep = [k for k, s in enumerate(rows) if s != W2]
        M, target = M[keep], target[keep]
    solution, *_ = np.linalg.lstsq(M, target, rcond=None)
    if np.linalg.norm(M @ solution - target) > 1e-9 * max(1.0, np.linalg.norm(target)):
        raise ParameterError("no consistent initial state exists for these conditions")
    x = x0.copy()
    for k, j in enumerate(unknowns):
        x[j] = x0[j] + solution[k]
    voltage = p.R * x[I] + p.Ke * x[W1]
    if abs(voltage) > p.V_dc:
        raise ParameterError(
            f"the initial state needs motor_voltage = {voltage:.1f} V, beyond V_dc = {p.V_dc} V"
        )
    if abs(x[I]) > p.I_max:
        raise ParameterError(
            f"the initial state needs motor_current = {x[I]:.1f} A, beyond I_max = {p.I_max} A"
        )
    if closed:
        sleeve = SleeveState(p.sleeve_travel, 0.0, gear, False, True)
    else:
        sleeve = SleeveState(0.0, 0.0, 0, False, False)
    return PlantInitialState(x, sleeve, float(voltage), float(road_grade))
