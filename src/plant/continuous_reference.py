"""High-accuracy continuous-time reference of the plant (an independent oracle).

The same right-hand sides (:func:`camt.plant.driveline.derivatives`) are integrated with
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


# ---------------------------------------------------------------------- force engagement
class ForceReferencePlant:
    """The force engagement model (PHYSICS.md §7) integrated independently: the sleeve ODE
    m_s x'' = F_act − F_det − c_s x' and the teeth angles δ_g' = (ω2 − i_g ω3)/i1(g) join
    the driveline in one `solve_ivp` (DOP853) state; every phase change is located by
    solve_ivp's events on the dense output. It shares with the core (`plant.c`: RK4 sleeve,
    exact driveline, angle rows, Illinois) only the equations and the phase rules, including
    the core's one discretization choice: the axial force on the cone is taken at the start
    of each segment (a communication step or the time after an event) and held over it.

    Scope: an engagement toward `gear_select` — free fly, cone slip and lock, ring indexing,
    the pass to the tips with the cone pressed (slip-out and re-lock), tooth-on-tooth,
    chamfer indexing, entry, flank impact, the end stop — and the engaged sleeve moving on
    to the end stop against the flank friction (μ_dog + tan β)|λ|/r_t,e, sticking when it
    stops; and the pull-out to neutral (held until the force balance gives, sliding out
    against the flank friction, unmesh, the free return to the neutral detent). A change of
    side and a re-selection while returning are not modelled (NotImplementedError).
    """

    FREE, CONE, BLOCKED, INDEXING, IN_TEETH, ENGAGED = range(6)

    def __init__(self, p: PlantParameters, initial: PlantInitialState,
                 rtol: float = 1e-12, atol: float = 1e-14) -> None:  # fmt: skip
        self.p = p
        self.rtol, self.atol = rtol, atol
        pitch = 2.0 * math.pi / p.teeth_count
        s = initial.sleeve
        angles = [p.dog_angle_initial % pitch] * p.n_gears
        self._y = np.concatenate([initial.state, [s.position, s.velocity], angles])
        self._side = s.side
        self._phase = self.ENGAGED if s.meshed else self.FREE
        self._ring = self._locked = False
        self._P = 0.0  # the axial force on the cone, held over the segment [N]
        self._direction = 0.0  # an engaged sleeve's sliding direction over the segment
        self._net = 0.0  # a stuck engaged sleeve's F_act − F_det [N]
        self._last: str | None = None
        self.t = 0.0
        self.events: list[PlantEvent] = []

    # ---- pieces
    def _ratio(self) -> float:
        return self.p.total_ratio(self._side) if self._side else 0.0

    def _closed(self) -> bool:
        return self._phase == self.ENGAGED or self._locked

    def _passing(self, y) -> bool:
        return self._phase == self.FREE and self._ring and y[_SX] < self.p.teeth_position

    def _u(self, y) -> float:
        """δ of the sleeve's gear reduced to (−p/2, p/2] around the entry window."""
        pitch = 2.0 * math.pi / self.p.teeth_count
        u = math.fmod(y[N_STATES + 1 + self._side], pitch)
        u += pitch if u < 0.0 else 0.0
        return u - pitch if u > 0.5 * pitch else u

    def _actuator(self, x_ref, F_lim, x, v) -> float:
        p = self.p
        return min(F_lim, max(-F_lim, p.actuator_stiffness * (x_ref - x) - p.actuator_damping * v))

    def _detent(self, x) -> float:
        p = self.p
        return 0.0 if abs(x) >= p.detent_width else (
            p.detent_force * math.sin(math.pi * x / p.detent_width))  # fmt: skip

    def _coupling(self, y) -> float:
        return driveline.coupling_torque(self.p, y[:N_STATES], self._ratio())

    def _hold(self) -> float:
        """(μ_dog + tan β)/r_t,e [1/m]: the flanks hold the sleeve with this times |λ|."""
        p = self.p
        return (p.mu_dog + math.tan(p.back_taper)) / p.teeth_radius

    def _ring_capacity(self, P) -> float:
        p = self.p
        return min(p.cone_torque_static(P), P * p.teeth_radius / math.tan(p.chamfer_angle))

    # ---- one segment
    def _rhs(self, u: PlantInputs, x_ref, T_syn, moving):
        p, n = self.p, self.p.n_gears
        closed, ratio = self._closed(), self._ratio()
        ratios = [p.total_ratio(g) for g in range(1, n + 1)]

        def f(_t, y):
            v = 0.5 * p.r_t * (y[W5] + y[W7])
            T_V = road_load.road_torque(p, v, u.road_grade)
            dy = np.zeros(N_STATES + 2 + n)
            x = y[:N_STATES].copy()
            if closed:
                x[W2] = ratio * x[W3]
            dy[:N_STATES] = driveline.derivatives(p, x, u.motor_voltage, T_syn, T_V, closed,
                                                  ratio)  # fmt: skip
            for g in range(n):
                dy[N_STATES + 2 + g] = (x[W2] - ratios[g] * x[W3]) / p.gear_ratios[g]
            if moving:
                xs, vs = y[_SX], y[_SV]
                F = self._actuator(x_ref, u.sleeve_force, xs, vs)
                if self._phase == self.ENGAGED:  # flank friction against the sliding
                    F -= self._direction * self._hold() * abs(self._coupling(y))
                dy[_SX] = vs
                dy[_SV] = (F - self._detent(xs) - p.sleeve_damping * vs) / p.sleeve_mass
            return dy

        return f

    def _lock(self, t, slip) -> None:
        ratio = self._ratio()
        w3, _ = driveline.lock_momentum(self.p, self._y, ratio)
        self._y[W3], self._y[W2] = w3, ratio * w3
        self._locked = True
        self.events.append(PlantEvent(t, "lock", self._side, float(slip)))

    def _index_ring(self, t, lam) -> None:
        self._ring, self._phase = True, self.FREE
        self.events.append(PlantEvent(t, "ring_index", self._side, float(lam)))

    def _resolve(self, u: PlantInputs, t: float):
        """(x_ref, T_syn, moving) at t, with the immediate switches (the core's rules)."""
        p, y = self.p, self._y
        last, self._last = self._last, None
        if self._side == 0 and u.gear_select != 0:
            self._side = u.gear_select
        engaging = bool(self._side and u.gear_select == self._side and u.sleeve_force > 0.0)
        if not engaging and (
            self._phase not in (self.ENGAGED, self.FREE)
            or (u.gear_select != 0 and u.gear_select != self._side)
        ):
            raise NotImplementedError("the force reference pulls out to neutral only")
        x_ref, T_syn = (p.sleeve_travel if engaging else 0.0), 0.0
        if self._phase == self.FREE and self._ring and not engaging and y[_SX] < p.free_fly_gap:
            self._ring = False  # back behind the ring
        if engaging and (self._phase == self.CONE or self._passing(y)):
            vs = 0.0 if self._phase == self.CONE else y[_SV]
            P = self._P = self._actuator(x_ref, u.sleeve_force, y[_SX], vs)
            if self._phase == self.CONE or P > 0.0:
                lam = self._coupling(y)
                if self._locked and abs(lam) > p.cone_torque_static(P):
                    self._locked, last = False, "cone_slip"
                    self.events.append(PlantEvent(t, "cone_slip", self._side, lam))
                if not self._locked:
                    slip = y[W2] - self._ratio() * y[W3]
                    can = abs(lam) < p.cone_torque_static(P) and last != "cone_slip"
                    if abs(slip) <= p.lock_slip_tolerance and can:
                        self._lock(t, slip)
                        lam = self._coupling(self._y)
                    else:
                        direction = slip if abs(slip) > p.lock_slip_tolerance else lam
                        T_syn = math.copysign(p.cone_torque_dynamic(P), direction)
                if (self._locked and self._phase == self.CONE
                        and abs(lam) < self._ring_capacity(P)):  # fmt: skip
                    self._index_ring(t, lam)
            else:
                self._locked = False
        elif not engaging:
            self._locked = False
        elif self._phase == self.INDEXING:
            F = self._actuator(x_ref, u.sleeve_force, y[_SX], 0.0)
            T_ring = F * p.teeth_radius / math.tan(p.chamfer_angle)
            T_syn = math.copysign(T_ring / p.gear_ratios[self._side - 1], self._u(y))
        moving = self._phase in (self.FREE, self.IN_TEETH)
        if self._phase == self.IN_TEETH and y[_SV] == 0.0 and y[_SX] >= p.sleeve_travel:
            moving = False
        self._net = 0.0
        if self._phase == self.ENGAGED:
            if y[_SV] != 0.0:
                moving, self._direction = True, math.copysign(1.0, y[_SV])
            else:
                net = self._actuator(x_ref, u.sleeve_force, y[_SX], 0.0) - self._detent(y[_SX])
                hold = self._hold() * abs(self._coupling(y))
                at_stop = y[_SX] >= p.sleeve_travel and net >= 0.0
                if at_stop or (abs(net) <= hold and last != "pull_out"):
                    self._net = 0.0 if at_stop else net  # stuck
                else:
                    moving, self._direction = True, math.copysign(1.0, net)
                    if net < 0.0 and last != "pull_out":
                        self.events.append(PlantEvent(t, "pull_out", self._side,
                                                      self._coupling(y)))  # fmt: skip
        if not moving:
            self._y[_SV] = 0.0
        return x_ref, T_syn, moving

    def _events(self, x_ref, T_syn, moving):
        p, y = self.p, self._y
        ratio = self._ratio()
        pitch = 2.0 * math.pi / p.teeth_count
        half_b, edge = 0.5 * p.teeth_backlash, 0.5 * (pitch - p.flat_tip_width)
        k = N_STATES + 1 + self._side
        u0, d0 = self._u(y), y[k]
        out = []

        def make(kind, fun, direction):
            fun.terminal, fun.direction, fun.kind = True, direction, kind
            out.append(fun)

        def crossing(value):  # δ − (δ where u reaches `value`, u unwrapped in the segment)
            at = d0 + (value - u0)
            return lambda t, y: y[k] - at

        if self._phase == self.FREE and moving and x_ref > 0.0:
            if not self._ring:
                make("contact", lambda t, y: y[_SX] - p.free_fly_gap, 1.0)
            elif y[_SX] < p.teeth_position:
                make("tips", lambda t, y: y[_SX] - p.teeth_position, 1.0)
        if self._phase == self.FREE and moving and x_ref == 0.0 and y[_SX] > p.neutral_tolerance:
            make("neutral", lambda t, y: y[_SX] - p.neutral_tolerance, -1.0)
        if self._phase == self.ENGAGED and moving:
            make("unmesh", lambda t, y: y[_SX] - p.teeth_position, -1.0)
        if T_syn != 0.0 and self._phase in (self.CONE, self.FREE):
            sign = math.copysign(1.0, T_syn)
            make("slip_zero", lambda t, y: sign * (y[W2] - ratio * y[W3]), -1.0)
        if self._locked:
            cap = p.cone_torque_static(self._P)
            make("cone_slip", lambda t, y: abs(self._coupling(y)) - cap, 1.0)
            if self._phase == self.CONE:
                ring = self._ring_capacity(self._P)
                make("ring_index", lambda t, y: abs(self._coupling(y)) - ring, -1.0)
        if self._phase == self.INDEXING:
            s = 1.0 if u0 > 0.0 else -1.0
            make("enter", crossing(s * half_b), -s)
            make("tooth_on_tooth", crossing(s * edge), s)
        if self._phase == self.BLOCKED:
            s = 1.0 if u0 > 0.0 else -1.0
            make("indexing", crossing(s * edge), -s)
            make("indexing", crossing(s * (pitch - edge)), s)
        if self._phase == self.IN_TEETH:
            make("impact", crossing(half_b), 1.0)
            make("impact", crossing(-half_b), -1.0)
        if self._phase in (self.IN_TEETH, self.ENGAGED) and moving and y[_SX] < p.sleeve_travel:
            make("stop", lambda t, y: y[_SX] - p.sleeve_travel, 1.0)
        if self._phase == self.ENGAGED and moving and y[_SV] != 0.0:
            make("stick", lambda t, y: y[_SV], -self._direction)
        if self._phase == self.ENGAGED and not moving and self._net != 0.0:
            limit = abs(self._net) / self._hold()
            make("pull_out", lambda t, y: abs(self._coupling(y)) - limit, -1.0)
        return out

    def _apply(self, kind, t, u: PlantInputs) -> None:
        p, y = self.p, self._y
        ratio = self._ratio()
        self._last = kind
        if kind == "contact":
            self.events.append(PlantEvent(t, kind, self._side, float(y[_SX])))
            y[_SX], y[_SV] = p.free_fly_gap, 0.0
            self._phase = self.CONE
        elif kind == "slip_zero":
            lam = self._coupling(y)
            if abs(lam) < p.cone_torque_static(self._P):
                self._lock(t, y[W2] - ratio * y[W3])
                lam = self._coupling(self._y)
                if self._phase == self.CONE and abs(lam) < self._ring_capacity(self._P):
                    self._index_ring(t, lam)
            else:
                self.events.append(PlantEvent(t, "slip_reversal", self._side, lam))
        elif kind == "cone_slip":
            self._locked = False
            self.events.append(PlantEvent(t, kind, self._side, self._coupling(y)))
        elif kind == "ring_index":
            self._index_ring(t, self._coupling(y))
        elif kind == "tips":
            self._locked = False  # past the ring: the cone is released
            uu = self._u(y)
            self.events.append(PlantEvent(t, kind, self._side, uu))
            pitch = 2.0 * math.pi / p.teeth_count
            y[_SX] = p.teeth_position
            if abs(uu) < 0.5 * p.teeth_backlash:
                self._phase = self.IN_TEETH
            else:
                y[_SV] = 0.0
                flat = abs(uu) > 0.5 * (pitch - p.flat_tip_width)
                self._phase = self.BLOCKED if flat else self.INDEXING
                self.events.append(PlantEvent(t, "tooth_on_tooth" if flat else "indexing",
                                              self._side, uu))  # fmt: skip
        elif kind in ("enter", "tooth_on_tooth", "indexing"):
            self.events.append(PlantEvent(t, kind, self._side, self._u(y)))
            self._phase = {"enter": self.IN_TEETH, "tooth_on_tooth": self.BLOCKED,
                           "indexing": self.INDEXING}[kind]  # fmt: skip
        elif kind == "impact":
            slip = y[W2] - ratio * y[W3]
            w3, _ = driveline.lock_momentum(p, y, ratio)
            y[W3], y[W2] = w3, ratio * w3
            self.events.append(PlantEvent(t, kind, self._side, float(slip)))
            self._phase = self.ENGAGED
        elif kind == "stop":
            self.events.append(PlantEvent(t, kind, self._side, float(y[_SV])))
            y[_SX], y[_SV] = p.sleeve_travel, 0.0
        elif kind == "stick":
            self.events.append(PlantEvent(t, kind, self._side, self._coupling(y)))
            y[_SV] = 0.0
        elif kind == "pull_out":
            self.events.append(PlantEvent(t, kind, self._side, self._coupling(y)))
        elif kind == "unmesh":
            self.events.append(PlantEvent(t, kind, self._side, float(y[_SX])))
            y[_SX] = p.teeth_position
            self._phase = self.FREE
        elif kind == "neutral":
            self.events.append(PlantEvent(t, kind, self._side, float(y[_SX])))
            y[_SX] = p.neutral_tolerance

    def advance(self, t0: float, t1: float, u: PlantInputs) -> None:
        """Integrate from t0 to t1 with `u` held."""
        t = t0
        for _ in range(64):
            x_ref, T_syn, moving = self._resolve(u, t)
            events = self._events(x_ref, T_syn, moving)
            sol = solve_ivp(self._rhs(u, x_ref, T_syn, moving), (t, t1), self._y,
                            method="DOP853", rtol=self.rtol, atol=self.atol,
                            events=events or None, dense_output=True)  # fmt: skip
            if sol.status < 0:
                raise RuntimeError(f"force reference failed at t = {t}: {sol.message}")
            t_end, kind = t1, None
            if sol.status == 1:
                hits = [(te[0], f.kind) for te, f in zip(sol.t_events, events, strict=True)
                        if len(te)]  # fmt: skip
                t_end, kind = min(hits)
            self._y = sol.sol(t_end) if kind else sol.y[:, -1].copy()
            if self._closed():
                self._y[W2] = self._ratio() * self._y[W3]
            t = t_end
            if kind is not None:
                self._apply(kind, t, u)
            if kind is None or t >= t1:
                break
        self.t = t1

    @property
    def state(self) -> np.ndarray:
        """The 14 driveline states."""
        return self._y[:N_STATES].copy()

    @property
    def sleeve(self) -> tuple[float, float]:
        """Sleeve position [m] and velocity [m/s]."""
        return float(self._y[_SX]), float(self._y[_SV])
