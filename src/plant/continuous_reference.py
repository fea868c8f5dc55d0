"""High-accuracy continuous-time reference of the plant (an independent oracle).

The same right-hand sides (:func:`plant.driveline.derivatives`) are integrated with
`scipy.integrate.solve_ivp` (DOP853, tight tolerances) with

* the road load evaluated continuously from the state (no first-order hold),
* the sleeve servo integrated as an ODE (no closed form),
* every mode switch found by solve_ivp's event location on the dense output.

It shares with the fixed-step plant only the equations and the synchronizer's rules (which
regime follows which event), not the integration, the event location or the hold of the
road load. It is ~100× slower and meant for tests and benchmarks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from . import driveline, road_load
from .parameters import PlantParameters
from .plant import PlantEvent, PlantInitialState, PlantInputs
from .state import N_STATES, PHI3, PHI5, THETA_V, W1, W2, W3, W4, W5, W6, W7
from .synchronizer import Regime, SleeveModel, SleeveState

_SX = N_STATES  # sleeve position index in the extended state
_SV = N_STATES + 1  # sleeve velocity index


@dataclass(frozen=True)
class ReferenceSample:
    """Reference outputs at one time."""

    time: float
    vehicle_speed: float
    vehicle_acceleration: float
    vehicle_jerk: float
    motor_speed: float
    motor_current: float
    output_speed: float
    sleeve_position: float
    engaged_gear: int


class ReferencePlant:
    """Continuous-time reference with the interface `advance(t0, t1, inputs, sample_times)`."""

    def __init__(
        self,
        p: PlantParameters,
        initial: PlantInitialState,
        rtol: float = 1e-11,
        atol: float = 1e-12,
    ) -> None:
        self.p = p
        self.rtol, self.atol = rtol, atol
        self._sm = SleeveModel(p)
        self._y = np.concatenate(
            [initial.state, [initial.sleeve.position, initial.sleeve.velocity]]
        )
        s = initial.sleeve
        self._side, self._locked, self._meshed = s.side, s.cone_locked, s.meshed
        self.t = 0.0
        self._last_event: str | None = None
        self.events: list[PlantEvent] = []

    # ------------------------------------------------------------------ model pieces
    def _sleeve(self) -> SleeveState:
        y = self._y
        return SleeveState(float(y[_SX]), float(y[_SV]), self._side, self._locked, self._meshed)

    def _ratio(self) -> float:
        return self.p.total_ratio(self._side) if self._side else 0.0

    def _coupling(self, y) -> float:
        return driveline.coupling_torque(self.p, y[:N_STATES], self._ratio())

    def _rhs(self, regime: Regime, u: PlantInputs, cone: float):
        p = self.p
        closed = self._locked or self._meshed
        ratio = self._ratio()
        servo = self._sm.servo(regime)

        def f(_t, y):
            v = 0.5 * p.r_t * (y[W5] + y[W7])
            T_V = road_load.road_torque(p, v, u.road_grade)
            dy = np.empty(N_STATES + 2)
            dy[:N_STATES] = driveline.derivatives(p, y, u.motor_voltage, cone, T_V, closed, ratio)
            if servo is None:
                dy[_SX] = dy[_SV] = 0.0
            else:
                w = servo.omega
                dy[_SX] = y[_SV]
                dy[_SV] = w * w * (servo.target - y[_SX]) - 2.0 * w * y[_SV]
            return dy

        return f

    def _events(self, regime: Regime, u: PlantInputs, cone: float):
        """Event functions (each terminal, with a direction) for the current regime."""
        p = self.p
        ratio = self._ratio()
        out = []

        def make(kind, fun, direction):
            fun.terminal, fun.direction, fun.kind = True, direction, kind
            out.append(fun)

        if regime is Regime.FREE_FLY:
            make("contact", lambda t, y: y[_SX] - p.free_fly_gap, 1.0)
        if regime is Regime.HUB and not self._meshed:
            make("mesh", lambda t, y: y[_SX] - p.mesh_position, 1.0)
        if regime is Regime.RETURN:
            if self._meshed:
                make("unmesh", lambda t, y: y[_SX] - p.mesh_position, -1.0)
            make("neutral", lambda t, y: y[_SX] - p.neutral_tolerance, -1.0)
        if regime is Regime.BLOCKED and cone != 0.0:
            sign = math.copysign(1.0, cone)
            make("slip_zero", lambda t, y: sign * (y[W2] - ratio * y[W3]), -1.0)
        if self._locked and not self._meshed:
            cap = p.cone_torque_static(u.sleeve_force)
            make("cone_slip", lambda t, y: self._coupling(y) - cap, 1.0)
            make("cone_slip", lambda t, y: -self._coupling(y) - cap, 1.0)
        if regime is Regime.HELD:
            rel = p.dog_release_torque
            make("dog_release", lambda t, y: self._coupling(y) - rel, -1.0)
            make("dog_release", lambda t, y: -self._coupling(y) - rel, -1.0)
        if regime is Regime.RETURN and self._meshed:
            rel = p.dog_release_torque
            make("dog_grab", lambda t, y: self._coupling(y) - rel, 1.0)
            make("dog_grab", lambda t, y: -self._coupling(y) - rel, 1.0)
        return out

    def _resolve(self, u: PlantInputs, t: float) -> tuple[Regime, float]:
        """Selection, immediate switches, regime and cone torque at time t."""
        p = self.p
        s = self._sm.select(self._sleeve(), u.gear_select)
        self._side, self._locked, self._meshed = s.side, s.cone_locked, s.meshed
        lam = self._coupling(self._y) if self._side else 0.0
        cap = p.cone_torque_static(u.sleeve_force)
        if self._locked and not self._meshed and abs(lam) > cap:
            self._locked = False
            self.events.append(PlantEvent(t, "cone_slip", self._side, lam))
        # solve_ivp puts an event on either side of its root: the event just applied decides,
        # not a re-test of the condition it was located on
        last, self._last_event = self._last_event, None
        lam_regime = {"dog_release": 0.0, "dog_grab": math.inf}.get(last, lam)
        regime = self._sm.regime(self._sleeve(), u.gear_select, u.sleeve_force, lam_regime)
        if self._sm.servo(regime) is None:
            self._y[_SV] = 0.0  # held by the teeth, blocked at the cone, or the actuator off
        if regime is Regime.BLOCKED:
            ratio = self._ratio()
            slip = self._y[W2] - ratio * self._y[W3]
            if abs(slip) <= p.lock_slip_tolerance and abs(lam) < cap and last != "cone_slip":
                self._lock(t, slip)
                return self._sm.regime(self._sleeve(), u.gear_select, u.sleeve_force, lam), 0.0
            direction = slip if abs(slip) > p.lock_slip_tolerance else lam
            return regime, math.copysign(p.cone_torque_dynamic(u.sleeve_force), direction)
        return regime, 0.0

    def _lock(self, t: float, slip: float) -> None:
        ratio = self._ratio()
        w3, _ = driveline.lock_momentum(self.p, self._y, ratio)
        self._y[W3], self._y[W2], self._y[_SV] = w3, ratio * w3, 0.0
        self._locked = True
        self.events.append(PlantEvent(t, "lock", self._side, float(slip)))

    def _apply(self, kind: str, t: float, u: PlantInputs) -> None:
        p = self.p
        y = self._y
        self._last_event = kind
        if kind == "slip_zero":
            lam = self._coupling(y)
            if abs(lam) < p.cone_torque_static(u.sleeve_force):
                self._lock(t, y[W2] - self._ratio() * y[W3])
            else:
                self.events.append(PlantEvent(t, "slip_reversal", self._side, lam))
        elif kind == "cone_slip":
            self._locked = False
            y[_SV] = 0.0
            self.events.append(PlantEvent(t, "cone_slip", self._side, self._coupling(y)))
        elif kind in ("dog_release", "dog_grab"):
            self.events.append(PlantEvent(t, kind, self._side, self._coupling(y)))
            if kind == "dog_grab":
                y[_SV] = 0.0
        else:
            self.events.append(PlantEvent(t, kind, self._side, float(y[_SX])))
            s = self._sm.apply_event(self._sleeve(), kind)
            y[_SX], y[_SV] = s.position, s.velocity
            self._side, self._locked, self._meshed = s.side, s.cone_locked, s.meshed

    # ------------------------------------------------------------------ integration
    def advance(self, t0: float, t1: float, u: PlantInputs, sample_times) -> list[ReferenceSample]:
        """Integrate from t0 to t1 with `u` held; return samples at `sample_times` in (t0, t1]."""
        if abs(t0 - self.t) > 1e-9 * max(1.0, abs(t0)):
            raise ValueError(f"reference is at t = {self.t}, asked to start at {t0}")
        pending = [float(s) for s in sample_times]
        samples: list[ReferenceSample] = []
        t = t0
        for _ in range(64):
            regime, cone = self._resolve(u, t)
            events = self._events(regime, u, cone)
            t_eval = [s for s in pending if s > t]
            sol = solve_ivp(
                self._rhs(regime, u, cone),
                (t, t1),
                self._y,
                method="DOP853",
                rtol=self.rtol,
                atol=self.atol,
                events=events or None,
                dense_output=True,
            )
            if sol.status < 0:
                raise RuntimeError(f"reference integration failed at t = {t}: {sol.message}")
            t_end = t1
            kind = None
            if sol.status == 1:
                hits = [
                    (te[0], f.kind) for te, f in zip(sol.t_events, events, strict=True) if len(te)
                ]
                t_end, kind = min(hits)
            for s in t_eval:
                if s <= t_end:
                    samples.append(self._sample(s, sol.sol(s), u, regime, cone))
            pending = [s for s in pending if s > t_end]
            self._y = sol.sol(t_end) if kind else sol.y[:, -1].copy()
            if self._locked or self._meshed:
                self._y[W2] = self._ratio() * self._y[W3]
            t = t_end
            if kind is not None:
                self._apply(kind, t, u)
            if kind is None or t >= t1:
                break
        self.t = t1
        return samples

    def _sample(self, t, y, u: PlantInputs, regime: Regime, cone: float) -> ReferenceSample:
        p = self.p
        closed = self._locked or self._meshed
        v = 0.5 * p.r_t * (y[W5] + y[W7])
        T_V = road_load.road_torque(p, v, u.road_grade)
        dy = driveline.derivatives(
            p, y[:N_STATES], u.motor_voltage, cone, T_V, closed, self._ratio()
        )
        a = 0.5 * p.r_t * (dy[W5] + dy[W7])
        dT_V = road_load.resistance_torque_slope(p, v, u.road_grade) * a
        # second derivatives of ω5, ω7 from differentiating their equations of motion
        d2w5 = (-p.K3 * dy[PHI3] - p.C3 * (dy[W5] - dy[W4]) - 0.5 * dT_V) / p.J5
        d2w7 = (-p.K5 * dy[PHI5] - p.C5 * (dy[W7] - dy[W6]) - 0.5 * dT_V) / p.J7
        return ReferenceSample(
            time=float(t),
            vehicle_speed=float(v),
            vehicle_acceleration=float(a),
            vehicle_jerk=float(0.5 * p.r_t * (d2w5 + d2w7)),
            motor_speed=float(y[W1]),
            motor_current=float(y[0]),
            output_speed=float(y[W3]),
            sleeve_position=float(y[_SX]),
            engaged_gear=self._side if self._meshed else 0,
        )

    @property
    def vehicle_position(self) -> float:
        return self.p.r_t * float(self._y[THETA_V])
