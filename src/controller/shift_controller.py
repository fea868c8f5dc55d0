"""The five-stage shift controller of a clutchless AMT (paper section 3, PHYSICS.md §3).

One stateful object, :class:`ShiftController`, stepped at the co-simulation communication
step h: ``step(t, h, inputs) -> outputs``. The outputs are computed from the measurements at
t and are applied by the plant over [t, t + h]. Each step

1. validates t, h and the inputs (a rejected step changes nothing),
2. filters the wheel speed, ω_f += α·(wheel_speed − ω_f), α = 1 − exp(−h/τ_f),
3. handles a shift request (an edge of ``gear_request``, or the automatic schedule),
4. evaluates the current stage's exit condition and timeout (at most one stage change),
5. computes the torque reference of the (new) stage, the synchronizer command and, through
   the current loop, the motor voltage.

Stages and exit conditions (s = (t − t0)/t_stage, t0 = stage entry time):

    stage              command                       exit when
    1 torque release   T_ref = T0·ψ(s)               s >= 1 and |KT·I| <= release tolerance
    2 disengage        T_ref = 0, sleeve -> neutral  engaged_gear = 0, sleeve <= neutral pos.
    3 speed sync       speed loop on                 s >= 1 and |ω1 − i_T·ω_f| < slip tolerance
                       ω1_ref = i_T ω_f + Δω0 ψ(s)
    4 engage           T_ref = 0, sleeve -> gear T   engaged_gear = T, sleeve >= engaged pos.
    5 reinstatement    T_ref = B·(1 − ψ(s))          s >= 1, then driving in gear T

T0 is the torque reference applied when the shift starts and B the driver's torque demand
(tracked live, so that the hand-over to driving is continuous). Torque references are
continuous at every stage border except 3 -> 4, where the speed loop's holding torque
(≈ c_m·ω1, ~1 N·m on the free motor in neutral, no path to the wheels) steps to the 0 of
the engage stage: PHYSICS.md's table prescribes T_ref = 0 while the cone synchronizes, and
any motor torque there would only load the cone.

Every stage has a timeout (parameters ``*_timeout*``) and stages 1, 3, 4, 5 also check the
engaged gear (a gear lost or a wrong gear engaged); either leads to the **fault** stage
(code −1): T_ref = 0, gear_select = 0 with the actuator force on (pull to neutral), reason in
:attr:`ShiftController.events`. The controller stays in fault until :meth:`reset`.

Shift requests (``gear_request`` input, integer): a *change* of its value to g >= 1 requests
gear g; 0 means no request (so holding a value is not a new request). Rules:

* a gear that does not exist (g < 0 or g > n_gears): rejected, logged;
* in fault: rejected, logged (call :meth:`reset` first);
* while driving, g = engaged gear: ignored, logged;
* while driving, a shift whose synchronous motor speed i_g·ω_f exceeds max_motor_speed:
  rejected, logged;
* during a shift: **queued**, one slot, the latest request wins (logged); it is evaluated by
  the rules above in the sample after the shift completes. A request for the gear the
  running shift already targets cancels a queued one;
* from neutral (driving with engaged_gear = 0, e.g. after a fault and reset) the shift
  starts at stage 3: there is no torque to release and no gear to pull out.

The automatic schedule (``auto_shift``, off by default) requests gears only while driving in
gear with nothing queued; an explicit request edge in the same sample takes precedence.

Implementation: the C core ``src/controller/native`` (docs/NATIVE.md), the one
implementation that this class and the native FMU call; this module is its Python face. It
keeps what only Python can check (argument types: a bool or a str is not a number) and the
Python-side objects (the event list, the SampleRateWarning, the state as a JSON dict). Two
ways to step it:

* :meth:`ShiftController.step` — ``ControllerOutputs`` from a ``ControllerInputs`` (or any
  8-sequence): the general API, ~1–2 µs per call (a ctypes call, a struct pack and unpack);
* :meth:`ShiftController.step_array` — the orchestrator's path: the inputs as an array of
  8 doubles (Integer ports as exact doubles), written into :attr:`ShiftController.input_array`
  (or passed), the outputs as a live numpy view :attr:`ShiftController.output_array`.
"""

from __future__ import annotations

import math
import numbers
import struct
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from . import _native
from .errors import ControllerInputError, ControllerParameterError, SampleRateWarning
from .loops import CurrentLoop, SpeedLoop
from .parameters import ControllerParameters
from .ports import INPUT_PORTS, OUTPUT_PORTS, ControllerOutputs
from .stages import FAULT, ControllerEvent

