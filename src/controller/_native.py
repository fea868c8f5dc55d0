"""ctypes binding of the controller core (``src/controller/native``, contract: docs/NATIVE.md).

The library is compiled on first use by :func:`camt.native.build.library` (cached under
``build/native/``). This module mirrors the POD structs the Python side reads
(``CamtControllerState``, ``CamtControllerEvent``, the loop gains and states) and checks
their layout against the library at import; the model itself (``CamtController``) is an
opaque block of ``camt_controller_sizeof()`` bytes allocated here, whose members are reached
through the core's accessor functions. Nothing here computes anything: every number comes
from the C core.
"""

from __future__ import annotations

import ctypes
import struct
from ctypes import POINTER, c_char, c_char_p, c_double, c_int, c_size_t, c_void_p

import numpy as np

from camt.native import build, codegen

from .ports import INPUT_PORTS, OUTPUT_PORTS

LIBRARY = build.library("controller")
# PyDLL: the calls keep the GIL (the core never blocks or calls back, and its step takes less
# time than releasing and re-taking the GIL, which CDLL does on every call)
lib = ctypes.PyDLL(str(LIBRARY))

#: the generated CamtControllerParams, field for field
Params = codegen.ctypes_param_struct("controller")

N_INPUTS = len(INPUT_PORTS)
N_OUTPUTS = len(OUTPUT_PORTS)
MAX_EVENTS = 8  # CAMT_CONTROLLER_MAX_EVENTS
REASON_SIZE = 400  # CAMT_CONTROLLER_REASON_SIZE
MESSAGE_SIZE = 1024  # CAMT_MESSAGE_SIZE
OK, BAD_INPUT, BAD_STATE = 0, 1, 2
#: bit of camt_controller_step_io's result: the step raised the SampleRateWarning
SAMPLE_RATE_WARNING = 8
#: camt_controller_step_io's buffer: t, h, the inputs, the outputs
IO_OUTPUTS = 2 + N_INPUTS
IO_SIZE = IO_OUTPUTS + N_OUTPUTS
_pack_time = struct.Struct("2d").pack_into


class _Struct(ctypes.Structure):
    """A ctypes structure whose repr shows its values (so that state snapshots compare)."""

    def __repr__(self) -> str:
        values = ", ".join(f"{name}={_value(getattr(self, name))!r}" for name, *_ in self._fields_)
        return f"{type(self).__name__}({values})"

    def values(self) -> dict:
        """{field: value}, nested structures and arrays as dicts and lists."""
        return {name: _value(getattr(self, name)) for name, *_ in self._fields_}


def _value(v):
    if isinstance(v, _Struct):
        return v.values()
    if isinstance(v, ctypes.Array):
        return list(v)
    return v


class CurrentLoopGains(_Struct):
    _fields_ = [("Kp", c_double), ("Ki", c_double), ("R", c_double), ("Ke", c_double),
                ("KT", c_double), ("V_max", c_double), ("I_max", c_double)]  # fmt: skip


class CurrentLoopState(_Struct):
    _fields_ = [("integral", c_double), ("saturation", c_int)]


class SpeedLoopGains(_Struct):
    _fields_ = [("Kp", c_double), ("Ki", c_double), ("J_m", c_double), ("c_m", c_double),
                ("T_max", c_double)]  # fmt: skip


class SpeedLoopState(_Struct):
    _fields_ = [("integral", c_double), ("error", c_double), ("saturation", c_int)]


class Event(_Struct):
    _fields_ = [("time", c_double), ("from_stage", c_int), ("to_stage", c_int),
                ("reason", c_char * REASON_SIZE)]  # fmt: skip


class State(_Struct):
    """CamtControllerState: the complete state of a controller (get_state / set_state)."""

    _fields_ = [
        ("started", c_int), ("stage", c_int), ("t_min", c_double), ("t_last", c_double),
        ("h", c_double), ("alpha", c_double), ("t0", c_double), ("shift_t0", c_double),
        ("w_f", c_double), ("T_prev", c_double), ("T0", c_double), ("i_T", c_double),
        ("dw0", c_double), ("last_request", c_double), ("last_shift_duration", c_double),
        ("gear_from", c_int), ("target", c_int), ("queued", c_int),
        ("block_position", c_double), ("block_since", c_double), ("free_until", c_double),
        ("w1_prev", c_double), ("block_speed", c_double), ("block_tries", c_int),
        ("pulling", c_int),
        ("current", CurrentLoopState), ("speed", SpeedLoopState),
        ("fault_reason", c_char * REASON_SIZE), ("outputs", c_double * N_OUTPUTS),
    ]  # fmt: skip


