"""ctypes binding of the plant core (``src/plant/native``, docs/NATIVE.md).

One :class:`Core` per plant: the C model struct allocated by ctypes (size from
``camt_plant_sizeof``), the parameter struct generated from :class:`PlantParameters`
(:func:`camt.native.codegen.ctypes_param_struct`), and zero-copy views of the members the
plant reads after every step (the outputs, the event count). Nothing here checks or computes
physics: the core validates every number; :mod:`camt.plant.plant` keeps the checks only Python can
make (types).

The library is ``$CAMT_PLANT_LIBRARY`` if set, else ``native/libcamt_plant.so`` next to this
module if present (a packed copy), else the one :func:`camt.native.build.library` compiles
and caches.
"""

from __future__ import annotations

import ctypes
import os
from pathlib import Path

import numpy as np

from .ports import INPUT_PORTS, OUTPUT_PORTS
from .state import N_STATES

N_INPUTS = len(INPUT_PORTS)
N_OUTPUTS = len(OUTPUT_PORTS)
#: The outputs of the core, in port order (PlantOutputs without its time).
OUTPUT_NAMES = tuple(p.name for p in OUTPUT_PORTS)
INPUT_NAMES = tuple(p.name for p in INPUT_PORTS)
N_FLOW_ROWS = 11  # energy.FLOWS and the sum of the dissipations
MESSAGE_SIZE = 1024
#: plant.h CamtPlantEventKind, in code order
EVENT_NAMES = (
    "contact",
    "mesh",
    "unmesh",
    "neutral",
    "lock",
    "slip_reversal",
    "cone_slip",
    "dog_release",
    "dog_grab",
    "tips",
    "tooth_on_tooth",
    "indexing",
    "enter",
    "impact",
    "pull_out",
    "stick",
    "stop",
    "ring_index",
)
OK, BAD_INPUT, BAD_STATE = 0, 1, 2
#: camt_plant_step_call's return for OK with events located in the step
STEP_EVENTS = 0x100

_double = ctypes.c_double
_int = ctypes.c_int


class Sleeve(ctypes.Structure):
    _fields_ = (
        ("position", _double),
        ("velocity", _double),
        ("side", _int),
        ("cone_locked", _int),
        ("meshed", _int),
    )


class Initial(ctypes.Structure):
    _fields_ = (
        ("x", _double * N_STATES),
        ("sleeve", Sleeve),
        ("motor_voltage", _double),
        ("road_grade", _double),
    )


class Engagement(ctypes.Structure):
    """plant.h CamtEngagement (the force engagement model's state)."""

    _fields_ = (
        ("phase", _double),
        ("ring_passed", _double),
        ("dog_angle", _double * 8),
        ("actuator_force", _double),
        ("actuator_work", _double),
        ("sleeve_loss", _double),
        ("impact_loss", _double),
        ("initial_sleeve_stored", _double),
    )


class State(ctypes.Structure):
    """plant.h CamtPlantState (the complete state)."""

    _fields_ = (
        ("time", _double),
        ("x", _double * N_STATES),
        ("sleeve", Sleeve),
        ("inputs", _double * N_INPUTS),
        ("flows", _double * N_FLOW_ROWS),
        ("lock_loss", _double),
        ("initial_stored", _double),
        ("cone_torque", _double),
        ("n_events", _double),
        ("eng", Engagement),
    )


class Event(ctypes.Structure):
    _fields_ = (("time", _double), ("kind", _int), ("gear", _int), ("detail", _double))


def library_path() -> Path:
    """The core library this process loads (compiled on first use)."""
    env = os.environ.get("CAMT_PLANT_LIBRARY")
    if env:
        return Path(env)
    packed = Path(__file__).resolve().parent / "native" / "libcamt_plant.so"
    if packed.exists():
        return packed
    from camt.native import build

    return build.library("plant")


def _load(path: Path):
    lib = ctypes.CDLL(str(path))
    vp, dp, cp = ctypes.c_void_p, ctypes.POINTER(_double), ctypes.c_char_p
    size_t = ctypes.c_size_t
    lib.camt_plant_sizeof.restype = size_t
    lib.camt_plant_sizeof.argtypes = ()
    lib.camt_plant_state_sizeof.restype = size_t
    lib.camt_plant_state_sizeof.argtypes = ()
    lib.camt_plant_offsets.restype = _int
    lib.camt_plant_offsets.argtypes = (ctypes.POINTER(size_t), _int)
    lib.camt_plant_check_params.restype = _int
    lib.camt_plant_check_params.argtypes = (vp, cp)
    lib.camt_consistent_initial_state.restype = _int
    lib.camt_consistent_initial_state.argtypes = (
        vp, _int, _double, _int, _double, _double, _int, _double, ctypes.POINTER(Initial), cp
    )  # fmt: skip
    lib.camt_plant_init.restype = _int
    lib.camt_plant_init.argtypes = (vp, vp, ctypes.POINTER(Initial), _double)
    lib.camt_plant_step.restype = _int
    lib.camt_plant_step.argtypes = (vp, _double, _double, dp)
    lib.camt_plant_step_call.restype = _int
    lib.camt_plant_step_call.argtypes = None  # called with the model array: no conversion
    lib.camt_plant_save.restype = None
    lib.camt_plant_save.argtypes = (vp, ctypes.POINTER(State))
    lib.camt_plant_restore.restype = _int
    lib.camt_plant_restore.argtypes = (vp, ctypes.POINTER(State))
    if lib.camt_plant_state_sizeof() != ctypes.sizeof(State):
        raise ImportError(
            f"plant core state is {lib.camt_plant_state_sizeof()} bytes, the binding's mirror "
            f"{ctypes.sizeof(State)}: the binding does not match plant.h"
        )
    return lib


