"""A minimal sampled driver that takes the plant alone through gear shifts.

This is *not* the shift controller (that is :mod:`controller`): it is a small, deterministic
test and demo driver, sampled every `sample_period`, that exercises every synchronizer event
(dog release under load, unmesh, free fly, cone slip and lock, mesh) so that the plant can be
checked against the continuous-time reference with exactly the same input history.

Voltage law: V = Ke ω1 + R I_ref + L ω_c (I_ref − I), back-EMF feed-forward plus a
proportional current loop (stable for the sampled RL plant at ω_c·T_s = 0.5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .parameters import PlantParameters
from .plant import PlantInputs, PlantOutputs


@dataclass
class ScriptedShifts:
    """Drive at `torque`, then shift through `gears` in turn, one shift every `interval`.

    Args:
        p: plant parameters (for the motor constants and ratios).
        start_gear: gear engaged at the start.
        gears: the target gear of each shift, e.g. (2, 1) for an upshift then a downshift.
        torque: driving torque demand [N·m].
        first_shift: time of the first shift request [s].
        interval: time between shift requests [s].
        ramp: duration of torque release and reinstatement [s].
        sync_offset: motor speed left above synchronous speed for the cone to remove [rad/s].
        sleeve_force: actuator force during disengage and engage [N].
        sample_period: the driver's sample period [s]; inputs are held in between.
        road_grade: constant road grade [rad].
    """

    p: PlantParameters
    start_gear: int = 1
    gears: tuple[int, ...] = (2, 1)
    torque: float = 200.0
    first_shift: float = 0.1
    interval: float = 0.8
    ramp: float = 0.05
    sync_offset: float = 8.0
    sleeve_force: float = 500.0
    sample_period: float = 1e-3
    current_bandwidth: float = 500.0
    speed_bandwidth: float = 30.0
    road_grade: float = 0.0
    _phase: str = field(default="drive", init=False)
    _gear: int = field(default=0, init=False)
    _target: int = field(default=0, init=False)
    _shift_index: int = field(default=0, init=False)
    _phase_start: float = field(default=0.0, init=False)
    _held: PlantInputs | None = field(default=None, init=False)
    _next_sample: int = field(default=0, init=False)
    phases: list[tuple[float, str]] = field(default_factory=list, init=False)

    def __post_init__(self) -> None:
        self._gear = self.start_gear

    def inputs(self, t: float, y: PlantOutputs) -> PlantInputs:
        """Inputs for the communication step starting at t, given the outputs at t."""
        k = round(t / self.sample_period)
        if self._held is not None and (
            k < self._next_sample or abs(t - k * self.sample_period) > 1e-9
        ):
            return self._held
        self._next_sample = k + 1
        self._held = self._sample(t, y)
        return self._held

    def _enter(self, phase: str, t: float) -> None:
        self._phase, self._phase_start = phase, t
        self.phases.append((t, phase))

    def _sample(self, t: float, y: PlantOutputs) -> PlantInputs:
        p = self.p
        s = (t - self._phase_start) / self.ramp
        gear_select, force, i_ref = self._gear, 0.0, self.torque / p.KT
        if self._phase == "drive":
            due = self.first_shift + self._shift_index * self.interval
            if self._shift_index < len(self.gears) and t >= due:
                self._target = self.gears[self._shift_index]
                self._shift_index += 1
                self._enter("release", t)
                s = 0.0
        if self._phase == "release":
            i_ref *= _cosine_down(s)
            if s >= 1.0:
                self._enter("disengage", t)
        if self._phase == "disengage":
            gear_select, force, i_ref = 0, self.sleeve_force, 0.0
            if y.engaged_gear == 0 and y.sleeve_position <= p.neutral_tolerance:
                self._enter("sync", t)
        if self._phase == "sync":
            gear_select, force = 0, self.sleeve_force
            target = p.total_ratio(self._target) * y.wheel_speed + self.sync_offset
            error = y.motor_speed - target
            inertia = p.J1 + p.J2
            i_ref = -inertia * self.speed_bandwidth * error / p.KT
            i_ref = max(-self.torque / p.KT, min(self.torque / p.KT, i_ref))
            if abs(error) < 1.0:
                self._enter("engage", t)
        if self._phase == "engage":
            gear_select, force, i_ref = self._target, self.sleeve_force, 0.0
            if y.engaged_gear == self._target and y.sleeve_position >= 0.95 * p.sleeve_travel:
                self._gear = self._target
                self._enter("reinstate", t)
                s = 0.0
        if self._phase == "reinstate":
            gear_select = self._gear
            i_ref *= 1.0 - _cosine_down(s)
            if s >= 1.0:
                self._enter("drive", t)
        voltage = (
            p.Ke * y.motor_speed
            + p.R * i_ref
            + p.L * self.current_bandwidth * (i_ref - y.motor_current)
        )
        voltage = max(-p.V_dc, min(p.V_dc, voltage))
        return PlantInputs(voltage, gear_select, force, self.road_grade)


def _cosine_down(s: float) -> float:
    """1 → 0 over s ∈ [0, 1], smooth at the ends."""
    if s <= 0.0:
        return 1.0
    if s >= 1.0:
        return 0.0
    return 0.5 * (1.0 + math.cos(math.pi * s))