_P = c_void_p  # a CamtController * (an int address)


def _declare(name, restype, *argtypes):
    f = getattr(lib, name)
    f.restype = restype
    f.argtypes = argtypes
    return f


sizeof = _declare("camt_controller_sizeof", c_size_t)
state_sizeof = _declare("camt_controller_state_sizeof", c_size_t)
params_sizeof = _declare("camt_controller_params_sizeof", c_size_t)
state_offset = _declare("camt_controller_state_offset", c_size_t, c_int)
input_name = _declare("camt_controller_input_name", c_char_p, c_int)
output_name = _declare("camt_controller_output_name", c_char_p, c_int)
check_params = _declare("camt_controller_check_params", c_int, POINTER(Params), c_char_p)
init = _declare("camt_controller_init", c_int, _P, POINTER(Params))
reset = _declare("camt_controller_reset", None, _P)
initial_outputs = _declare("camt_controller_initial_outputs", c_int, _P, POINTER(c_double))
step = _declare("camt_controller_step", c_int, _P, c_double, c_double, POINTER(c_double))
step_io = _declare("camt_controller_step_io", c_int, _P)
io_of = _declare("camt_controller_io", c_void_p, _P)
check_step = _declare(
    "camt_controller_check_step", c_int, _P, c_double, c_double, POINTER(c_double), c_int
)
save = _declare("camt_controller_save", None, _P, POINTER(State))
restore = _declare("camt_controller_restore", c_int, _P, POINTER(State))
state_of = _declare("camt_controller_state", c_void_p, _P)
outputs_of = _declare("camt_controller_outputs", c_void_p, _P)
events_of = _declare("camt_controller_events", c_void_p, _P)
n_events_of = _declare("camt_controller_n_events", c_int, _P)
message_of = _declare("camt_controller_message", c_char_p, _P)
sample_rate_exceeded = _declare(
    "camt_controller_sample_rate_exceeded", c_int, POINTER(Params), c_double, c_char_p
)

psi = _declare("camt_psi", c_double, c_double)
psi_and_slope = _declare("camt_psi_and_slope", c_double, c_double, POINTER(c_double))
torque_release = _declare("camt_torque_release", c_double, *(c_double,) * 4)
torque_reinstate = _declare("camt_torque_reinstate", c_double, *(c_double,) * 4)
speed_reference = _declare("camt_speed_reference", c_double, *(c_double,) * 6, POINTER(c_double))
scheduled_gear = _declare(
    "camt_scheduled_gear", c_int, c_int, c_double, c_int, POINTER(c_double), c_int,
    POINTER(c_double),
)  # fmt: skip
current_loop_gains = _declare(
    "camt_current_loop_gains", None, POINTER(Params), POINTER(CurrentLoopGains)
)
current_loop_start = _declare(
    "camt_current_loop_start", None, POINTER(CurrentLoopGains), POINTER(CurrentLoopState),
    c_double,
)  # fmt: skip
current_loop_voltage = _declare(
    "camt_current_loop_voltage", c_double, POINTER(CurrentLoopGains),
    POINTER(CurrentLoopState), c_double, c_double, c_double, c_double,
)  # fmt: skip
speed_loop_gains = _declare("camt_speed_loop_gains", None, POINTER(Params), POINTER(SpeedLoopGains))
speed_loop_start = _declare(
    "camt_speed_loop_start", None, POINTER(SpeedLoopGains), POINTER(SpeedLoopState),
    c_double, c_double, c_double, c_double,
)  # fmt: skip
speed_loop_torque = _declare(
    "camt_speed_loop_torque", c_double, POINTER(SpeedLoopGains), POINTER(SpeedLoopState),
    c_double, c_double, c_double,
)  # fmt: skip
speed_loop_integrate = _declare(
    "camt_speed_loop_integrate", None, POINTER(SpeedLoopGains), POINTER(SpeedLoopState),
    c_double, c_int,
)  # fmt: skip

#: port names as the core declares them (generated from ports.py), in index order
INPUT_NAMES = tuple(input_name(k).decode() for k in range(N_INPUTS))
OUTPUT_NAMES = tuple(output_name(k).decode() for k in range(N_OUTPUTS))
#: port name -> index into the core's inputs[] / outputs[]
INPUT_INDEX = {name: k for k, name in enumerate(INPUT_NAMES)}
OUTPUT_INDEX = {name: k for k, name in enumerate(OUTPUT_NAMES)}


