"""DC-equivalent motor (paper eqs 1–2, back-EMF sign corrected, PHYSICS.md section 2).

    L dI/dt = V − R I − Ke ω1        (eq 1)
    T_EM    = KT I                   (eq 2)

With Ke = KT in SI units the electrical power V·I splits exactly into R·I², the magnetic
energy rate d(½LI²)/dt and the mechanical power T_EM·ω1.
"""

from __future__ import annotations

from .parameters import PlantParameters


def current_derivative(p: PlantParameters, voltage: float, current: float, speed: float) -> float:
    """dI/dt [A/s] for motor voltage V [V], current I [A] and rotor speed ω1 [rad/s] (eq 1)."""
    return (voltage - p.R * current - p.Ke * speed) / p.L


def electromagnetic_torque(p: PlantParameters, current: float) -> float:
    """T_EM = KT·I [N·m] (eq 2)."""
    return p.KT * current
