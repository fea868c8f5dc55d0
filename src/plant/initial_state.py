"""A consistent initial state: "gear g at speed v under motor torque T", without start-up ringing.

Every body moves rigidly (all twist rates zero), every spring already carries the torque the
common acceleration needs, and the current is steady (dI/dt = 0), so the motor voltage that
holds it is V = R I + Ke ω1. Unknowns are the five twists, the rigid accelerations and (for an
equilibrium, torque=None) the current; the conditions are that the derivative of every speed
equals the common acceleration of its side. Solved as one linear system built from the
model's own right-hand side (the native core's ``camt_consistent_initial_state``, through
:mod:`camt.plant._native`; this module keeps the type checks only Python can make).
"""

from __future__ import annotations

import numbers

import numpy as np

from . import _native
from .errors import ParameterError
from .parameters import PlantParameters
from .plant import PlantInitialState
from .synchronizer import SleeveState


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
    if isinstance(gear, bool) or not isinstance(gear, int | np.integer):
        raise ParameterError(f"initial gear = {gear!r} must be an integer in 0..{p.n_gears}")
    values = {"vehicle_speed": vehicle_speed, "road_grade": road_grade}
    values.update(motor_torque=motor_torque, motor_speed=motor_speed)
    for name, value in values.items():
        if value is not None and (isinstance(value, bool) or not isinstance(value, numbers.Real)):
            raise ParameterError(f"initial {name} = {value!r} is not a number")
    gear = int(gear)
    if not -(2**31) < gear < 2**31:  # out of range either way; a C int cannot hold it
        raise ParameterError(f"initial gear = {gear!r} must be an integer in 0..{p.n_gears}")
    status, result = _native.consistent_initial_state(
        p,
        gear,
        float(vehicle_speed),
        None if motor_torque is None else float(motor_torque),
        float(road_grade),
        None if motor_speed is None else float(motor_speed),
    )
    if status != _native.OK:
        raise ParameterError(result)
    s = result.sleeve
    sleeve = SleeveState(s.position, s.velocity, s.side, bool(s.cone_locked), bool(s.meshed))
    return PlantInitialState(np.array(result.x[:]), sleeve, result.motor_voltage, result.road_grade)
