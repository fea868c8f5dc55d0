"""Small test plants for the controller tests (independent of src/plant).

* :class:`RLCircuit`: L dI/dt = V − R I − Ke ω at a held speed ω, exact zero-order-hold step.
* :class:`InertiaLoad`: J dω/dt = T − c ω − T_load with an ideal torque actuator, exact step.
* :class:`MotorInertia`: the RL circuit driving an inertia (2 states), exact step (expm).
* :class:`MiniDriveline`: a rigid one-inertia-per-side driveline with a kinematic sleeve, a
  Coulomb cone and a dog clutch, plus switches that break it (sleeve stuck in gear, cone
  that never locks, dead motor torque), for the stage-machine tests.

The exact steps use the matrix exponential of the augmented system [[A, B], [0, 0]], so the
only approximation between controller and test plant is the one the controller makes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from scipy.linalg import expm

from camt.controller import ControllerInputs, ShiftController

# Nominal motor and driveline of PHYSICS.md §4
R, L, KE, KT, C_M, J_M = 0.025, 0.25e-3, 0.5, 0.5, 0.002, 0.06
RATIOS = tuple(r * 4.2 for r in (3.0, 2.0, 1.4, 1.0))
J_VEHICLE = 1500.0 * 0.3**2 + 2 * 1.0 + 0.15  # M r_t² + J4 + J6 + Jeq at the wheel [kg·m²]


def zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretization (Ad, Bd) of x' = A x + B u over h."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = expm(M * h)
    return E[:n, :n], E[:n, n:]


class RLCircuit:
    """Motor winding at a held rotor speed ω [rad/s]: exact step of L I' = V − R I − Ke ω."""

    def __init__(self, h: float, speed: float = 300.0, current: float = 0.0) -> None:
        self.a = math.exp(-R * h / L)
        self.b = (1.0 - self.a) / R
        self.speed = speed
        self.current = current

    def step(self, voltage: float) -> float:
        self.current = self.a * self.current + self.b * (voltage - KE * self.speed)
        return self.current


class InertiaLoad:
    """J ω' = T − c ω − T_load, torque held over the step (ideal torque actuator)."""

    def __init__(self, h: float, speed: float = 0.0, load: float = 0.0) -> None:
        self.a = math.exp(-C_M * h / J_M)
        self.b = (1.0 - self.a) / C_M
        self.speed = speed
        self.load = load

    def step(self, torque: float) -> float:
        self.speed = self.a * self.speed + self.b * (torque - self.load)
        return self.speed


class MotorInertia:
    """RL motor driving J_M (states I, ω), exact step for held V and load torque."""

    def __init__(self, h: float, current: float = 0.0, speed: float = 0.0) -> None:
        A = np.array([[-R / L, -KE / L], [KT / J_M, -C_M / J_M]])
        B = np.array([[1.0 / L, 0.0], [0.0, -1.0 / J_M]])
        self.Ad, self.Bd = zoh(A, B, h)
        self.x = np.array([current, speed], dtype=float)

    def step(self, voltage: float, load: float = 0.0) -> tuple[float, float]:
        self.x = self.Ad @ self.x + self.Bd @ np.array([voltage, load])
        return float(self.x[0]), float(self.x[1])


class MiniOutputs(NamedTuple):
    motor_speed: float
    motor_current: float
    wheel_speed: float
    output_speed: float
    engaged_gear: int
    sleeve_position: float
    dog_torque: float


