"""Road load torque at the wheels (paper eq 15, made sign-correct, PHYSICS.md section 2).

    T_V = r_t [ C_R M g cos φ · tanh(v/v_s) + M g sin φ + ½ ρ C_D A_V v|v| ]

The tanh makes rolling resistance oppose motion and vanish at rest; v|v| makes drag oppose
motion in reverse. T_V acts as T_V/2 on each of J5 and J7. The grade part is conservative
(it is booked as potential energy); the rest is road work.
"""

from __future__ import annotations

import math

from .parameters import PlantParameters


def grade_torque(p: PlantParameters, grade: float) -> float:
    """Grade part r_t·M·g·sin φ [N·m] for road grade angle φ [rad] (uphill positive)."""
    return p.r_t * p.M * p.g * math.sin(grade)


def resistance_torque(p: PlantParameters, speed: float, grade: float) -> float:
    """Rolling + aerodynamic part of T_V [N·m] at vehicle speed v [m/s] on grade φ [rad]."""
    rolling = p.C_R * p.M * p.g * math.cos(grade) * math.tanh(speed / p.rolling_speed_scale)
    drag = 0.5 * p.rho * p.C_D * p.A_V * speed * abs(speed)
    return p.r_t * (rolling + drag)


def resistance_torque_slope(p: PlantParameters, speed: float, grade: float) -> float:
    """d(resistance_torque)/dv [N·m·s/m] at speed v [m/s] on grade φ [rad]."""
    x = speed / p.rolling_speed_scale
    # sech² written as 1/cosh² overflows only for |x| > 710, where it is 0 to double precision
    sech2 = 0.0 if abs(x) > 350.0 else 1.0 / math.cosh(x) ** 2
    rolling = p.C_R * p.M * p.g * math.cos(grade) * sech2 / p.rolling_speed_scale
    drag = p.rho * p.C_D * p.A_V * abs(speed)
    return p.r_t * (rolling + drag)


def road_torque(p: PlantParameters, speed: float, grade: float) -> float:
    """Total road load torque T_V [N·m] (eq 15 corrected)."""
    return grade_torque(p, grade) + resistance_torque(p, speed, grade)
