"""Multi-body driveline: open and closed transmission (paper eqs 5–13, corrected).

Element torques (PHYSICS.md section 2):

    T1    = K1 φ1 + C1 (ω2−ω1)                                  motor shaft
    Ths_L = K2 φ2 + C2 (ω4−ω3),   Ths_R = K4 φ4 + C4 (ω6−ω3)    half shafts
    Tty_L = K3 φ3 + C3 (ω5−ω4),   Tty_R = K5 φ5 + C5 (ω7−ω6)    tyres

Open transmission (neutral, or a cone slipping toward target gear T, i_T = i1(T)·i2):

    J1 ω1' = T_EM − c_m ω1 + T1                       (eq 5: K1 sign, own bearing loss c_m)
    J2 ω2' = −T1 − T_SYN                              (eq 6)
    Jeq ω3' = i_T T_SYN − C_T ω3 + Ths_L + Ths_R      (eq 7)
    J4 ω4' = −Ths_L + Tty_L,   J5 ω5' = −Tty_L − T_V/2   (eqs 8–9: C3(ω5−ω4))
    J6 ω6' = −Ths_R + Tty_R,   J7 ω7' = −Tty_R − T_V/2   (eqs 10–11: J7)

Closed transmission (gear g, i = i1(g)·i2; J2 rides on θ3, ω2 = i ω3):

    J1 ω1' = T_EM − c_m ω1 + T1,   T1 = K1 φ1 + C1 (i ω3 − ω1)      (eq 12)
    (Jeq + i² J2) ω3' = −i T1 − C_T ω3 + Ths_L + Ths_R               (eq 13)
    λ = −T1 − J2 i ω3'     torque the coupling (dog clutch or locked cone) carries

The plant's native core states the same equations in C (``src/plant/native/plant_math.c``,
checked entry by entry against these); the scipy reference integrates these.
"""

from __future__ import annotations

import numpy as np

from . import motor
from .parameters import PlantParameters
from .state import (
    N_STATES,
    PHI1,
    PHI2,
    PHI3,
    PHI4,
    PHI5,
    THETA_V,
    W1,
    W2,
    W3,
    W4,
    W5,
    W6,
    W7,
    I,
)


def element_torques(p: PlantParameters, x) -> tuple[float, float, float, float, float]:
    """(T1, Ths_L, Ths_R, Tty_L, Tty_R) [N·m] of the springs–dampers for state x."""
    T1 = p.K1 * x[PHI1] + p.C1 * (x[W2] - x[W1])
    Ths_L = p.K2 * x[PHI2] + p.C2 * (x[W4] - x[W3])
    Ths_R = p.K4 * x[PHI4] + p.C4 * (x[W6] - x[W3])
    Tty_L = p.K3 * x[PHI3] + p.C3 * (x[W5] - x[W4])
    Tty_R = p.K5 * x[PHI5] + p.C5 * (x[W7] - x[W6])
    return T1, Ths_L, Ths_R, Tty_L, Tty_R


def derivatives(
    p: PlantParameters,
    x,
    voltage: float,
    cone_torque: float,
    road_torque: float,
    closed: bool,
    ratio: float,
) -> np.ndarray:
    """dx/dt of the 14-state model.

    Args:
        x: state (layout of :mod:`camt.plant.state`); in the closed mode ω2 must equal ratio·ω3.
        voltage: motor voltage V [V].
        cone_torque: T_SYN [N·m] (ignored in the closed mode).
        road_torque: T_V [N·m], applied as T_V/2 to each of J5 and J7.
        closed: True for gear engaged (eqs 12–13), False for open (eqs 5–7).
        ratio: total ratio i of the engaged gear (closed) or i_T of the target gear (open).
    """
    T1, Ths_L, Ths_R, Tty_L, Tty_R = element_torques(p, x)
    dx = np.zeros(N_STATES)
    dx[I] = motor.current_derivative(p, voltage, x[I], x[W1])
    dx[W1] = (motor.electromagnetic_torque(p, x[I]) - p.c_m * x[W1] + T1) / p.J1
    R3 = -p.C_T * x[W3] + Ths_L + Ths_R
    if closed:
        dx[W3] = (-ratio * T1 + R3) / (p.Jeq + ratio**2 * p.J2)
        dx[W2] = ratio * dx[W3]
    else:
        dx[W2] = (-T1 - cone_torque) / p.J2
        dx[W3] = (ratio * cone_torque + R3) / p.Jeq
    dx[W4] = (-Ths_L + Tty_L) / p.J4
    dx[W5] = (-Tty_L - 0.5 * road_torque) / p.J5
    dx[W6] = (-Ths_R + Tty_R) / p.J6
    dx[W7] = (-Tty_R - 0.5 * road_torque) / p.J7
    dx[PHI1] = x[W2] - x[W1]
    dx[PHI2] = x[W4] - x[W3]
    dx[PHI3] = x[W5] - x[W4]
    dx[PHI4] = x[W6] - x[W3]
    dx[PHI5] = x[W7] - x[W6]
    dx[THETA_V] = 0.5 * (x[W5] + x[W7])
    return dx


def coupling_torque(p: PlantParameters, x, ratio: float) -> float:
    """λ = −(Jeq T1 + i J2 R3)/(Jeq + i² J2) [N·m]: torque the coupling must carry for ω2 = i ω3.

    In a closed transmission this is the dog-clutch (or locked-cone) torque −T1 − J2 i ω3';
    in an open one at zero slip it is the cone torque T_req that holds the slip at zero
    (PHYSICS.md section 2). Both are the same expression of the state.
    """
    T1, Ths_L, Ths_R, _, _ = element_torques(p, x)
    R3 = -p.C_T * x[W3] + Ths_L + Ths_R
    return -(p.Jeq * T1 + ratio * p.J2 * R3) / (p.Jeq + ratio**2 * p.J2)


def lock_momentum(p: PlantParameters, x, ratio: float) -> tuple[float, float]:
    """(ω3⁺, ΔE_lock) of an open → closed switch at ratio i (PHYSICS.md section 2).

    Generalized momentum about θ3 is conserved: (Jeq + i² J2) ω3⁺ = Jeq ω3⁻ + i J2 ω2⁻, and
    ΔE_lock = ½ J2 Jeq/(Jeq + i² J2) (ω2⁻ − i ω3⁻)² ≥ 0 is dissipated.
    """
    J = p.Jeq + ratio**2 * p.J2
    w3_plus = (p.Jeq * x[W3] + ratio * p.J2 * x[W2]) / J
    slip = x[W2] - ratio * x[W3]
    return w3_plus, 0.5 * p.J2 * p.Jeq / J * slip**2