PATH = library_path()
LIB = _load(PATH)
#: camt_plant_step_call without releasing the GIL (a ~1 µs call: releasing and re-taking it
#: would cost more than the call; an event step holds it for a few ms)
STEP_CALL = ctypes.PyDLL(str(PATH)).camt_plant_step_call
STEP_CALL.restype = _int
STEP_CALL.argtypes = None
_offsets = (ctypes.c_size_t * 7)()
LIB.camt_plant_offsets(_offsets, 7)
(OFFSET_STATE, OFFSET_OUTPUTS, OFFSET_N_EVENTS, OFFSET_EVENTS, OFFSET_MESSAGE, OFFSET_CALL,
 OFFSET_PACKED) = _offsets  # fmt: skip
#: struct formats of the call block (t, h, inputs) and of the packed outputs (time, then
#: the outputs with Integer ports as int64)
CALL_FORMAT = "=" + "d" * (2 + N_INPUTS)
PACKED_FORMAT = "=d" + "".join("q" if p.type == "Integer" else "d" for p in OUTPUT_PORTS)
MAX_EVENTS = 96  # plant.h CAMT_PLANT_MAX_EVENTS
MODEL_SIZE = LIB.camt_plant_sizeof()


def _param_class():
    from camt.native import codegen

    return codegen.ctypes_param_struct("plant")


ParamStruct = _param_class()


def param_struct(params) -> ctypes.Structure:
    """The core's parameter struct of a :class:`PlantParameters`."""
    from camt.native import codegen

    return codegen.fill_param_struct(ParamStruct, params)


def check_params(params) -> str | None:
    """The core's verdict on a parameter set: None, or the message (Python's wording)."""
    message = ctypes.create_string_buffer(MESSAGE_SIZE)
    if LIB.camt_plant_check_params(ctypes.byref(param_struct(params)), message) != OK:
        return message.value.decode("utf-8", "replace")
    return None


def consistent_initial_state(
    params, gear: int, vehicle_speed: float, motor_torque, road_grade: float, motor_speed
) -> tuple[int, Initial | str]:
    """(status, Initial) or (status, message) of camt_consistent_initial_state."""
    out = Initial()
    message = ctypes.create_string_buffer(MESSAGE_SIZE)
    status = LIB.camt_consistent_initial_state(
        ctypes.byref(param_struct(params)),
        gear,
        vehicle_speed,
        motor_torque is not None,
        0.0 if motor_torque is None else motor_torque,
        road_grade,
        motor_speed is not None,
        0.0 if motor_speed is None else motor_speed,
        ctypes.byref(out),
        message,
    )
    if status != OK:
        return status, message.value.decode("utf-8", "replace")
    return status, out


class Core:
    """One C plant model and zero-copy views of it.

    Attributes:
        model: the struct's memory (ctypes array of doubles, 8-byte aligned); pass it to
            ``LIB.camt_plant_step_call``.
        call: memoryview (format "d") of the struct's call block: t, h, the inputs in port
            order (what ``camt_plant_step_call`` steps with).
        input_view: numpy view of the inputs in the call block (port order, writable).
        inputs: a ctypes array for ``camt_plant_step`` (port order).
        outputs: numpy view of the struct's outputs (port order), valid after init.
    """

    def __init__(self, params) -> None:
        self.params = param_struct(params)
        self.model = (_double * ((MODEL_SIZE + 7) // 8))()
        self.address = ctypes.addressof(self.model)
        self.inputs = (_double * N_INPUTS)()
        self.call = (
            memoryview((_double * (2 + N_INPUTS)).from_buffer(self.model, OFFSET_CALL))
            .cast("B")
            .cast("d")
        )
        self.input_view = np.frombuffer(self.model, np.float64, N_INPUTS, OFFSET_CALL + 16)
        self.outputs = np.frombuffer(self.model, np.float64, N_OUTPUTS, OFFSET_OUTPUTS)
        self.outputs.flags.writeable = False
        self.outputs_c = (_double * N_OUTPUTS).from_buffer(self.model, OFFSET_OUTPUTS)
        self.n_events = _int.from_buffer(self.model, OFFSET_N_EVENTS)
        self.events = (Event * MAX_EVENTS).from_buffer(self.model, OFFSET_EVENTS)
        self.message = (ctypes.c_char * MESSAGE_SIZE).from_buffer(self.model, OFFSET_MESSAGE)
        self.state = State.from_buffer(self.model, OFFSET_STATE)
        self.x = np.frombuffer(self.model, np.float64, N_STATES, OFFSET_STATE + 8)

    def error(self) -> str:
        return self.message.value.decode("utf-8", "replace")

    def init(self, x, sleeve, motor_voltage: float, road_grade: float, start_time: float) -> int:
        initial = Initial()
        initial.x[:] = [float(v) for v in x]
        initial.sleeve = Sleeve(
            float(sleeve.position),
            float(sleeve.velocity),
            int(sleeve.side),
            int(bool(sleeve.cone_locked)),
            int(bool(sleeve.meshed)),
        )
        initial.motor_voltage = motor_voltage
        initial.road_grade = road_grade
        return LIB.camt_plant_init(
            self.address, ctypes.byref(self.params), ctypes.byref(initial), start_time
        )

    def save(self) -> State:
        out = State()
        LIB.camt_plant_save(self.address, ctypes.byref(out))
        return out

    def restore(self, state: State) -> int:
        return LIB.camt_plant_restore(self.address, ctypes.byref(state))

    def last_events(self) -> list[tuple[float, str, int, float]]:
        """(time, kind, gear, detail) of the events located inside the last step."""
        return [
            (e.time, EVENT_NAMES[e.kind], e.gear, e.detail)
            for e in self.events[: self.n_events.value]
        ]