def _check_layout() -> None:
    if ctypes.sizeof(State) != state_sizeof():
        raise ImportError(
            f"controller binding: ctypes State is {ctypes.sizeof(State)} bytes, the core's "
            f"CamtControllerState {state_sizeof()}: update controller/_native.py"
        )
    if ctypes.sizeof(Params) != params_sizeof():
        raise ImportError("controller binding: the ctypes Params differ from CamtControllerParams")
    for k, (name, *_) in enumerate(State._fields_):
        if getattr(State, name).offset != state_offset(k):
            raise ImportError(f"controller binding: State.{name} is not where the core has it")
    if input_name(N_INPUTS) is not None or output_name(N_OUTPUTS) is not None:
        raise ImportError("controller binding: the core has more ports than controller/ports.py")


_check_layout()


def param_struct(params) -> ctypes.Structure:
    """The CamtControllerParams of a ControllerParameters (tuples up to CAMT_MAX_TUPLE)."""
    return codegen.fill_param_struct(Params, params)


def check(params) -> str:
    """The core's camt_controller_check_params message for `params` ("" if valid)."""
    buffer = ctypes.create_string_buffer(MESSAGE_SIZE)
    status = check_params(ctypes.byref(param_struct(params)), buffer)
    return buffer.value.decode() if status else ""


class Model:
    """One CamtController, allocated here (the core never allocates).

    Attributes: ``ptr`` (its address, the first argument of every core call), ``state`` (a
    :class:`State` view of ``m->s``, live), ``outputs`` (a numpy view of ``m->outputs``,
    live, port order), ``io`` (a byte memoryview of ``m->io``, camt_controller_step_io's
    exchange buffer: t, h, inputs, outputs) and ``inputs`` (a numpy view of its inputs).
    """

    __slots__ = ("_events", "_inputs_ptr", "_memory", "inputs", "io", "outputs", "params",
                 "ptr", "state")  # fmt: skip

    def __init__(self, params) -> None:
        self.params = param_struct(params)
        n = (sizeof() + 7) // 8
        self._memory = (c_double * n)()  # 8-byte aligned
        self.ptr = ctypes.addressof(self._memory)
        if init(self.ptr, ctypes.byref(self.params)) != OK:
            raise ValueError(self.message)
        self.state = State.from_address(state_of(self.ptr))
        out = (c_double * N_OUTPUTS).from_address(outputs_of(self.ptr))
        self.outputs = np.ctypeslib.as_array(out)
        self._events = (Event * MAX_EVENTS).from_address(events_of(self.ptr))
        self.io = memoryview((c_double * IO_SIZE).from_address(io_of(self.ptr))).cast("B")
        self.inputs = np.frombuffer(self.io, dtype=np.float64)[2 : 2 + N_INPUTS]
        self._inputs_ptr = ctypes.cast(io_of(self.ptr) + 16, POINTER(c_double))

    def __repr__(self) -> str:
        return f"Model({self.state!r})"

    @property
    def message(self) -> str:
        """The core's message of the last failing call (or the last warning)."""
        return message_of(self.ptr).decode(errors="replace")

    def events(self) -> list[tuple[float, int, int, str]]:
        """(time, from_stage, to_stage, reason) of the events of the last call."""
        return [(e.time, e.from_stage, e.to_stage, e.reason.decode(errors="replace"))
                for e in self._events[: n_events_of(self.ptr)]]  # fmt: skip

    def step_inputs(self, t: float, h: float) -> int:
        """camt_controller_step_io on t, h and the values in :attr:`inputs`; returns its code
        (CamtStatus + SAMPLE_RATE_WARNING + 16·n_events)."""
        _pack_time(self.io, 0, t, h)
        return step_io(self.ptr)

    def initial_outputs(self) -> int:
        """camt_controller_initial_outputs on the values in :attr:`inputs`."""
        return initial_outputs(self.ptr, self._inputs_ptr)

    def check_first(self, values: list[float], n_items: int) -> str:
        """The core's message for the first failing of the first `n_items` checks of a step on
        t, h, inputs = values[0], values[1], values[2:] ("" if they pass)."""
        padded = [*values[:n_items], *[0.0] * (2 + N_INPUTS - n_items)]
        inputs = (c_double * N_INPUTS)(*padded[2:])
        status = check_step(self.ptr, padded[0], padded[1], inputs, n_items)
        return self.message if status else ""

    def save(self) -> State:
        out = State()
        save(self.ptr, ctypes.byref(out))
        return out

    def restore(self, state: State) -> int:
        return restore(self.ptr, ctypes.byref(state))

    def reset(self) -> None:
        reset(self.ptr)
