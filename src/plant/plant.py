"""The stateful plant: one `step(t, h, inputs)` per communication step.

Within a step the transmission mode is fixed between events, and each mode is integrated
exactly (:mod:`plant.discretization`). Events — cone contact, cone lock (slip zero with the
torque within the static capacity), cone slip-out, dog teeth mesh / unmesh, release of a
sleeve held by the dog torque, the neutral detent — are located inside the step (to
round-off, by bracketing on the exact solution), not quantized to h. At a lock the
generalized momentum about θ3 is conserved and ΔE_lock is booked as dissipation.

A rejected step (bad input, non-finite result) raises a typed error and leaves the plant
exactly as it was.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from . import driveline, road_load
from .discretization import Discretizer, Mode, row_of
from .energy import Z_SLOPE, Z_U, EnergyAccount, stored_energy
from .errors import PlantInputError, PlantStateError
from .parameters import PlantParameters
from .state import (
    N_STATES,
    PHI3,
    PHI5,
    U_TSYN,
    W2,
    W3,
    W4,
    W5,
    W6,
    W7,
)
from .synchronizer import Regime, SleeveModel, SleeveState

#: More events than this inside one communication step means a chattering (Zeno) model.
MAX_EVENTS_PER_STEP = 32
#: A step's t may differ from the plant's time by this relative amount (t_k = t0 + k·h).
TIME_TOLERANCE = 1e-9
_HALF_PI = 0.5 * math.pi


class PlantInputs(NamedTuple):
    """Inputs held over one communication step."""

    motor_voltage: float = 0.0  # [V], |V| <= V_dc
    gear_select: int = 0  # [-] 0 = pull the sleeve to neutral, g = move it toward gear g
    sleeve_force: float = 0.0  # [N] >= 0, axial force on the cone; 0 = actuator off
    road_grade: float = 0.0  # [rad] road incline, uphill positive


class PlantOutputs(NamedTuple):
    """Plant outputs at the end of a step (SI units)."""

    time: float  # [s]
    motor_speed: float  # ω1 [rad/s]
    motor_current: float  # I [A]
    motor_torque: float  # T_EM = KT·I [N·m]
    sync_speed: float  # ω2, synchronizer side [rad/s]
    output_speed: float  # ω3, transmission output at differential speed [rad/s]
    wheel_speed: float  # (ω4+ω6)/2, mean hub speed [rad/s]
    vehicle_speed: float  # v = r_t(ω5+ω7)/2 [m/s]
    vehicle_acceleration: float  # dv/dt [m/s²]
    vehicle_jerk: float  # d²v/dt², analytic (PHYSICS.md §6) [m/s³]
    vehicle_position: float  # distance travelled [m]
    engaged_gear: int  # gear whose dog teeth carry torque, 0 = none [-]
    sleeve_position: float  # toward the sleeve's gear, 0 = neutral [m]
    sync_slip_speed: float  # ω2 − i_T ω3 toward the sleeve's gear, 0 in neutral [rad/s]
    dog_torque: float  # λ carried by the dog teeth [N·m]
    cone_torque: float  # torque carried by the cone (slipping or locked) [N·m]
    energy_input: float  # ∫V·I dt [J]
    energy_stored: float  # kinetic + elastic + magnetic + potential, change since start [J]
    energy_dissipated: float  # all losses including ΔE_lock [J]
    energy_road_work: float  # work against rolling resistance and drag [J]


@dataclass(frozen=True)
class PlantInitialState:
    """A complete plant state: continuous state, sleeve, and the inputs that hold it."""

    state: np.ndarray
    sleeve: SleeveState
    motor_voltage: float = 0.0
    road_grade: float = 0.0


@dataclass(frozen=True)
class PlantEvent:
    """An event located inside a step: its time [s], kind, gear and a detail value."""

    time: float
    kind: str
    gear: int
    detail: float = 0.0


class _Resolved(NamedTuple):
    sleeve: SleeveState
    regime: Regime
    mode: Mode
    cone_torque: float
    lock_loss: float
    x: np.ndarray


class Plant:
    """Motor, 7-DOF driveline, synchronizer and road load of a clutchless-AMT EV.

    Args:
        params: plant parameters (defaults: PHYSICS.md §4).
        initial: the initial state, e.g. from :func:`plant.initial_state.consistent_initial_state`;
            default: standstill in neutral.
        start_time: time of the initial state [s].
    """

    def __init__(
        self,
        params: PlantParameters | None = None,
        initial: PlantInitialState | None = None,
        start_time: float = 0.0,
    ) -> None:
        self.p = params if params is not None else PlantParameters()
        if initial is None:
            initial = PlantInitialState(np.zeros(N_STATES), SleeveState())
        if not math.isfinite(start_time):
            raise PlantInputError(f"start_time = {start_time!r} s is not finite")
        self._disc = Discretizer(self.p)
        self._sleeve_model = SleeveModel(self.p)
        gears = range(1, 1 + self.p.n_gears)
        self._ratios = (0.0, *(self.p.total_ratio(g) for g in gears))
        self._lambda_rows = {g: row_of(self.p, self._coupling(g)) for g in gears}
        self._modes = {
            (closed, g): Mode(closed, g)
            for closed in (False, True)
            for g in range(len(self._ratios))
        }
        q = self.p
        self._k = (q.r_t, q.K1, q.K2, q.K3, q.K4, q.K5, q.C1, q.C2, q.C3, q.C4, q.C5, q.C_T,
                   q.J4, q.J5, q.J6, q.J7, q.Jeq, q.J2, q.KT)  # fmt: skip
        self._kinetic_weights = (q.J1, q.L)
        self._cone_static = self.p.cone_torque_static(1.0)
        self._cone_dynamic = self.p.cone_torque_dynamic(1.0)
        x = np.array(initial.state, dtype=float)
        if x.shape != (N_STATES,) or not np.all(np.isfinite(x)):
            raise PlantInputError(f"initial state must be {N_STATES} finite numbers, got {x!r}")
        self._check_coupled(x, initial.sleeve)
        self._x = x
        self._sleeve = initial.sleeve
        self._t = float(start_time)
        gear = initial.sleeve.side if initial.sleeve.meshed else 0
        self._inputs = PlantInputs(initial.motor_voltage, gear, 0.0, initial.road_grade)
        self._T_grade = road_load.grade_torque(self.p, initial.road_grade)
        self._energy = EnergyAccount(self._stored(x.tolist()))
        self._cone_torque_now = 0.0
        self._resolved_key: tuple | None = None
        self._resolved: _Resolved | None = None
        self._quiet: tuple | None = None  # (key, step matrices) of a step where nothing happens
        self.events: list[PlantEvent] = []
        self._outputs = self._make_outputs(x.tolist(), self._sleeve, self._inputs, 0.0)

    # ---------------------------------------------------------------- public views
    @property
    def time(self) -> float:
        """Time of the current state [s]."""
        return self._t

    @property
    def state(self) -> np.ndarray:
        """Copy of the continuous state (layout of :mod:`plant.state`)."""
        return self._x.copy()

    @property
    def sleeve(self) -> SleeveState:
        return self._sleeve

    @property
    def outputs(self) -> PlantOutputs:
        """Outputs at the current time."""
        return self._outputs

    @property
    def energy(self) -> EnergyAccount:
        """The energy account since the initial state (a copy, stored energy up to date)."""
        acc = self._energy.copy()
        acc.stored = self._stored(self._x.tolist())
        return acc

    def snapshot(self) -> PlantInitialState:
        """The current state as a :class:`PlantInitialState` (to restart or compare)."""
        return PlantInitialState(
            self._x.copy(), self._sleeve, self._inputs.motor_voltage, self._inputs.road_grade
        )

    def get_state(self) -> dict:
        """The complete internal state as a JSON-serializable dict (for FMU get/set state).

        Caches (step matrices, the last resolved mode) are not state: they are rebuilt.
        Non-finite floats cannot occur in an accepted state.
        """
        return {
            "time": self._t,
            "x": self._x.tolist(),
            "sleeve": list(self._sleeve),
            "inputs": list(self._inputs),
            "flows": self._energy.flows.tolist(),
            "lock": self._energy.lock,
            "initial_stored": self._energy.initial_stored,
            "cone_torque": self._cone_torque_now,
            "n_events": len(self.events),
        }

    def set_state(self, state: dict) -> None:
        """Restore a state from :meth:`get_state` (events after it are dropped from the log)."""
        try:
            x = np.array(state["x"], dtype=float)
            sleeve = SleeveState(
                float(state["sleeve"][0]),
                float(state["sleeve"][1]),
                int(state["sleeve"][2]),
                bool(state["sleeve"][3]),
                bool(state["sleeve"][4]),
            )
            V, gear, force, grade = state["inputs"]
            inputs = PlantInputs(float(V), int(gear), float(force), float(grade))
            flows = np.array(state["flows"], dtype=float)
            t, lock = float(state["time"]), float(state["lock"])
            initial_stored = float(state["initial_stored"])
            cone, n_events = float(state["cone_torque"]), int(state["n_events"])
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise PlantInputError(f"not a plant state: {exc!r}") from None
        if x.shape != (N_STATES,) or flows.shape != self._energy.flows.shape:
            raise PlantInputError("not a plant state: wrong state or energy vector length")
        self._check_coupled(x, sleeve)
        self._x, self._sleeve, self._inputs, self._t = x, sleeve, inputs, t
        self._energy.flows, self._energy.lock = flows, lock
        self._energy.initial_stored = initial_stored
        self._cone_torque_now = cone
        self._T_grade = road_load.grade_torque(self.p, inputs.road_grade)
        self._resolved_key = self._resolved = self._quiet = None
        del self.events[n_events:]
        self._outputs = self._make_outputs(x.tolist(), sleeve, inputs, cone)

    def _check_coupled(self, x: np.ndarray, sleeve: SleeveState) -> None:
        """A closed transmission needs ω2 = i ω3: the first step would otherwise jump ω2."""
        if sleeve.coupled:
            if not 1 <= sleeve.side <= self.p.n_gears:
                raise PlantInputError(f"sleeve coupled to gear {sleeve.side}, which does not exist")
            i = self._ratios[sleeve.side]
            if abs(x[W2] - i * x[W3]) > 1e-9 * max(1.0, abs(x[W2])):
                raise PlantInputError(
                    f"state coupled in gear {sleeve.side} needs sync speed = i·output speed "
                    f"= {i * x[W3]!r} rad/s, got {x[W2]!r} rad/s"
                )

    # ---------------------------------------------------------------- stepping
    def step(self, t: float, h: float, inputs: PlantInputs) -> PlantOutputs:
        """Integrate from t to t + h with `inputs` held; return the outputs at t + h.

        Raises:
            PlantInputError: t, h or an input is invalid (the plant is unchanged).
            PlantStateError: the step produced a non-finite state or chattered (rolled back).
        """
        V, gear, force, grade, t, h = self._validate(t, h, inputs)
        p = self.p
        x = self._x
        v0 = self._outputs.vehicle_speed
        if grade == self._inputs.road_grade:
            T_grade, a0 = self._T_grade, self._outputs.vehicle_acceleration
        else:
            T_grade = road_load.grade_torque(p, grade)
            a0 = self._vehicle_acceleration(x, T_grade + road_load.resistance_torque(p, v0, grade))
        z = np.empty(Z_SLOPE + 1)
        z[:N_STATES] = x
        z[Z_U:] = (
            V,
            0.0,
            T_grade,
            road_load.resistance_torque(p, v0, grade),
            road_load.resistance_torque_slope(p, v0, grade) * a0,
        )
        sleeve = self._sleeve
        quiet = self._quiet
        if quiet is not None and quiet[0] == (sleeve, gear, force, h):
            # in gear with the sleeve settled (or the actuator off): no event can occur
            z, flows = quiet[1].advance_with_flows(z)
            lock_loss, events = 0.0, None
        else:
            z, sleeve, flows, lock_loss, events = self._integrate(z, sleeve, gear, force, t, h)
        x_new = z[:N_STATES]
        if sleeve.coupled:
            x_new[W2] = self._ratios[sleeve.side] * x_new[W3]  # keep the constraint exact
        xs = x_new.tolist()
        if not math.isfinite(math.fsum(xs)):
            raise PlantStateError(f"non-finite state after the step at t = {t!r} s (h = {h!r} s)")
        # commit
        self._x = x_new.copy()
        self._sleeve = sleeve
        self._t = t + h
        self._inputs = PlantInputs(V, gear, force, grade)
        self._T_grade = T_grade
        self._energy.flows += flows
        self._energy.lock += lock_loss
        self._cone_torque_now = float(z[Z_U + U_TSYN])
        if events:
            # an event (a slip reversal above all) can change what the last quiet step
            # resolved — the cone's direction — without changing the sleeve: drop both caches
            self.events.extend(events)
            self._quiet = None
            self._resolved_key = self._resolved = None
        self._outputs = self._make_outputs(xs, sleeve, self._inputs, self._cone_torque_now)
        return self._outputs

    # ---------------------------------------------------------------- internals
    def _integrate(self, z, sleeve: SleeveState, gear: int, force: float, t: float, h: float):
        """The general step: sub-steps between located events. Returns the new
        (z, sleeve, flows, lock loss, events)."""
        flows = None
        lock_loss = 0.0
        events: list[PlantEvent] = []
        elapsed = 0.0
        last_event = None
        for _ in range(MAX_EVENTS_PER_STEP):
            key = (sleeve, gear, force)
            if elapsed == 0.0 and key == self._resolved_key:
                r = self._resolved  # same sleeve, selection and force as the last quiet step
            else:
                r = self._resolve(sleeve, z, gear, force, t + elapsed, events, last_event)
            sleeve = r.sleeve
            if r.x is not None:
                z[:N_STATES] = r.x
                lock_loss += r.lock_loss
            z[Z_U + U_TSYN] = r.cone_torque
            remaining = h - elapsed
            model = self._disc.model(r.mode)
            if elapsed == 0.0:
                full = self._disc.step(r.mode, h)
                z_end, f = full.advance_with_flows(z)
            else:
                full, f = None, None
                z_end = model.transition(remaining) @ z
            event = self._next_event(r, z, z_end, remaining, force, model)
            if event is None and elapsed == 0.0 and r.x is None and not events:
                self._resolved_key, self._resolved = key, r  # reusable while nothing changes
            if event is None:
                if f is None:
                    f = model.step_matrices(remaining).flows(z)
                flows = f if flows is None else flows + f
                z = z_end
                sleeve = self._sleeve_model.advance(sleeve, r.regime, remaining)
                break
            tau, kind = event
            sm = full if (full is not None and tau >= h) else model.step_matrices(tau)
            f = sm.flows(z)
            flows = f if flows is None else flows + f
            z = sm.phi @ z
            sleeve = self._sleeve_model.advance(sleeve, r.regime, tau)
            elapsed = h if tau >= remaining else elapsed + tau
            sleeve, x_event, loss = self._apply_event(kind, sleeve, z, force, t + elapsed, events)
            last_event = kind
            z[:N_STATES] = x_event
            lock_loss += loss
            if elapsed >= h:
                break
        else:
            raise PlantStateError(
                f"more than {MAX_EVENTS_PER_STEP} mode events in the step at t = {t!r} s "
                f"(h = {h!r} s): the synchronizer chatters; events: {[e.kind for e in events]}"
            )
        if not events and lock_loss == 0.0:
            settled = sleeve == r.sleeve and r.cone_torque == 0.0
            if settled and (
                (r.regime is Regime.HUB and sleeve.meshed)
                or (r.regime is Regime.FROZEN and not sleeve.cone_locked)
            ):
                self._quiet = ((sleeve, gear, force, h), self._disc.step(r.mode, h))
        return z, sleeve, flows, lock_loss, events

    def _validate(self, t: float, h: float, inputs: PlantInputs) -> tuple:
        """(V, gear, force, grade, t, h) as plain floats and int, or a PlantInputError."""
        p = self.p
        try:
            V, gear, force, grade = inputs
        except (TypeError, ValueError):
            raise PlantInputError(
                f"inputs must be PlantInputs(motor_voltage, gear_select, sleeve_force, "
                f"road_grade), got {inputs!r}"
            ) from None
        # fast path: plain floats and ints, all in range (NaN fails every comparison)
        if (
            V.__class__ is float
            and force.__class__ is float
            and grade.__class__ is float
            and gear.__class__ is int
            and t.__class__ is float
            and h.__class__ is float
            and -p.V_dc <= V <= p.V_dc
            and 0.0 <= force < math.inf
            and -_HALF_PI < grade < _HALF_PI
            and 0 <= gear <= p.n_gears
            and 0.0 < h < math.inf
            and abs(t - self._t) <= TIME_TOLERANCE * max(1.0, abs(self._t))
        ):
            return V, gear, force, grade, t, h
        return self._validate_slow(t, h, V, gear, force, grade)

    def _validate_slow(self, t, h, V, gear, force, grade) -> tuple:
        """Full checks with a message naming the input, its value and what was expected."""
        p = self.p
        if isinstance(t, bool) or not isinstance(t, numbers.Real) or not math.isfinite(t):
            raise PlantInputError(f"step time t = {t!r} s is not a finite number")
        if isinstance(h, bool) or not isinstance(h, numbers.Real) or not math.isfinite(h) or h <= 0:
            raise PlantInputError(f"step size h = {h!r} s must be a finite number > 0")
        if abs(t - self._t) > TIME_TOLERANCE * max(1.0, abs(self._t)):
            direction = "goes backwards" if t < self._t else "skips ahead"
            raise PlantInputError(
                f"step time t = {t!r} s {direction}: the plant is at t = {self._t!r} s "
                "(each step must start where the last one ended)"
            )
        for name, value in (("motor_voltage", V), ("sleeve_force", force), ("road_grade", grade)):
            if (
                isinstance(value, bool)
                or not isinstance(value, numbers.Real)
                or not math.isfinite(value)
            ):
                raise PlantInputError(
                    f"input {name} = {value!r} at t = {t!r} s is not a finite number"
                )
        if abs(V) > p.V_dc:
            raise PlantInputError(
                f"input motor_voltage = {V!r} V at t = {t!r} s exceeds the supply: "
                f"|V| must be <= V_dc = {p.V_dc!r} V (the controller must limit its voltage)"
            )
        if force < 0.0:
            raise PlantInputError(f"input sleeve_force = {force!r} N at t = {t!r} s must be >= 0")
        if not abs(grade) < 0.5 * math.pi:
            raise PlantInputError(
                f"input road_grade = {grade!r} rad at t = {t!r} s must be in (-pi/2, pi/2)"
            )
        if isinstance(gear, float | np.floating) and float(gear).is_integer():
            gear = int(gear)
        if (
            isinstance(gear, bool)
            or not isinstance(gear, int | np.integer)
            or not 0 <= gear <= p.n_gears
        ):
            raise PlantInputError(
                f"input gear_select = {gear!r} at t = {t!r} s is not a gear: "
                f"expected an integer in 0..{p.n_gears} (0 = neutral)"
            )
        return float(V), int(gear), float(force), float(grade), float(t), float(h)

    def _coupling(self, gear: int):
        ratio = self.p.total_ratio(gear)
        return lambda x: driveline.coupling_torque(self.p, x, ratio)

    def _resolve(
        self,
        sleeve: SleeveState,
        z: np.ndarray,
        gear: int,
        force: float,
        t: float,
        events: list,
        last_event: str | None = None,
    ) -> _Resolved:
        """Sleeve regime, mode and cone torque at a (sub)step start; immediate switches.

        Right after an event the event decides (a release lets the sleeve go, a grab holds
        it, a slip-out does not relock at once), not a re-test of the condition it was
        located on, which holds only to round-off there. `x` of the result is None unless a
        lock changed the state.
        """
        p = self.p
        sm = self._sleeve_model
        sleeve = sm.select(sleeve, gear)
        side = sleeve.side
        lam = 0.0
        needs_lambda = side and (
            (sleeve.coupled and not sleeve.meshed)
            or (sleeve.meshed and gear != side)
            or not sleeve.coupled
        )
        if needs_lambda:
            lam = float(self._lambda_rows[side] @ z)
        if sleeve.cone_locked and not sleeve.meshed and abs(lam) > self._cone_static * force:
            sleeve = SleeveState(sleeve.position, sleeve.velocity, side, False, False)
            events.append(PlantEvent(t, "cone_slip", side, lam))
        lam_regime = {"dog_release": 0.0, "dog_grab": math.inf}.get(last_event, lam)
        regime = sm.regime(sleeve, gear, force, lam_regime)
        cone = 0.0
        x = None
        lock_loss = 0.0
        if regime is Regime.BLOCKED:
            ratio = self._ratios[side]
            slip = float(z[W2] - ratio * z[W3])
            can_lock = abs(lam) < self._cone_static * force and last_event != "cone_slip"
            if abs(slip) <= p.lock_slip_tolerance and can_lock:
                x = z[:N_STATES].copy()
                w3, lock_loss = driveline.lock_momentum(p, x, ratio)
                x[W3], x[W2] = w3, ratio * w3
                sleeve = SleeveState(sleeve.position, 0.0, side, True, False)
                events.append(PlantEvent(t, "lock", side, slip))
                regime = sm.regime(sleeve, gear, force, lam)
            else:
                direction = slip if abs(slip) > p.lock_slip_tolerance else lam
                cone = math.copysign(self._cone_dynamic * force, direction)
        mode = self._modes[(sleeve.coupled, side)]
        return _Resolved(sleeve, regime, mode, cone, lock_loss, x)

    def _next_event(self, r: _Resolved, z0, z1, tau_max: float, force: float, model):
        """(τ, kind) of the first event in (0, τ_max], or None."""
        s = r.sleeve
        regime = r.regime
        if (regime is Regime.HUB and s.meshed) or (regime is Regime.FROZEN and not s.cone_locked):
            return None  # driving in gear, or the actuator off: nothing can happen
        best = self._sleeve_model.next_event(s, regime, tau_max)
        if not (
            regime is Regime.BLOCKED
            or regime is Regime.HELD
            or (regime is Regime.RETURN and s.meshed)
            or (s.cone_locked and not s.meshed)
        ):
            return best
        for kind, row, offset in self._event_functions(r, force):
            g0 = float(row @ z0) + offset
            g1 = float(row @ z1) + offset
            if g0 > 0.0 and g1 <= 0.0:
                tau = _locate(
                    lambda tau, row=row, offset=offset: (
                        float(row @ (model.transition(tau) @ z0)) + offset
                    ),
                    g0,
                    g1,
                    tau_max,
                )
                if best is None or tau < best[0]:
                    best = (tau, kind)
        return best

    def _event_functions(self, r: _Resolved, force: float):
        """(kind, row, offset): an event where row·z + offset falls from > 0 to <= 0."""
        s = r.sleeve
        if r.regime is Regime.BLOCKED and not s.coupled and r.cone_torque != 0.0:
            ratio = self._ratios[s.side]
            row = np.zeros_like(self._lambda_rows[s.side])
            row[W2], row[W3] = 1.0, -ratio
            yield "slip_zero", math.copysign(1.0, r.cone_torque) * row, 0.0
        if s.cone_locked and not s.meshed:
            lam = self._lambda_rows[s.side]
            cap = self._cone_static * force
            yield "cone_slip", -lam, cap
            yield "cone_slip", lam, cap
        if r.regime is Regime.HELD:
            lam = self._lambda_rows[s.side]
            release = self.p.dog_release_torque
            yield "dog_release", lam, -release
            yield "dog_release", -lam, -release
        elif r.regime is Regime.RETURN and s.meshed:
            lam = self._lambda_rows[s.side]
            release = self.p.dog_release_torque
            yield "dog_grab", -lam, release
            yield "dog_grab", lam, release

    def _apply_event(self, kind, sleeve: SleeveState, z, force, t, events):
        p = self.p
        x = z[:N_STATES].copy()
        loss = 0.0
        if kind == "slip_zero":
            ratio = self._ratios[sleeve.side]
            lam = float(self._lambda_rows[sleeve.side] @ z)
            if abs(lam) < self._cone_static * force:
                slip = x[W2] - ratio * x[W3]
                w3, loss = driveline.lock_momentum(p, x, ratio)
                x[W3], x[W2] = w3, ratio * w3
                sleeve = SleeveState(sleeve.position, 0.0, sleeve.side, True, False)
                events.append(PlantEvent(t, "lock", sleeve.side, slip))
            else:
                events.append(PlantEvent(t, "slip_reversal", sleeve.side, lam))
        elif kind == "cone_slip":
            lam = float(self._lambda_rows[sleeve.side] @ z)
            sleeve = SleeveState(sleeve.position, 0.0, sleeve.side, False, False)
            events.append(PlantEvent(t, "cone_slip", sleeve.side, lam))
        elif kind in ("dog_release", "dog_grab"):
            # released: the sleeve moves out from the next sub-step on (regime RETURN);
            # grabbed: the load is back on the teeth and stops it (regime HELD)
            events.append(
                PlantEvent(t, kind, sleeve.side, float(self._lambda_rows[sleeve.side] @ z))
            )
            if kind == "dog_grab":
                sleeve = sleeve._replace(velocity=0.0)
        else:
            events.append(PlantEvent(t, kind, sleeve.side, sleeve.position))
            sleeve = self._sleeve_model.apply_event(sleeve, kind)
        return sleeve, x, loss

    def _vehicle_acceleration(self, x, road_torque: float) -> float:
        p = self.p
        Tty_L = p.K3 * x[PHI3] + p.C3 * (x[W5] - x[W4])
        Tty_R = p.K5 * x[PHI5] + p.C5 * (x[W7] - x[W6])
        return (
            0.5
            * p.r_t
            * ((-Tty_L - 0.5 * road_torque) / p.J5 + (-Tty_R - 0.5 * road_torque) / p.J7)
        )

    def _stored(self, xs: list[float]) -> float:
        return float(sum(stored_energy(self.p, xs)))

    def _make_outputs(
        self, xs: list[float], sleeve: SleeveState, inputs: PlantInputs, cone_torque: float
    ) -> PlantOutputs:
        """Outputs from the state (a list of floats), the sleeve and the inputs held."""
        p = self.p
        (r_t, K1, K2, K3, K4, K5, C1, C2, C3, C4, C5, C_T, J4, J5, J6, J7, Jeq, J2, KT) = self._k
        grade = inputs.road_grade
        I, w1, w2, w3, w4, w5, w6, w7, phi1, phi2, phi3, phi4, phi5, theta_v = xs
        v = r_t * 0.5 * (w5 + w7)
        T_V = self._T_grade + road_load.resistance_torque(p, v, grade)
        Tty_L = K3 * phi3 + C3 * (w5 - w4)
        Tty_R = K5 * phi5 + C5 * (w7 - w6)
        Ths_L = K2 * phi2 + C2 * (w4 - w3)
        Ths_R = K4 * phi4 + C4 * (w6 - w3)
        dw4 = (Tty_L - Ths_L) / J4
        dw6 = (Tty_R - Ths_R) / J6
        dw5 = (-Tty_L - 0.5 * T_V) / J5
        dw7 = (-Tty_R - 0.5 * T_V) / J7
        a = 0.5 * r_t * (dw5 + dw7)
        dT_V = road_load.resistance_torque_slope(p, v, grade) * a
        j5 = (-K3 * (w5 - w4) - C3 * (dw5 - dw4) - 0.5 * dT_V) / J5
        j7 = (-K5 * (w7 - w6) - C5 * (dw7 - dw6) - 0.5 * dT_V) / J7
        side = sleeve.side
        ratio = self._ratios[side]
        lam = 0.0
        if sleeve.meshed or sleeve.cone_locked:
            T1 = K1 * phi1 + C1 * (w2 - w1)
            R3 = -C_T * w3 + Ths_L + Ths_R
            lam = -(Jeq * T1 + ratio * J2 * R3) / (Jeq + ratio * ratio * J2)
        wJ = self._kinetic_weights
        stored = 0.5 * (
            wJ[0] * w1 * w1 + J2 * w2 * w2 + Jeq * w3 * w3 + J4 * w4 * w4 + J5 * w5 * w5
            + J6 * w6 * w6 + J7 * w7 * w7 + wJ[1] * I * I
            + K1 * phi1 * phi1 + K2 * phi2 * phi2 + K3 * phi3 * phi3 + K4 * phi4 * phi4
            + K5 * phi5 * phi5
        )  # fmt: skip
        acc = self._energy
        flows = acc.flows.tolist()
        return PlantOutputs(
            self._t,
            w1,
            I,
            KT * I,
            w2,
            w3,
            0.5 * (w4 + w6),
            v,
            a,
            0.5 * r_t * (j5 + j7),
            r_t * theta_v,
            side if sleeve.meshed else 0,
            sleeve.position,
            w2 - ratio * w3 if side else 0.0,
            lam if sleeve.meshed else 0.0,
            0.0 if sleeve.meshed else (lam if sleeve.cone_locked else cone_torque),
            flows[0],
            stored - acc.initial_stored + flows[8],
            flows[-1] + acc.lock,
            flows[9],
        )


def _locate(g, g0: float, g1: float, tau_max: float) -> float:
    """τ in (0, τ_max] with g(τ) <= 0 at the first crossing, to round-off (Illinois method).

    g(0) = g0 > 0 >= g1 = g(τ_max). Returns the right end of the final bracket, so that the
    event condition holds at the returned time.
    """
    lo, hi, glo, ghi = 0.0, tau_max, g0, g1
    side = 0
    for _ in range(100):
        if hi - lo <= 4e-16 * max(hi, 1e-300) or glo == ghi:
            break
        mid = (lo * ghi - hi * glo) / (ghi - glo)
        if not lo < mid < hi:
            mid = 0.5 * (lo + hi)
        gm = g(mid)
        if gm > 0.0:
            lo, glo = mid, gm
            if side == -1:
                ghi *= 0.5
            side = -1
        else:
            hi, ghi = mid, gm
            if side == 1:
                glo *= 0.5
            side = 1
        if hi - lo < 1e-15:
            break
    return hi