@dataclass
class MiniDriveline:
    """Rigid driveline with a kinematic synchronizer sleeve (for stage-machine tests).

    In gear g: motor and vehicle turn together, ω1 = i_g·ω_w. In neutral they are separate;
    a sleeve pressed against the cone (3 mm) applies T_c·sgn(slip) until the slip crosses
    zero, then locks (momentum conserved) and moves on; the dog teeth carry torque from 6 mm.
    The sleeve moves at constant speeds (3 mm in 30 ms free fly, 9 mm in 30 ms back to
    neutral, 6 mm in 20 ms after the lock) and cannot leave the teeth while |λ| > 5 N·m.
    """

    gear: int = 1
    wheel_speed: float = 10.0 / 0.3
    current: float = 400.0
    road_torque: float = 65.0  # at the wheel [N·m]
    cone_torque: float = 17.7
    stuck_in_gear: bool = False  # the sleeve never leaves the engaged gear
    never_lock: bool = False  # the cone neither grips nor locks: the sleeve stays at 3 mm
    dead_torque: bool = False  # the motor makes no torque (e.g. a demagnetized rotor)
    substeps: int = 4
    motor_speed: float = field(init=False)
    sleeve: float = field(init=False)
    side: int = field(init=False)
    meshed: bool = field(init=False)
    locked: bool = field(init=False)
    dog_torque: float = field(init=False, default=0.0)

    def __post_init__(self) -> None:
        self.motor_speed = RATIOS[self.gear - 1] * self.wheel_speed if self.gear else 300.0
        self.sleeve = 9e-3 if self.gear else 0.0
        self.side = self.gear
        self.meshed = self.gear != 0
        self.locked = False

    def holding_voltage(self) -> float:
        return R * self.current + KE * self.motor_speed

    def outputs(self) -> MiniOutputs:
        w = self.wheel_speed
        return MiniOutputs(
            self.motor_speed,
            self.current,
            w,
            w,
            self.side if self.meshed else 0,
            self.sleeve,
            self.dog_torque,
        )

    def step(self, h: float, voltage: float, gear_select: int, force: float) -> MiniOutputs:
        dt = h / self.substeps
        a = math.exp(-R * dt / L)
        for _ in range(self.substeps):
            self.current = a * self.current + (1.0 - a) * (voltage - KE * self.motor_speed) / R
            self._mechanics(dt, force > 0.0 and gear_select == self.side)
            self._sleeve(dt, gear_select, force)
        return self.outputs()

    def _mechanics(self, dt: float, pressing: bool) -> None:
        T_em = 0.0 if self.dead_torque else KT * self.current
        T_m = T_em - C_M * self.motor_speed
        if self.meshed or self.locked:
            i = RATIOS[self.side - 1]
            dww = (i * T_m - self.road_torque) / (J_VEHICLE + i * i * J_M)
            self.dog_torque = T_m - J_M * i * dww
            self.wheel_speed += dww * dt
            self.motor_speed = i * self.wheel_speed
            return
        self.dog_torque = 0.0
        T_c = 0.0
        if pressing and self.side and self.sleeve >= 3e-3 and not self.never_lock:
            i = RATIOS[self.side - 1]
            slip = self.motor_speed - i * self.wheel_speed
            T_c = math.copysign(self.cone_torque, slip)
        w1 = self.motor_speed + (T_m - T_c) / J_M * dt
        ww = (
            self.wheel_speed
            + ((RATIOS[self.side - 1] * T_c if T_c else 0.0) - self.road_torque) / J_VEHICLE * dt
        )
        if T_c:
            i = RATIOS[self.side - 1]
            if (w1 - i * ww) * (self.motor_speed - i * self.wheel_speed) <= 0.0:
                # slip crossed zero: lock, conserving the momentum about the wheel
                ww = (J_VEHICLE * ww + i * J_M * w1) / (J_VEHICLE + i * i * J_M)
                w1 = i * ww
                self.locked = True
        self.motor_speed, self.wheel_speed = w1, ww

    def _sleeve(self, dt: float, gear_select: int, force: float) -> None:
        if force <= 0.0:
            return  # actuator off: the sleeve holds its position
        if self.side == 0 and gear_select != 0:
            self.side = gear_select
        if gear_select == self.side and self.side != 0:
            if self.meshed or self.locked:
                self.sleeve = min(9e-3, self.sleeve + 0.3 * dt)
                if self.sleeve >= 6e-3 and not self.meshed:
                    self.meshed, self.locked = True, False
            elif self.sleeve < 3e-3:
                self.sleeve = min(3e-3, self.sleeve + 0.1 * dt)
            return
        # back to neutral (gear_select 0, or toward another gear through neutral)
        if self.meshed and (self.stuck_in_gear or abs(self.dog_torque) > 5.0):
            return
        self.locked = False
        self.sleeve = max(0.0, self.sleeve - 0.3 * dt)
        if self.sleeve < 6e-3:
            self.meshed = False
        if self.sleeve <= 0.1e-3:
            self.sleeve = 0.0
            self.side = 0


class Trace(NamedTuple):
    t: list[float]
    outputs: list  # ControllerOutputs per step
    plant: list  # plant outputs at each step's t (the controller's measurements)


def run(
    ctl: ShiftController,
    plant: MiniDriveline,
    duration: float,
    h: float = 1e-4,
    demand=200.0,
    request=lambda t: 0,
    sensor=lambda t, y: y,
    start: float = 0.0,
) -> Trace:
    """Close the loop: step k at t_k = start + k·h, controller first, plant over [t_k, t_k+h].

    `sensor(t, y)` maps the plant outputs to the measurements (fault injection).
    """
    trace = Trace([], [], [])
    y = plant.outputs()
    for k in range(round(duration / h)):
        t = start + k * h
        m = sensor(t, y)
        d = demand(t) if callable(demand) else demand
        u = ctl.step(
            t,
            h,
            ControllerInputs(
                m.motor_speed,
                m.motor_current,
                m.wheel_speed,
                m.output_speed,
                m.engaged_gear,
                m.sleeve_position,
                d,
                request(t),
            ),
        )
        trace.t.append(t)
        trace.outputs.append(u)
        trace.plant.append(y)
        y = plant.step(h, u.motor_voltage, u.gear_select, u.sleeve_force)
    return trace
