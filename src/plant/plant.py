"""The stateful plant: one `step(t, h, inputs)` per communication step.

The step itself is the native core's (``src/plant/native/plant.c`` through
:mod:`camt.plant._native`): within a step the transmission mode is fixed between events, and
each mode is integrated exactly (expm of the augmented matrix, Van Loan flow integrals).
Events — cone contact, cone lock (slip zero with the torque within the static capacity),
cone slip-out, dog teeth mesh / unmesh, release of a sleeve held by the dog torque, the
neutral detent — are located inside the step (to round-off, by bracketing on the exact
solution), not quantized to h. At a lock the generalized momentum about θ3 is conserved and
ΔE_lock is booked as dissipation.

This class keeps the Python API and the checks only Python can make (types: a bool, a
string, a non-number); every numeric check (finite, in range, t continuing, an integer gear)
is the core's, with the same messages. A rejected step (bad input, non-finite result)
raises a typed error and leaves the plant exactly as it was.

:meth:`Plant.step_array` is the fast path for an orchestrator: numbers in port order in, a
numpy view of the outputs in port order out (no PlantOutputs built).
"""

from __future__ import annotations

import numbers
import struct
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from . import _native
from .energy import FLOWS, EnergyAccount, stored_energy
from .errors import PlantInputError, PlantStateError
from .parameters import PlantParameters
from .state import N_STATES
from .synchronizer import SleeveState

#: More events than this inside one communication step means a chattering (Zeno) model.
MAX_EVENTS_PER_STEP = 32
#: A step's t may differ from the plant's time by this relative amount (t_k = t0 + k·h).
TIME_TOLERANCE = 1e-9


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
    sleeve_actuator_force: float  # F_act of the force engagement model, else 0 [N]
    engagement_state: int  # 0 free, 1 blocked, 2 indexing, 3 engaged, 4 on the cone [-]
    dog_angle: float  # δ of the sleeve's gear, 0 = entry-window centre (force model) [rad]
    energy_impact: float  # Σ ΔE_impact of dog flank impacts, in energy_dissipated [J]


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


_new_tuple = tuple.__new__
_pack_call = struct.Struct(_native.CALL_FORMAT).pack_into
_pack_time = struct.Struct("=2d").pack_into
_unpack_outputs = struct.Struct(_native.PACKED_FORMAT).unpack_from
_CALL, _PACKED = _native.OFFSET_CALL, _native.OFFSET_PACKED
_STEP = _native.STEP_CALL
_ndarray = np.ndarray