_new_tuple = tuple.__new__
_INPUT_NAMES = tuple(p.name for p in INPUT_PORTS)
_UNITS = {p.name: p.unit for p in INPUT_PORTS}
_INTEGER_INPUTS = frozenset(p.name for p in INPUT_PORTS if p.type == "Integer")
_N_IN = len(_INPUT_NAMES)
# the io buffer of camt_controller_step_io: t, h, inputs, then the outputs (Integer ports as
# int64, so that they unpack as Python ints)
_IO_OUTPUTS = _native.IO_OUTPUTS
_pack = struct.Struct(f"{_IO_OUTPUTS}d").pack_into
_pack_time = struct.Struct("2d").pack_into
_unpack = struct.Struct(
    "".join("q" if p.type == "Integer" else "d" for p in OUTPUT_PORTS)
).unpack_from
_OUT_OFFSET = 8 * _IO_OUTPUTS
_STATUS = 7
_WARNING = _native.SAMPLE_RATE_WARNING
#: the scalar members of the core's state, as get_state names them
_STATE_SCALARS = (
    "started", "stage", "t_min", "t_last", "h", "alpha", "t0", "shift_t0", "w_f", "T_prev",
    "T0", "i_T", "dw0", "last_request", "last_shift_duration", "gear_from", "target", "queued",
)  # fmt: skip
#: stage 4's blocked-engagement policy (issue 15); a state saved before it had none
_STATE_POLICY = (
    "block_position", "block_since", "free_until", "w1_prev", "block_tries", "pulling",
    "block_speed",
)  # fmt: skip


class ShiftController:
    """Discrete-time shift controller; see the module docstring for stages and rules.

    ``ShiftController(params)`` with :class:`ControllerParameters` (defaults if omitted).
    Deterministic: the same sequence of (t, h, inputs) gives bit-identical outputs.
    """

    def __init__(self, params: ControllerParameters | None = None) -> None:
        p = params if params is not None else ControllerParameters()
        if not isinstance(p, ControllerParameters):
            raise TypeError(f"params must be ControllerParameters, got {type(p).__name__}")
        self.params = p
        #: event log: (time, from_stage, to_stage, reason) records, oldest first
        self.events: list[ControllerEvent] = []
        self._model = _model(p)
        self._ptr = self._model.ptr
        self._io = self._model.io  # t, h, inputs, outputs of camt_controller_step_io
        self._c_step = _native.step_io
        self._outputs = self._model.outputs  # numpy view of the core's outputs
        self._h = math.nan  # the sample period of the core's h-dependent constants
        # views of the core's loop states (for inspection)
        self._current = CurrentLoop._view(self._model, self._model.state.current)
        self._speed = SpeedLoop._view(self._model, self._model.state.speed)

    # ----------------------------------------------------------------- public state
    @property
    def stage(self) -> int:
        """Current stage code (see :mod:`camt.controller.stages`)."""
        return self._model.state.stage

    @property
    def target_gear(self) -> int:
        """Target gear of the running (or last) shift, 0 before the first shift."""
        return self._model.state.target

    @property
    def queued_gear(self) -> int:
        """Gear of the queued request, 0 if none."""
        return self._model.state.queued

    @property
    def fault_reason(self) -> str:
        """Why the controller is in fault ("" if it is not)."""
        s = self._model.state
        return s.fault_reason.decode() if s.stage == FAULT else ""

    @property
    def filtered_wheel_speed(self) -> float:
        """ω_f [rad/s] after the last step."""
        return self._model.state.w_f

    @property
    def last_shift_duration(self) -> float:
        """Duration [s] of the last completed shift, from its request to the end of stage 5
        (NaN before the first)."""
        return self._model.state.last_shift_duration

    @property
    def input_array(self) -> np.ndarray:
        """The inputs :meth:`step_array` reads when called without inputs: 8 doubles in port
        order (Integer ports as exact doubles), owned by the controller; write into it (a
        :meth:`step` overwrites it with its own inputs)."""
        return self._model.inputs

    @property
    def output_array(self) -> np.ndarray:
        """The outputs of the last step as a live view (port order, Integer ports as
        doubles); overwritten by the next step."""
        return self._model.outputs

    def reset(self) -> None:
        """Back to the state of a new controller (driving, loops re-initialized at the next
        step, no queued request, no time history); the only way out of the fault stage.
        The event log is kept and records the reset."""
        self._model.reset()
        self._log_events()

    def get_state(self) -> dict[str, Any]:
        """The complete internal state, JSON-serializable (non-finite floats as strings).

        Saved and restored with :meth:`set_state`, the controller continues bit for bit.
        """
        s = self._model.state
        values = {name: _encode(getattr(s, name)) for name in _STATE_SCALARS + _STATE_POLICY}
        values["current_loop"] = [_encode(s.current.integral), s.current.saturation]
        values["speed_loop"] = [_encode(s.speed.integral), _encode(s.speed.error),
                                s.speed.saturation]  # fmt: skip
        values["fault_reason"] = s.fault_reason.decode()
        values["outputs"] = [_encode(v) for v in s.outputs]
        values["n_events"] = len(self.events)
        return values

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state from :meth:`get_state`; events logged after it are dropped."""
        new = _native.State()
        try:
            for name in _STATE_SCALARS:
                setattr(new, name, _decode(state[name]))
            for name in _STATE_POLICY:
                setattr(new, name, _decode(state.get(name, 0)))
            new.current.integral, new.current.saturation = state["current_loop"]
            new.speed.integral, new.speed.error, new.speed.saturation = (
                _decode(v) for v in state["speed_loop"]
            )
            new.fault_reason = state["fault_reason"].encode()
            outputs = [_decode(v) for v in state["outputs"]]
            if len(outputs) != len(new.outputs):
                raise ValueError(f"{len(outputs)} outputs")
            new.outputs[:] = outputs
            n_events = int(state["n_events"])
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise ControllerInputError(f"not a controller state: {exc!r}") from None
        if self._model.restore(new) != _native.OK:
            raise ControllerInputError(f"not a controller state: {self._model.message}")
        self._h = new.h
        del self.events[n_events:]

    # ----------------------------------------------------------------- the step
    def step(self, t: float, h: float, inputs: Sequence[Any]) -> ControllerOutputs:
        """One sample: outputs for [t, t + h] from the measurements `inputs` at t.

        t [s] and h [s] > 0; t must not be earlier than the end of the previous step.
        `inputs` is a :class:`ControllerInputs` (or any 8-sequence in its field order); the
        Real ports take any finite real number, the Integer ports an integral value.
        Raises :class:`ControllerInputError` (state unchanged) on invalid t, h or inputs.
        """
        try:
            w1, i_m, ww, w3, eg, xs, Td, req = inputs
            if h != self._h or eg.__class__ is not int or req.__class__ is not int:
                raise TypeError  # a new sample period, or the types need a closer look
            _pack(self._io, 0, t, h, w1, i_m, ww, w3, eg, xs, Td, req)
        except (TypeError, ValueError, OverflowError, struct.error):
            return self._step_checked(t, h, inputs)
        rc = self._c_step(self._ptr)
        if rc:
            self._after(rc)
        return _new_tuple(ControllerOutputs, _unpack(self._io, _OUT_OFFSET))

    def step_array(self, t: float, h: float, inputs: Any = None) -> np.ndarray:
        """The step on arrays, for a master: `inputs` are 8 numbers in port order (a numpy
        array, list or tuple; Integer ports as exact doubles), or None for the values already
        in :attr:`input_array`. Returns :attr:`output_array` (a live view, overwritten by the
        next step; Integer ports as doubles). Same checks, errors, events and warnings as
        :meth:`step`.
        """
        try:
            if h != self._h:
                raise TypeError  # a new sample period: see _step_array_checked
            if inputs is None:
                _pack_time(self._io, 0, t, h)
            elif inputs.__class__ is np.ndarray:
                self._model.inputs[:] = inputs
                _pack_time(self._io, 0, t, h)
            else:
                _pack(self._io, 0, t, h, *inputs)
        except (TypeError, ValueError, OverflowError, struct.error):
            return self._step_array_checked(t, h, inputs)
        rc = self._c_step(self._ptr)
        if rc:
            self._after(rc)
        return self._outputs

    # ----------------------------------------------------------------- helpers
    def _step_checked(self, t: Any, h: Any, inputs: Any) -> ControllerOutputs:
        """The step after the Python-only checks (types, shape); numbers are the core's."""
        t, h, values = _normalize(self._model, t, h, inputs)
        _pack(self._io, 0, t, h, *values)
        self._step_with(h)
        return _new_tuple(ControllerOutputs, _unpack(self._io, _OUT_OFFSET))

    def _step_array_checked(self, t: Any, h: Any, inputs: Any) -> np.ndarray:
        t, h = _real("t", t, "s"), _real("h", h, "s")
        if inputs is not None:
            try:
                self._model.inputs[:] = inputs
            except (TypeError, ValueError) as exc:
                raise ControllerInputError(
                    f"inputs must be {_N_IN} numbers in port order ({', '.join(_INPUT_NAMES)}), "
                    f"got {inputs!r}: {exc}"
                ) from None
        _pack_time(self._io, 0, t, h)
        self._step_with(h)
        return self._outputs

    def _step_with(self, h: float) -> None:
        """The core's step on the packed exchange buffer; a new sample period h [s] passes
        the SampleRateWarning on, and undoes the step if the warning is raised as an error
        (the state is then unchanged)."""
        if h == self._h:
            rc = self._c_step(self._ptr)
        else:
            saved = self._model.save()
            rc = self._c_step(self._ptr)
            if rc & _STATUS == _native.OK:
                if rc & _WARNING:
                    try:
                        # stacklevel: the caller of step / step_array
                        warnings.warn(SampleRateWarning(self._model.message), stacklevel=4)
                    except BaseException:
                        self._model.restore(saved)
                        raise
                self._h = h
        if rc:
            self._after(rc)

    def _after(self, rc: int) -> None:
        if rc & _STATUS:
            raise ControllerInputError(self._model.message)
        if rc >> 4:
            self._log_events()

    def _log_events(self) -> None:
        self.events.extend(ControllerEvent(*e) for e in self._model.events())