class Plant:
    """Motor, 7-DOF driveline, synchronizer and road load of a clutchless-AMT EV.

    Args:
        params: plant parameters (defaults: PHYSICS.md §4).
        initial: the initial state, e.g. from
        :func:`camt.plant.initial_state.consistent_initial_state`;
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
        if isinstance(start_time, bool) or not isinstance(start_time, numbers.Real):
            raise PlantInputError(f"start_time = {start_time!r} s is not finite")
        x = np.array(initial.state, dtype=float)
        if x.shape != (N_STATES,):
            raise PlantInputError(f"initial state must be {N_STATES} finite numbers, got {x!r}")
        core = self._core = _native.Core(self.p)
        status = core.init(
            x,
            initial.sleeve,
            float(initial.motor_voltage),
            float(initial.road_grade),
            float(start_time),
        )
        if status != _native.OK:
            raise PlantInputError(core.error())
        self._model = core.model
        self._state = core.state
        self.events: list[PlantEvent] = []
        self._outputs: PlantOutputs | None = None

    # ---------------------------------------------------------------- public views
    @property
    def time(self) -> float:
        """Time of the current state [s]."""
        return self._state.time

    @property
    def state(self) -> np.ndarray:
        """Copy of the continuous state (layout of :mod:`camt.plant.state`)."""
        return self._core.x.copy()

    @property
    def sleeve(self) -> SleeveState:
        s = self._state.sleeve
        return SleeveState(s.position, s.velocity, s.side, bool(s.cone_locked), bool(s.meshed))

    @property
    def outputs(self) -> PlantOutputs:
        """Outputs at the current time."""
        out = self._outputs
        if out is None:
            out = self._outputs = self._make_outputs()
        return out

    @property
    def output_array(self) -> np.ndarray:
        """The core's outputs in port order (:data:`camt.plant._native.OUTPUT_NAMES`), a read-only
        view that the next step overwrites (engaged_gear as an exact float)."""
        return self._core.outputs

    @property
    def energy(self) -> EnergyAccount:
        """The energy account since the initial state (a copy, stored energy up to date)."""
        s = self._state
        acc = EnergyAccount(s.initial_stored)
        acc.flows = np.array(s.flows[:], dtype=float)
        acc.lock = s.lock_loss
        acc.stored = float(sum(stored_energy(self.p, s.x[:])))
        return acc

    def snapshot(self) -> PlantInitialState:
        """The current state as a :class:`PlantInitialState` (to restart or compare)."""
        s = self._state
        return PlantInitialState(self._core.x.copy(), self.sleeve, s.inputs[0], s.inputs[3])

    def get_state(self) -> dict:
        """The complete internal state as a JSON-serializable dict (for FMU get/set state).

        Caches (step matrices, the last resolved mode) are not state: they are rebuilt.
        Non-finite floats cannot occur in an accepted state.
        """
        s = self._state
        V, gear, force, grade = s.inputs[:]
        return {
            "time": s.time,
            "x": s.x[:],
            "sleeve": list(self.sleeve),
            "inputs": [V, int(gear), force, grade],
            "flows": s.flows[:],
            "lock": s.lock_loss,
            "initial_stored": s.initial_stored,
            "cone_torque": s.cone_torque,
            "n_events": len(self.events),
            # the force engagement model's state (zeros in the kinematic model)
            "engagement": [getattr(s.eng, name) if name != "dog_angle" else s.eng.dog_angle[:]
                           for name, _ in _native.Engagement._fields_],
        }  # fmt: skip

    def set_state(self, state: dict) -> None:
        """Restore a state from :meth:`get_state` (events after it are dropped from the log)."""
        try:
            x = np.array(state["x"], dtype=float)
            sleeve = _native.Sleeve(
                float(state["sleeve"][0]),
                float(state["sleeve"][1]),
                int(state["sleeve"][2]),
                bool(state["sleeve"][3]),
                bool(state["sleeve"][4]),
            )
            V, gear, force, grade = state["inputs"]
            inputs = (float(V), int(gear), float(force), float(grade))
            flows = np.array(state["flows"], dtype=float)
            t, lock = float(state["time"]), float(state["lock"])
            initial_stored = float(state["initial_stored"])
            cone, n_events = float(state["cone_torque"]), int(state["n_events"])
            eng = _native.Engagement()
            for (name, _), value in zip(
                _native.Engagement._fields_, state.get("engagement", ()), strict=False
            ):
                if name == "dog_angle":
                    eng.dog_angle[:] = [float(v) for v in value]
                else:
                    setattr(eng, name, float(value))
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise PlantInputError(f"not a plant state: {exc!r}") from None
        if x.shape != (N_STATES,) or flows.shape != (len(FLOWS) + 1,):
            raise PlantInputError("not a plant state: wrong state or energy vector length")
        s = _native.State()
        s.time = t
        s.x[:] = x.tolist()
        s.sleeve = sleeve
        s.inputs[:] = inputs
        s.flows[:] = flows.tolist()
        s.lock_loss, s.initial_stored, s.cone_torque = lock, initial_stored, cone
        s.n_events = max(n_events, 0)
        s.eng = eng
        if self._core.restore(s) != _native.OK:
            raise PlantInputError(self._core.error())
        del self.events[n_events:]
        self._outputs = None

    # ---------------------------------------------------------------- stepping
    def step(self, t: float, h: float, inputs: PlantInputs) -> PlantOutputs:
        """Integrate from t to t + h with `inputs` held; return the outputs at t + h.

        Raises:
            PlantInputError: t, h or an input is invalid (the plant is unchanged).
            PlantStateError: the step produced a non-finite state or chattered (rolled back).
        """
        try:
            V, gear, force, grade = inputs
        except (TypeError, ValueError):
            raise PlantInputError(
                f"inputs must be PlantInputs(motor_voltage, gear_select, sleeve_force, "
                f"road_grade), got {inputs!r}"
            ) from None
        if not (
            V.__class__ is float
            and force.__class__ is float
            and grade.__class__ is float
            and gear.__class__ is int
            and t.__class__ is float
            and h.__class__ is float
        ):
            t, h, V, gear, force, grade = _coerce(t, h, V, gear, force, grade, self.p.n_gears)
        model = self._model
        _pack_call(model, _CALL, t, h, V, gear, force, grade)
        status = _STEP(model)
        if status:
            self._after(status)
        out = self._outputs = _new_tuple(PlantOutputs, _unpack_outputs(model, _PACKED))
        return out

    def step_array(self, t: float, h: float, inputs=None) -> np.ndarray:
        """The step on arrays, for an orchestrator: `inputs` are 4 numbers in port order
        (motor_voltage, gear_select, sleeve_force, road_grade; the gear as an exact number),
        or None for the values already in :attr:`input_array`. Returns :attr:`output_array`
        (a live view in port order, overwritten by the next step; no PlantOutputs is built).
        Same checks, errors and events as :meth:`step`.
        """
        model = self._model
        try:
            if inputs is None:
                _pack_time(model, _CALL, t, h)
            elif inputs.__class__ is _ndarray:
                # tolist: star-unpacking an array makes a numpy scalar per item (~1 us more)
                _pack_call(model, _CALL, t, h, *inputs.tolist())
            else:
                _pack_call(model, _CALL, t, h, *inputs)
        except (TypeError, struct.error):
            values = self._core.input_view.tolist() if inputs is None else inputs
            self.step(t, h, PlantInputs(*values))  # raises with the message
            raise  # pragma: no cover - step accepts what struct refused
        status = _STEP(model)
        if status:
            self._after(status)
        self._outputs = None
        return self._core.outputs

    @property
    def input_array(self) -> np.ndarray:
        """The inputs :meth:`step_array` reads when called without inputs: 4 doubles in port
        order, owned by the plant; write into it (a :meth:`step` overwrites it)."""
        return self._core.input_view

    # ---------------------------------------------------------------- internals
    def _after(self, status: int) -> None:
        """Events of an accepted step, or the error of a rejected one."""
        if status == _native.STEP_EVENTS:
            self.events.extend(PlantEvent(*e) for e in self._core.last_events())
            return
        message = self._core.error()
        if status == _native.BAD_STATE:
            raise PlantStateError(message)
        raise PlantInputError(message)

    def _make_outputs(self) -> PlantOutputs:
        return _new_tuple(PlantOutputs, _unpack_outputs(self._model, _PACKED))


def _coerce(t, h, V, gear, force, grade, n_gears: int) -> tuple:
    """The type checks of a step (the core checks the numbers): plain floats and a gear
    number, or a PlantInputError naming the input, its value and what was expected."""
    if isinstance(t, bool) or not isinstance(t, numbers.Real):
        raise PlantInputError(f"step time t = {t!r} s is not a finite number")
    if isinstance(h, bool) or not isinstance(h, numbers.Real):
        raise PlantInputError(f"step size h = {h!r} s must be a finite number > 0")
    for name, value in (("motor_voltage", V), ("sleeve_force", force), ("road_grade", grade)):
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise PlantInputError(f"input {name} = {value!r} at t = {t!r} s is not a finite number")
    if isinstance(gear, bool) or not isinstance(gear, int | np.integer | float | np.floating):
        raise PlantInputError(
            f"input gear_select = {gear!r} at t = {t!r} s is not a gear: "
            f"expected an integer in 0..{n_gears} (0 = neutral)"
        )
    return float(t), float(h), float(V), float(gear), float(force), float(grade)