def _model(params: ControllerParameters) -> _native.Model:
    for name in ("gear_ratios", "upshift_wheel_speeds", "downshift_wheel_speeds"):
        n = len(getattr(params, name))
        if n > _native.codegen.MAX_TUPLE:
            raise ControllerParameterError(
                f"controller parameter {name!r} has {n} entries: the controller core holds at "
                f"most {_native.codegen.MAX_TUPLE}"
            )
    try:
        return _native.Model(params)
    except ValueError as exc:  # the core's check (the dataclass's checks passed)
        raise ControllerParameterError(str(exc)) from None


def _normalize(
    model: _native.Model, t: Any, h: Any, inputs: Any
) -> tuple[float, float, list[float]]:
    """(t, h, inputs) as floats, or ControllerInputError for what only Python can see: a
    wrong shape, a value that is not a number, a bool for an Integer port. A call with more
    than one fault names the first in the order t, h, time order, inputs (the core checks
    the values before the one of the wrong type)."""
    try:
        values = tuple(inputs)
    except TypeError:
        values = None
    if values is None or len(values) != _N_IN:
        raise ControllerInputError(
            f"inputs must be a ControllerInputs (or a sequence of {_N_IN} values: "
            f"{', '.join(_INPUT_NAMES)}), got {inputs!r}"
        )
    out: list[float] = []
    items = (("t", t), ("h", h), *zip(_INPUT_NAMES, values, strict=True))
    for name, value in items:
        try:
            if name in _INTEGER_INPUTS:
                out.append(_integer(name, value))
            else:
                out.append(_real(name, value, _UNITS.get(name, "s")))
        except ControllerInputError:
            earlier = model.check_first(out, len(out))
            if earlier:
                raise ControllerInputError(earlier) from None
            raise
    return out[0], out[1], out[2:]


def _real(name: str, value: Any, unit: str) -> float:
    # Any real number (int, float, numpy scalar) is accepted; finiteness is the core's check.
    if not isinstance(value, numbers.Real):
        raise ControllerInputError(
            f"input {name!r} must be a real number in {unit}, got {value!r} of type "
            f"{type(value).__name__}"
        )
    try:
        return float(value)
    except OverflowError:  # an int beyond the doubles
        return math.copysign(math.inf, value)


def _integer(name: str, value: Any) -> float:
    # Integral values of any numeric type are accepted; integrality is the core's check.
    if isinstance(value, bool) or not isinstance(value, numbers.Number):
        raise ControllerInputError(f"input {name!r} must be an integer, got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError, OverflowError):
        raise ControllerInputError(f"input {name!r} must be an integer, got {value!r}") from None


def initial_outputs(params: ControllerParameters, inputs: Sequence[Any]) -> ControllerOutputs:
    """The command before the first sample: hold the measured current (bumpless start).

    A co-simulation master needs the controller's outputs at t0, before any step: V =
    Ke·ω1 + R·I keeps dI/dt = 0 (the plant's consistent initial state), the gear stays
    selected, the actuator is off. Pure: no controller's state is touched. Raises
    :class:`ControllerInputError` for inputs a step would refuse.
    """
    model = _model(params)
    _, _, values = _normalize(model, 0.0, 1.0, inputs)
    model.inputs[:] = values
    if model.initial_outputs() != _native.OK:
        raise ControllerInputError(model.message)
    V, gsel, F, stage, tq, wref = model.outputs.tolist()
    return ControllerOutputs(V, int(gsel), F, int(stage), tq, wref)


def _encode(value: Any) -> Any:
    """JSON-safe value: non-finite floats become the strings 'nan', 'inf', '-inf'."""
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    return value


def _decode(value: Any) -> Any:
    if isinstance(value, str) and value in ("nan", "inf", "-inf"):
        return float(value)
    return value
