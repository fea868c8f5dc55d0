"""The two kinds of co-simulation slave the master drives, behind one small interface.

    slave.initialize(start, stop, inputs)   set start values/parameters, inputs, init mode
    slave.set_inputs(values)                inputs in the contract's input-port order
    slave.step(t, h)                        one communication step from t
    slave.outputs                           outputs in the contract's output-port order

:class:`FmuSlave` drives an FMU through fmpy's low-level FMU2Slave (value references resolved
once, inputs set and outputs read in one batch per type, every status checked).
:class:`PythonPlant` and :class:`PythonController` call the very `src/` objects the FMUs
wrap, with the adapters' timing — the monolithic reference.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import math
import platform
import shutil
import sys
from functools import partial
from pathlib import Path

import numpy as np

from camt.controller import ControllerInputs, ShiftController, initial_outputs
from camt.controller.ports import INPUT_PORTS as CONTROLLER_INPUTS
from camt.controller.ports import OUTPUT_PORTS as CONTROLLER_OUTPUTS
from camt.controller.ports import parameters_from_ports as controller_parameters
from camt.plant import Plant, PlantInputs, consistent_initial_state
from camt.plant.ports import INPUT_PORTS as PLANT_INPUTS
from camt.plant.ports import OUTPUT_PORTS as PLANT_OUTPUTS
from camt.plant.ports import PARAMETER_PORTS as PLANT_PARAMETERS
from camt.plant.ports import parameters_from_ports as plant_parameters

ROLES = {
    "plant": (PLANT_INPUTS, PLANT_OUTPUTS),
    "controller": (CONTROLLER_INPUTS, CONTROLLER_OUTPUTS),
}


def absent_ports(path, role: str, port_map: dict) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(inputs, outputs): the `role`'s contract ports (contract names) that the FMU at `path`
    has under neither its contract name nor the name `port_map` gives it. Only optional
    ports may be absent: the conformance check refuses an FMU without a required one."""
    from fmpy import read_model_description

    names = {v.name for v in read_model_description(str(path)).modelVariables}
    inputs, outputs = ROLES[role]

    def lacks(ports) -> tuple[str, ...]:
        return tuple(p.name for p in ports if port_map.get(p.name, p.name) not in names)

    return lacks(inputs), lacks(outputs)


def absent_signals(scenario, backend: str = "fmu") -> list[str]:
    """The trace signals (master.SIGNALS names) that no slave provides in this run: the
    optional outputs that the scenario's FMUs lack. Their columns in the trace and in
    traces.csv are NaN throughout, never zero; a metric or check that needs one must say it
    is unavailable. Empty for the monolithic backend (the project's components have every
    port) and for the project's FMUs."""
    if backend != "fmu":
        return []
    absent = []
    for role, component in (("plant", scenario.plant), ("controller", scenario.controller)):
        if not component.default_fmu:
            absent += absent_ports(component.fmu, role, component.port_map)[1]
    return absent


class SlaveError(RuntimeError):
    """A slave failed: which one, which call, at what time, with its log tail."""

    def __init__(self, name: str, call: str, time: float, status: str, detail: str, log=()):
        self.name, self.call, self.time, self.status = name, call, time, status
        self.detail = detail
        self.log = list(log)
        tail = "".join(f"\n    [{m}]" for m in self.log[-8:])
        super().__init__(
            f"{name}: {call} at t = {time:.6g} s returned {status}: {detail}"
            + (f"\n  FMU log:{tail}" if tail else "")
        )

    def __reduce__(self):  # pickled by the isolated child (camt.orchestration.safety.isolation)
        return SlaveError, (self.name, self.call, self.time, self.status, self.detail, self.log)


# ---------------------------------------------------------------------- Python backend
class _InProcess:
    """The array interface of the in-process components (see FmuSlave): `inputs` in port
    order, `outputs` in port order, `push()` (nothing to do), `step`, `advance`.

    With a component that has the array API (`input_array`, `step_array`, `output_array`),
    `inputs` IS the component's input array once it exists (the master's gather writes the
    component's inputs in place), and a step is `step_array(t, h)` with no inputs argument
    followed by one memoryview copy of the component's outputs into `outputs` (the master's
    signal vector after `bind_outputs`): no allocation per step. Without it, the component's
    object API with the inputs as a list (Integer ports as int)."""

    _INPUTS: tuple = ()
    _OUTPUTS: tuple = ()
    _component_outputs: np.ndarray | None = None  # the component's live output array

    def _setup_buffers(self) -> None:
        self.input_order = np.arange(len(self._INPUTS), dtype=np.intp)
        self.inputs = np.zeros(len(self._INPUTS))
        self.outputs = np.zeros(len(self._OUTPUTS))
        self._int_inputs = [k for k, p in enumerate(self._INPUTS) if p.type != "Real"]
        self._step_array = None
        self._bind_hot_path()

    def _adopt_input_array(self, component) -> None:
        """Use the component's own input array as `inputs` (its current values kept)."""
        array = getattr(component, "input_array", None)
        if (
            self._step_array is not None
            and isinstance(array, np.ndarray)
            and array.shape == self.inputs.shape
            and array.dtype == np.float64
            and array.flags.writeable
        ):
            array[:] = self.inputs
            self.inputs = array
        else:
            self._step_array = None  # no array API to write into: the list path

    def bind_outputs(self, buffer: np.ndarray) -> None:
        buffer[:] = self.outputs
        self.outputs = buffer
        self._bind_hot_path()

    def _bind_hot_path(self) -> None:
        """`step` (= `advance`): the component's step, then its outputs into `outputs`."""
        name, step_array, outputs = self.name, self._step_array, self.outputs
        if step_array is None:

            def step(t: float, h: float) -> None:
                try:
                    outputs[:] = self._call_component(t, h)
                except Exception as exc:
                    raise SlaveError(name, "step", t, "error", str(exc)) from exc

        else:
            source = self._component_outputs
            dst = memoryview(outputs).cast("B") if outputs.flags.c_contiguous else None
            src = memoryview(source).cast("B") if dst is not None else None
            dt = self._time_offset

            def step(t: float, h: float) -> None:
                try:
                    out = step_array(t + h if dt else t, h)
                except Exception as exc:
                    raise SlaveError(name, "step", t, "error", str(exc)) from exc
                if out is source and src is not None:
                    dst[:] = src
                else:  # pragma: no cover - a component that returns another array
                    outputs[:] = out

        self.step = self.advance = step

    def _values(self) -> list:
        values = self.inputs.tolist()
        for k in self._int_inputs:
            values[k] = int(values[k])
        return values

    def set_inputs(self, values) -> None:
        self.inputs[:] = values

    def push(self) -> None:
        pass


class PythonPlant(_InProcess):
    """The plant component in-process (no FMI), with the FMU adapter's semantics."""

    name = "plant (python)"
    _INPUTS, _OUTPUTS = PLANT_INPUTS, PLANT_OUTPUTS
    _time_offset = False  # the plant steps from t

    def __init__(self, parameters: dict) -> None:
        values = {p.name: p.start for p in PLANT_PARAMETERS}
        values.update(parameters)
        self._values_at_start = values
        self._params = plant_parameters(values)
        self._plant: Plant | None = None
        self._setup_buffers()

    def initialize(self, start: float, stop: float, inputs: list) -> None:
        v = self._values_at_start
        init = consistent_initial_state(
            self._params, int(v["initial_gear"]), float(v["initial_vehicle_speed"]),
            float(v["initial_motor_torque"]), road_grade=float(v["initial_road_grade"]),
        )  # fmt: skip
        plant = self._plant = Plant(self._params, init, start_time=start)
        self._step_array = getattr(plant, "step_array", None)
        self._component_outputs = getattr(plant, "output_array", None)
        self._adopt_input_array(plant)
        self.outputs[:] = plant.outputs[1:]
        self._bind_hot_path()

    def _call_component(self, t: float, h: float):
        return self._plant.step(t, h, PlantInputs(*self._values()))[1:]

    def terminate(self) -> None:
        pass

    @property
    def events(self):
        return self._plant.events if self._plant else []


class PythonController(_InProcess):
    """The shift controller in-process (no FMI), with the FMU adapter's semantics."""

    name = "controller (python)"
    _INPUTS, _OUTPUTS = CONTROLLER_INPUTS, CONTROLLER_OUTPUTS
    _time_offset = True  # the controller's sample at t + h (outputs for the next interval)

    def __init__(self, parameters: dict) -> None:
        self._params = controller_parameters(parameters)
        self._ctl = ShiftController(self._params)
        self._setup_buffers()
        self._step_array = getattr(self._ctl, "step_array", None)
        self._component_outputs = getattr(self._ctl, "output_array", None)
        self._adopt_input_array(self._ctl)
        self._bind_hot_path()

    def initialize(self, start: float, stop: float, inputs: list | None) -> None:
        if inputs is None:  # the FMU's start values
            inputs = [p.start for p in CONTROLLER_INPUTS]
        self.inputs[:] = inputs
        self.outputs[:] = initial_outputs(self._params, ControllerInputs(*self._values()))

    def _call_component(self, t: float, h: float):
        return self._ctl.step(t + h, h, ControllerInputs(*self._values()))

    def terminate(self) -> None:
        pass

    @property
    def events(self):
        return self._ctl.events


# ---------------------------------------------------------------------- FMU backend
_STATUS = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending"}

#: the calls an FmuSlave makes into an FMU binary, by heartbeat code (0: none)
FMI_CALLS = (
    None, "dlopen", "fmi2Instantiate", "fmi2SetupExperiment", "fmi2EnterInitializationMode",
    "fmi2SetReal", "fmi2SetInteger", "fmi2SetBoolean", "fmi2ExitInitializationMode",
    "fmi2GetReal", "fmi2GetInteger", "fmi2DoStep", "fmi2Terminate", "fmi2FreeInstance",
    "fmi3InstantiateCoSimulation", "fmi3EnterInitializationMode", "fmi3SetFloat64",
    "fmi3SetInt32", "fmi3SetBoolean", "fmi3ExitInitializationMode", "fmi3GetFloat64",
    "fmi3GetInt32", "fmi3DoStep", "fmi3Terminate", "fmi3FreeInstance", "fmi3EnterEventMode",
    "fmi3UpdateDiscreteStates", "fmi3EnterStepMode", "fmi3SetInt64",
)  # fmt: skip
_CALL = {name: k for k, name in enumerate(FMI_CALLS) if name}
#: the FMI 3 call that takes each FMI 2 call's place (fmi2SetupExperiment has none: its
#: start and stop time go to fmi3EnterInitializationMode)
FMI3_CALL = {
    "fmi2Instantiate": "fmi3InstantiateCoSimulation", "fmi2SetupExperiment": None,
    "fmi2EnterInitializationMode": "fmi3EnterInitializationMode",
    "fmi2SetReal": "fmi3SetFloat64", "fmi2SetInteger": "fmi3SetInt32",
    "fmi2SetBoolean": "fmi3SetBoolean", "fmi2ExitInitializationMode": "fmi3ExitInitializationMode",
    "fmi2GetReal": "fmi3GetFloat64", "fmi2GetInteger": "fmi3GetInt32", "fmi2DoStep": "fmi3DoStep",
    "fmi2Terminate": "fmi3Terminate", "fmi2FreeInstance": "fmi3FreeInstance",
}  # fmt: skip
#: the FMI types of a variable that the contract calls Real (FMI 2: Real; FMI 3: Float64)
REAL_TYPES = ("Real", "Float64")
#: the FMI 3 types a contract port may have: Real -> Float64, Integer -> Int32
_FMI3_PORT_TYPES = ("Float64", "Int32")


class Heartbeat:
    """Which FMU is in which call at what simulation time, for a watchdog in another process.

    FmuSlave stores the call's code before every call into the binary and its simulation
    time once per step: float64 stores into a buffer (~20 ns each, no clock read). In an
    isolated run (camt.orchestration.safety.isolation) the buffer is a file mapped by both
    processes, so
    the record outlives a crash and the parent sees a call that does not return; elsewhere it
    is private memory that nobody reads.

    Layout: float64 slot 0 = the call in progress or last made, as FMU slot · 64 + index in
    FMI_CALLS (0: none yet, or the instance was freed); slot 1 + k = the simulation time of
    FMU k (NaN before its initialization); then MAX_FMUS instance names of NAME_BYTES bytes.
    """

    MAX_FMUS = 8
    NAME_BYTES = 64
    _FLOATS = 1 + MAX_FMUS
    SIZE = 8 * _FLOATS + MAX_FMUS * NAME_BYTES

    def __init__(self, buffer=None) -> None:
        self._private = buffer is None
        self._attach(bytearray(self.SIZE) if buffer is None else buffer)

    def _attach(self, buffer) -> None:
        self.buffer = buffer
        view = memoryview(buffer)
        self.slots = view[: 8 * self._FLOATS].cast("d")
        self._names = view[8 * self._FLOATS : self.SIZE]
        self._next = 0

    def register(self, name: str) -> int:
        """A slot for one FMU instance (which keeps `slots` as it is now). A private record
        that is full starts a fresh buffer, so that every instance keeps a time of its own; a
        shared one reuses slots (a watched process makes one co-simulation's instances)."""
        if self._next >= self.MAX_FMUS and self._private:
            self._attach(bytearray(self.SIZE))
        slot = self._next % self.MAX_FMUS
        self._next += 1
        raw = name.encode("utf-8", "replace")[: self.NAME_BYTES]
        n = self.NAME_BYTES
        self._names[slot * n : (slot + 1) * n] = raw.ljust(n, b"\0")
        self.slots[1 + slot] = math.nan
        return slot

    def snapshot(self) -> bytes:
        """The whole record: a watchdog sees progress when it changes."""
        return self.slots.tobytes()

    def read(self) -> tuple[str | None, str | None, float | None]:
        """(FMU instance name, call, simulation time) of the call in progress or last made;
        (None, None, None) when no FMU call is under way."""
        code = int(self.slots[0])
        if code <= 0:
            return None, None, None
        slot, call = divmod(code, 64)
        if slot >= self.MAX_FMUS:
            return None, None, None
        n = self.NAME_BYTES
        name = bytes(self._names[slot * n : (slot + 1) * n]).rstrip(b"\0").decode(errors="replace")
        t = self.slots[1 + slot]
        fmi = FMI_CALLS[call] if call < len(FMI_CALLS) else f"call {call}"
        return name or None, fmi, None if math.isnan(t) else t


#: the heartbeat every FmuSlave created from now on writes to (camt.orchestration.safety.isolation
#: replaces it in the child before any slave is made)
HEARTBEAT = Heartbeat()
#: called with (instance name, log line) for every FMU log message, if set (the isolated child
#: appends them to a file, so that the log survives a crash)
LOG_SINK = None


_EXTRACTED: dict[tuple, str] = {}


def fmus_were_loaded() -> bool:
    """Whether this process has loaded an FMU binary through FmuSlave."""
    return bool(_EXTRACTED)


#: set by FmuSlave when it loads an FMU whose modelDescription says it is Python-written
_PYTHON_FMU_LOADED = [False]


def _is_python_fmu(md) -> bool:
    tool = (md.generationTool or "").lower()
    return "pythonfmu" in tool or bool(md.coSimulation.needsExecutionTool)


def python_fmus_were_loaded() -> bool:
    """Whether a Python-written (pythonfmu) FMU binary was loaded into this process, by
    FmuSlave or by anything else (fmpy.simulate_fmu in a test): such a binary is still
    mapped, and a pythonfmu binary sits next to its ``resources/pythonfmu`` package. A mapped
    FMU binary whose folder is gone cannot be told apart: it counts as Python-written."""
    if _PYTHON_FMU_LOADED[0]:
        return True
    try:
        with open("/proc/self/maps") as f:
            lines = f.read().splitlines()
    except OSError:  # not Linux: cannot tell, so be safe
        return fmus_were_loaded()
    for line in lines:
        fields = line.split(None, 5)
        if len(fields) < 6 or "/binaries/" not in fields[5]:
            continue
        path = fields[5]
        if path.endswith(" (deleted)"):
            return True
        binary = Path(path)
        if (binary.parent.parent.parent / "resources" / "pythonfmu").is_dir():
            return True
    return False


def exit_process(code: int) -> None:
    """Exit with `code`; after a Python-written FMU was loaded, without the interpreter's
    teardown.

    pythonfmu binaries loaded into a Python host were seen to corrupt the heap while the
    interpreter finalizes ("corrupted double-linked list", exit 134), after every output was
    written — sporadically, more often after many runs in one process. Everything is flushed
    and closed by the time this is called, so skipping the teardown loses nothing and keeps
    the exit code the caller's. The project's own FMUs are native C: with only those loaded
    the process exits through the normal teardown.
    """
    import os
    import sys

    sys.stdout.flush()
    sys.stderr.flush()
    if python_fmus_were_loaded():
        _remove_extractions()
        os._exit(code)
    sys.exit(code)


def _extracted(path) -> str:
    """One extraction per FMU file and process, shared by all its instances.

    Each extraction holds its own copy of the pythonfmu binary, and every copy that is loaded
    stays loaded (with its static state) until the process exits: extracting per run piles up
    copies, and their teardown at exit was seen to corrupt the heap after many runs. Keyed by
    path, size and mtime, so a rebuilt FMU is extracted afresh. Removed at exit.

    Extraction goes through camt.orchestration.safety.fmu_archive (entry, size and compression-ratio
    limits, nothing outside a private folder; FmuArchiveError otherwise), never fmpy's
    `extract`.
    """

    from camt.orchestration.safety.fmu_archive import extract as safe_extract

    p = Path(path).resolve()
    st = p.stat()
    key = (str(p), st.st_size, st.st_mtime_ns)
    folder = _EXTRACTED.get(key)
    if folder is None:
        folder = _EXTRACTED[key] = str(safe_extract(p))
    return folder


#: Keep FMU libraries loaded from one FmuSlave to the next in this process (set by
#: camt.orchestration.studies.sweep in a worker and by a warm isolated child, which run point after
#: point
#: of the same two FMUs). Loading one — parsing modelDescription.xml, dlopen, resolving the
#: fmi2 functions through fmpy — costs ~20 ms, a fifth of a short sweep point; with this on,
#: each FMU file's model description is parsed once and its loaded library is handed to the
#: next instance. Every FmuSlave still gets its own fresh instance (fmi2Instantiate at its
#: start, fmi2FreeInstance at terminate), so a point's results do not depend on the points
#: before it. Never for a Python-written FMU (its interpreter state would carry over).
KEEP_LOADED = False
_DESCRIPTIONS: dict[tuple, object] = {}  # file key → fmpy ModelDescription (read-only use)
_IDLE: dict[tuple, list] = {}  # (extraction folder, GUID) → loaded FMU2Slave, no instance


def _file_key(path) -> tuple:
    p = Path(path).resolve()
    st = p.stat()
    return (str(p), st.st_size, st.st_mtime_ns)


def _model_description(path):
    from fmpy import read_model_description

    if not KEEP_LOADED:
        return read_model_description(str(path))
    key = _file_key(path)
    md = _DESCRIPTIONS.get(key)
    if md is None:
        md = _DESCRIPTIONS[key] = read_model_description(str(path))
    return md


def _library(md, unzipdir: str, name: str):
    """An fmpy FMU2Slave over the FMU's library, without an instance: an idle one kept by
    KEEP_LOADED, else newly loaded."""
    from fmpy.fmi2 import FMU2Slave

    if KEEP_LOADED:
        try:  # pop, not test-then-pop: a Dask worker's threads may race for it
            fmu = _IDLE.get((unzipdir, md.guid), []).pop()
        except IndexError:
            pass
        else:
            fmu.instanceName = name  # what fmpy passes to fmi2Instantiate
            return fmu
    identifier = md.coSimulation.modelIdentifier
    return FMU2Slave(
        guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=identifier, instanceName=name
    )


def _release(fmu, md, unzipdir: str) -> None:
    """After fmi2FreeInstance: keep the library for the next instance, or unload it."""
    if KEEP_LOADED and not _is_python_fmu(md):
        _IDLE.setdefault((unzipdir, md.guid), []).append(fmu)
    else:
        fmu.freeLibrary()


@atexit.register
def _remove_extractions() -> None:
    for folder in _EXTRACTED.values():
        shutil.rmtree(folder, ignore_errors=True)


#: FmuSlave's per-step calls by FMI version: set Real, set Integer, doStep, get Real, get Integer
_HOT_CALLS = {
    2: ("fmi2SetReal", "fmi2SetInteger", "fmi2DoStep", "fmi2GetReal", "fmi2GetInteger"),
    3: ("fmi3SetFloat64", "fmi3SetInt32", "fmi3DoStep", "fmi3GetFloat64", "fmi3GetInt32"),
}
#: the calls as the hot path's errors name them: the inputs' set, the Real get, the Integer get
_HOT_NAMES = {
    2: ("setReal/setInteger", "getReal", "getInteger"),
    3: ("setFloat64/setInt32", "getFloat64", "getInt32"),
}


class _StatusError(Exception):
    """A failing FMI status returned on the hot path (same role as fmpy's FMICallException)."""

    def __init__(self, status: int) -> None:
        super().__init__(f"status {status} ({_STATUS.get(status, '?')})")
        self.status = status


def _pointer(array: np.ndarray) -> ctypes.c_void_p:
    """The address of a contiguous numpy buffer as a ctypes argument (the array must outlive
    every call that receives it)."""
    assert array.flags.c_contiguous
    return ctypes.c_void_p(array.ctypes.data)


#: The logger is variadic (a printf format, then its arguments), which ctypes cannot receive,
#: and formatting an FMU's text as a format is unsafe (a %n in it writes memory: the fault
#: FMU logs such text). So the format is taken verbatim, except the safe convention of
#: native FMUs, the format "%s" with the text as its one argument: on the x86-64 System V
#: and AArch64 (Linux) ABIs the first variadic argument after the five fixed ones arrives in
#: the sixth integer register, which a six-argument callback receives; it is read only when
#: the format is exactly "%s", i.e. when the FMU passed a string there.
_FIRST_VARARG_IN_REGISTER = sys.platform.startswith("linux") and platform.machine() in (
    "x86_64", "aarch64",
)  # fmt: skip
_LOGGER_WITH_ARGUMENT = ctypes.CFUNCTYPE(
    None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p,
    ctypes.c_void_p,
)  # fmt: skip


class FmuSlave:
    """An FMU (FMI 2.0 or 3.0 co-simulation) driven through fmpy's FMU2Slave or FMU3Slave,
    with the contract's port order.

    Args:
        path: the FMU.
        role: "plant" or "controller" (whose port contract applies).
        parameters: start values of parameters, by FMU variable name after `port_map`.
        port_map: contract name → the FMU's variable name (a third-party FMU's own names).
        name: the instance name used in messages.
        undriven: contract inputs that nothing drives (their source, an optional output of
            the other slave, is absent): not set, they keep the FMU's start values.

    Optional ports (``Port.required`` false) the FMU lacks: an absent output is never read
    and stays NaN in `outputs` (the trace's column is NaN, not zero), an absent input is not
    set; `absent_outputs` and `absent_inputs` name them (contract names). A required port
    it lacks is a SlaveError (`camt check-fmu` and the scenario check refuse it first).

    Besides the list interface (`set_inputs`, `step`), the master's array interface:
    `inputs` is the float64 transfer buffer of the inputs in `input_order` (the Real input
    ports, then the Integer ones: fmi2SetReal reads its leading part in place), `outputs`
    the float64 buffer of the outputs in port order (fmi2GetReal writes it in place),
    `push()` sets the inputs, `advance(t, h)` is push + step.

    FMI 3.0 (the modelDescription's fmiVersion): the same interface over fmi3SetFloat64 /
    fmi3SetInt32 / fmi3GetFloat64 / fmi3GetInt32 / fmi3DoStep, start and stop time given to
    fmi3EnterInitializationMode; the port variables must be Float64 (a contract Real) or
    Int32 (a contract Integer). Its per-step calls go through the C exchange helper and the
    master's C segment loop like an FMI 2 slave's (the helper's context says which standard's
    calls to make), except with early return, which steps in the master's Python loop (bit
    for bit the same algorithm). With
    ``early_return=True`` the instance is made with earlyReturnAllowed and eventModeUsed, and
    :meth:`step_to_event` / :meth:`event_iteration` give the master the FMU's early returns
    (``events: align``, camt.orchestration.cosim.master).
    """

    def __init__(
        self,
        path,
        role: str,
        parameters: dict,
        port_map: dict,
        name: str,
        undriven=(),
        early_return: bool = False,
    ) -> None:
        self.name = name
        self.path = path
        self.md = _model_description(path)
        self.fmi_version = 3 if str(self.md.fmiVersion).startswith("3") else 2
        self.early_return = bool(early_return)
        if self.early_return and self.fmi_version != 3:
            what = "early return needs an FMI 3.0 FMU (earlyReturnAllowed), this one is FMI 2.0"
            raise SlaveError(name, "instantiate", 0.0, "refused", what)
        if _is_python_fmu(self.md):
            _PYTHON_FMU_LOADED[0] = True
        self.log: list[str] = []
        self.events: list = []
        self._dead = [False]  # after Fatal: no further call (a cell: read by the hot path)
        self._slot = HEARTBEAT.register(name)
        self._hb = HEARTBEAT.slots  # after register: a full private record starts a new one
        self._code0 = 64.0 * self._slot
        self._unzipdir = _extracted(path)
        self._variables = {v.name: v for v in self.md.modelVariables}
        inputs, outputs = ROLES[role]
        rename = lambda n: port_map.get(n, n)  # noqa: E731
        for p in (*inputs, *outputs):
            if p.required and rename(p.name) not in self._variables:
                what = f"no variable {rename(p.name)!r} for the required {role} port {p.name!r}"
                raise SlaveError(name, "instantiate", 0.0, "refused", what)
        driven = [k for k, p in enumerate(inputs)
                  if rename(p.name) in self._variables and p.name not in set(undriven)]  # fmt: skip
        present = [k for k, p in enumerate(outputs) if rename(p.name) in self._variables]
        self.absent_inputs = tuple(p.name for k, p in enumerate(inputs) if k not in driven)
        self.absent_outputs = tuple(p.name for k, p in enumerate(outputs) if k not in present)
        port_variables = [self._variables[rename(p.name)] for p in (*inputs, *outputs)
                          if rename(p.name) in self._variables]  # fmt: skip
        if self.fmi_version == 3:
            for v in port_variables:
                if v.type not in _FMI3_PORT_TYPES:
                    what = (f"variable {v.name!r} is {v.type}: an FMI 3 port must be Float64 "
                            "(a contract Real) or Int32 (a contract Integer)")  # fmt: skip
                    raise SlaveError(name, "instantiate", 0.0, "refused", what)
        self._layout([self._variables[rename(inputs[k].name)] for k in driven],
                     [self._variables[rename(outputs[k].name)] for k in present])  # fmt: skip
        # the transfer order in terms of the contract's inputs (an undriven one has no place)
        self.input_order = np.array(driven, dtype=np.intp)[self.input_order]
        self._out_names = [
            p.name if rename(p.name) == p.name else f"{p.name} ({rename(p.name)})"
            for p in (outputs[k] for k in present)
        ]
        # the fmi2 calls read the present outputs into `_read` (compact); with an absent one,
        # `outputs` is the contract's full row and the read values are scattered into it
        self._present = np.array(present, dtype=np.intp)
        self._read = self.outputs
        if len(present) != len(outputs):
            self.outputs = np.full(len(outputs), math.nan)
        self._parameters = {port_map.get(k, k): v for k, v in parameters.items()}

        def logger(_env, _instance, status, category, message, first_argument=None):
            if message == b"%s" and first_argument:  # the text passed as the one argument
                message = ctypes.string_at(first_argument)
            line = f"{_STATUS.get(status, status)} {(message or b'').decode(errors='replace')}"
            self.log.append(line)
            sink = LOG_SINK
            if sink is not None:
                sink(name, line)

        if self.fmi_version == 3:
            self._instantiate_fmi3(logger)
        else:
            self._instantiate_fmi2(logger)
        self._bind_hot_path()

    def _instantiate_fmi2(self, logger) -> None:
        from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

        name = self.name
        callbacks = fmi2CallbackFunctions()
        if _FIRST_VARARG_IN_REGISTER:
            self._logger = _LOGGER_WITH_ARGUMENT(logger)  # a reference: C holds a pointer
            callbacks.logger = ctypes.cast(self._logger, fmi2CallbackLoggerTYPE)
        else:
            self._logger = fmi2CallbackLoggerTYPE(logger)
            callbacks.logger = self._logger
        self._beat("dlopen")  # loading the binary runs its static constructors
        self._fmu = _library(self.md, self._unzipdir, name)
        self._call(
            "instantiate",
            0.0,
            lambda: self._fmu.instantiate(callbacks=callbacks, loggingOn=True),
            "fmi2Instantiate",
        )

    def _instantiate_fmi3(self, logger) -> None:
        """fmi3InstantiateCoSimulation; its log callback has no variadic part (the message is
        formatted by the FMU)."""
        from fmpy.fmi3 import FMU3Slave

        def log_message(_env, status, category, message):
            logger(_env, None, status, category, message)

        self._logger = log_message  # fmpy keeps the ctypes wrapper; this keeps the closure
        self._beat("dlopen")  # loading the binary runs its static constructors
        self._fmu = FMU3Slave(
            guid=self.md.guid,
            unzipDirectory=self._unzipdir,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=self.name,
        )
        early = self.early_return
        self._call(
            "instantiate",
            0.0,
            lambda: self._fmu.instantiate(
                loggingOn=True, eventModeUsed=early, earlyReturnAllowed=early,
                logMessage=log_message,
            ),
            "fmi2Instantiate",
        )  # fmt: skip

    def _layout(self, inputs: list, outputs: list) -> None:
        """The transfer buffers and value-reference arrays, allocated once.

        Inputs: Real ports first, then the others (Integer, Enumeration, Boolean: set as
        fmi2Integer), each group in port order. Outputs: one fmi2GetReal writes all of them
        in port order; the value reference at a non-Real port's place is a Real output's
        (reading a variable twice is legal and has no effect), and the values that
        fmi2GetInteger returns then overwrite those places.
        """
        real_in = [k for k, v in enumerate(inputs) if v.type in REAL_TYPES]
        int_in = [k for k, v in enumerate(inputs) if v.type not in REAL_TYPES]
        self.input_order = np.array(real_in + int_in, dtype=np.intp)
        self.inputs = np.zeros(len(inputs))
        self._n_in_real = len(real_in)
        self._vr_in_real = np.array([inputs[k].valueReference for k in real_in], np.uint32)
        self._vr_in_int = np.array([inputs[k].valueReference for k in int_in], np.uint32)
        self._in_int = np.zeros(len(int_in), np.int32)
        real_out = [k for k, v in enumerate(outputs) if v.type in REAL_TYPES]
        int_out = [k for k, v in enumerate(outputs) if v.type not in REAL_TYPES]
        stand_in = outputs[real_out[0]].valueReference if real_out else 0
        self._vr_out_real = np.array(
            [v.valueReference if v.type in REAL_TYPES else stand_in for v in outputs], np.uint32
        )
        self._n_out_real = len(outputs) if real_out else 0
        self._out_real_positions = real_out
        self._out_int_positions = np.array(int_out, dtype=np.intp)
        self._vr_out_int = np.array([outputs[k].valueReference for k in int_out], np.uint32)
        self._out_int = (ctypes.c_int * max(len(int_out), 1))()  # items read as Python ints
        self.outputs = np.zeros(len(outputs))

    def bind_outputs(self, buffer: np.ndarray) -> None:
        """Read the outputs into `buffer` from now on (a contiguous float64 view, e.g. a part
        of the master's signal vector), which becomes `outputs`."""
        if buffer.shape != self.outputs.shape or buffer.dtype != np.float64:
            raise ValueError(f"bind_outputs: expected float64 {self.outputs.shape}")
        buffer[:] = self.outputs
        if self._read is self.outputs:  # no absent output: the fmi2 calls write the buffer
            self._read = buffer
        self.outputs = buffer
        self._bind_hot_path()

    def _scatter_absent(self) -> None:
        """With an absent output: every step's read values into their places in `outputs`
        (the absent places keep their NaN)."""
        if self._read is self.outputs:
            return
        put, where, read = self.outputs.put, self._present, self._read
        inner_step, inner_advance = self.step, self.advance

        def step(t: float, h: float) -> None:
            inner_step(t, h)
            put(where, read)

        def advance(t: float, h: float) -> None:
            inner_advance(t, h)
            put(where, read)

        self.step, self.advance = step, advance

    def _bind_hot_path(self) -> None:
        """The per-step calls: the fmi2 functions (FMI 3: fmi3SetFloat64 / fmi3SetInt32 /
        fmi3DoStep / fmi3GetFloat64 / fmi3GetInt32) with prebuilt ctypes arguments.

        Fresh function objects over the same library handle without argtypes (fmpy's carry
        argtypes, whose conversion costs per call), called with ctypes values made once:
        the instance, value-reference arrays, counts and buffer addresses, bound to each
        set and get call once (an FMI 3 one takes the count again, as nValues). doStep keeps
        argtypes for its two doubles (FMI 3: and its out-arguments). Every status is checked
        (anything worse than Warning fails); the heartbeat gets the call's code before each
        call. Both standards share the buffers, the set-on-change of the Integer inputs and
        the status rule; fmi3DoStep's out-arguments are checked every step:
        terminateSimulation is a failure, and so is an early return the master did not allow.
        """
        fmi3 = self.fmi_version == 3
        fmu = self._fmu
        lib = ctypes.CDLL(fmu.dll._name, handle=fmu.dll._handle)
        comp = ctypes.c_void_p(fmu.component)
        calls = _HOT_CALLS[self.fmi_version]
        set_real, set_int, do_step, get_real, get_int = (getattr(lib, c) for c in calls)
        for fn in (set_real, set_int, get_real, get_int, do_step):
            fn.restype = ctypes.c_int
        n_in_real, n_in_int = self._n_in_real, len(self._vr_in_int)
        n_out_real, n_out_int = self._n_out_real, len(self._vr_out_int)
        inputs, outputs = self.inputs, self._read
        int_inputs = inputs[n_in_real:]
        in_int_buf = self._in_int
        out_int_buf = self._out_int

        def bound(fn, vr: np.ndarray, n: int, buffer: ctypes.c_void_p) -> partial:
            """fn with all its arguments: (instance, value references, count, buffer), and for
            FMI 3 nValues (= the count: every port is a scalar)."""
            count = ctypes.c_size_t(n)
            return partial(fn, comp, _pointer(vr), count, buffer, *((count,) if fmi3 else ()))

        # the Real inputs lead the input buffer
        set_reals = bound(set_real, self._vr_in_real, n_in_real, _pointer(inputs))
        set_ints = bound(set_int, self._vr_in_int, n_in_int, _pointer(in_int_buf))
        get_reals = bound(get_real, self._vr_out_real, n_out_real, _pointer(outputs))
        out_int = ctypes.cast(out_int_buf, ctypes.c_void_p)  # a ctypes array: its address
        get_ints = bound(get_int, self._vr_out_int, n_out_int, out_int)
        positions = self._out_int_positions
        single = int(positions[0]) if n_out_int == 1 else None
        put = outputs.put
        values = outputs.tolist
        isfinite = math.isfinite
        # the heartbeat (see Heartbeat): the call's code before each call, the time per step
        hb, code0, t_slot = self._hb, self._code0, 1 + self._slot
        c_set_real, c_set_int, c_do_step, c_get_real, c_get_int = (code0 + _CALL[c] for c in calls)
        setting, getting_real, getting_int = _HOT_NAMES[self.fmi_version]
        dead, fail, name = self._dead, self._fail, self.name
        allow_early = self.early_return
        last_ints = [None]

        def push_status() -> int:
            """Set the inputs: 0 (or Warning) on success, else the failing status."""
            if n_in_real:
                hb[0] = c_set_real
                status = set_reals()
                if status > 1:
                    return status
            if n_in_int:
                key = int_inputs.tobytes()
                if key != last_ints[0]:  # gears and requests rarely change: set on change
                    in_int_buf[:] = int_inputs
                    hb[0] = c_set_int
                    status = set_ints()
                    last_ints[0] = key
                    if status > 1:
                        return status
            return 0

        def read_status() -> tuple[int, str]:
            """Get the outputs into `outputs`: (0, "") or (failing status, call)."""
            if n_out_real:
                hb[0] = c_get_real
                status = get_reals()
                if status > 1:
                    return status, getting_real
            if n_out_int:
                hb[0] = c_get_int
                status = get_ints()
                if status > 1:
                    return status, getting_int
                if single is not None:  # one Integer output: no list, no numpy put
                    outputs[single] = out_int_buf[0]
                else:
                    put(positions, out_int_buf[:n_out_int])
            return 0, ""

        def push() -> None:
            if dead[0]:
                raise SlaveError(name, setting, hb[t_slot], "refused",
                                 "the instance returned Fatal")  # fmt: skip
            status = push_status()
            if status:  # at the last communication point (the heartbeat's time of this FMU)
                fail(setting, hb[t_slot], _StatusError(status))

        if fmi3:  # fmi3DoStep's out-arguments, read after every step; the early return
            p_bool, p_double = ctypes.POINTER(ctypes.c_bool), ctypes.POINTER(ctypes.c_double)
            do_step.argtypes = (ctypes.c_void_p, ctypes.c_double, ctypes.c_double,
                                ctypes.c_bool, p_bool, p_bool, p_bool, p_double)  # fmt: skip
            event, terminate = ctypes.c_bool(), ctypes.c_bool()
            early, last_time = ctypes.c_bool(), ctypes.c_double()
            r_event, r_terminate = ctypes.byref(event), ctypes.byref(terminate)
            r_early, r_last = ctypes.byref(early), ctypes.byref(last_time)
            self._step_flags = (event, terminate, early, last_time)

            def raw_step(t: float, h: float) -> float:
                """fmi3DoStep from t over h, then the outputs: the time reached (t + h, or the
                lastSuccessfulTime of an early return)."""
                if dead[0]:
                    raise SlaveError(name, "doStep", t, "refused", "the instance returned Fatal")
                hb[0] = c_do_step
                status = do_step(comp, t, h, True, r_event, r_terminate, r_early, r_last)
                if status > 1:
                    fail("doStep", t, _StatusError(status))
                if terminate.value:
                    raise SlaveError(name, "doStep", t, "terminateSimulation",
                                     "the FMU asked to end the simulation", self.log)  # fmt: skip
                reached = t + h
                if early.value:
                    if not allow_early:
                        what = (
                            f"the FMU returned early at {last_time.value!r} s, which the "
                            "master did not allow (earlyReturnAllowed = false)"
                        )
                        raise SlaveError(name, "doStep", t, "earlyReturn", what, self.log)
                    reached = last_time.value
                status, call = read_status()
                if status:
                    fail(call, t, _StatusError(status))
                hb[t_slot] = reached
                if not isfinite(sum(values())):  # one test per step; which port only if it fails
                    self._check_finite("fmi3DoStep", t)
                return reached

            def step_and_read(t: float, h: float) -> None:
                raw_step(t, h)

            self._raw_step = stepping = raw_step  # advance calls it directly: one call less
        else:
            do_step.argtypes = (ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int)

            def step_and_read(t: float, h: float) -> None:
                if dead[0]:
                    raise SlaveError(name, "doStep", t, "refused", "the instance returned Fatal")
                hb[0] = c_do_step
                status = do_step(comp, t, h, 1)
                if status > 1:
                    fail("doStep", t, _StatusError(status))
                status, call = read_status()
                if status:
                    fail(call, t, _StatusError(status))
                hb[t_slot] = t + h
                if not isfinite(sum(values())):  # one test per step; which port only if it fails
                    self._check_finite("fmi2DoStep", t)

            stepping = step_and_read

        def push_step_and_read(t: float, h: float) -> None:
            if dead[0]:
                raise SlaveError(name, "doStep", t, "refused", "the instance returned Fatal")
            status = push_status()
            if status:
                fail(setting, hb[t_slot], _StatusError(status))
            stepping(t, h)

        self._push_status, self._read_status = push_status, read_status
        # (a Python stack at a crash in the FMU names these: the step and its read)
        self.push, self.step, self.advance = push, step_and_read, push_step_and_read
        if not allow_early:  # the C helper's doStep allows no early return (FMI 2 has none)
            self._bind_native_exchange(lib, comp)
        self._scatter_absent()

    def step_to_event(self, t: float, h: float) -> tuple[float, bool]:
        """Push the inputs and step from t over at most h (FMI 3, ``early_return``): (the
        time reached, whether the FMU returned early there, at an event it located). The
        outputs are those at the time reached."""
        if not self.early_return:
            raise SlaveError(self.name, "doStep", t, "refused",
                             "step_to_event needs a slave made with early_return=True")  # fmt: skip
        self.push()
        reached = self._raw_step(t, h)
        if self._read is not self.outputs:
            self.outputs.put(self._present, self._read)
        return reached, bool(self._step_flags[2].value)

    def event_iteration(self, t: float) -> None:
        """At an event time t (after an early return): fmi3EnterEventMode, the inputs set,
        fmi3UpdateDiscreteStates until the FMU needs no more, fmi3EnterStepMode, the
        outputs read. The master calls it with the other slave's outputs at t in `inputs`."""
        fmu = self._fmu
        self._call("enterEventMode", t, fmu.enterEventMode, "fmi3EnterEventMode")
        self.push()
        self._settle_event(t)
        self._call("getOutputs", t, lambda: self._raise_status(self._read_status()[0]))
        if self._read is not self.outputs:
            self.outputs.put(self._present, self._read)

    def _settle_event(self, t: float) -> None:
        """In eventMode: fmi3UpdateDiscreteStates until the FMU needs no more (at most 100
        times), then fmi3EnterStepMode."""
        fmu = self._fmu
        for _ in range(100):
            self._beat("fmi3UpdateDiscreteStates")
            result = self._call("updateDiscreteStates", t, fmu.updateDiscreteStates)
            discrete_needed, terminate = result[0], result[1]
            if terminate:
                raise SlaveError(self.name, "updateDiscreteStates", t, "terminateSimulation",
                                 "the FMU asked to end the simulation", self.log)  # fmt: skip
            if not discrete_needed:
                break
        else:
            what = "still needs a new discrete state after 100 iterations"
            raise SlaveError(self.name, "updateDiscreteStates", t, "no fixed point", what,
                             self.log)  # fmt: skip
        self._call("enterStepMode", t, fmu.enterStepMode, "fmi3EnterStepMode")

    def _set_parameters_fmi3(self) -> None:
        """The scenario's parameter values through the fmi3Set<Type> of each variable's type
        (an FMI 3 Enumeration is set as Int64)."""
        fmu = self._fmu
        groups: dict[str, list] = {}
        for key, value in self._parameters.items():
            v = self._variables[key]
            groups.setdefault(v.type, []).append((v.valueReference, value))
        for type_, pairs in groups.items():
            if type_ in ("Float64", "Float32"):
                convert = float
            elif type_ == "Boolean":
                convert = bool
            elif type_ == "Enumeration" or type_.startswith(("Int", "UInt")):
                convert = int
            else:
                raise ValueError(f"a {type_} parameter cannot be set from a scenario")
            setter = "Int64" if type_ == "Enumeration" else type_
            call = f"fmi3Set{setter}"
            if call in _CALL:
                self._hb[0] = self._code0 + _CALL[call]
            getattr(fmu, f"set{setter}")([r for r, _ in pairs], [convert(v) for _, v in pairs])

    def _bind_native_exchange(self, lib, comp) -> None:
        """The same per-step sequences as one foreign call each into the C helper
        (orchestration/cosim/native/fmu_exchange.c), if it is available: it makes the fmi2 (or
        fmi3) calls of the loaded binary with the heartbeat codes, the set-on-change of the Integer
        inputs, the time of the step and the finiteness test; the errors are raised here,
        by the same paths as the pure-ctypes closures (kept when there is no C compiler)."""
        try:  # (pyproject lists the package orchestration only: a wheel may lack this one)
            from camt.orchestration.cosim import native
        except ImportError:
            return
        ex = native.library()
        if ex is None:
            return
        address = lambda fn: ctypes.cast(fn, ctypes.c_void_p).value  # noqa: E731
        fmi3 = self.fmi_version == 3
        fmi_calls = _HOT_CALLS[self.fmi_version]
        fns = [getattr(lib, c) for c in fmi_calls]
        codes = [self._code0 + _CALL[c] for c in fmi_calls]
        hb = (ctypes.c_double * len(self._hb)).from_buffer(self._hb)
        positions = np.ascontiguousarray(self._out_int_positions, dtype=np.int64)
        last_ints = np.zeros(len(self._vr_in_int))
        t_slot = 1 + self._slot
        ctx = native.ExchangeContext(
            comp=comp.value, set_real=address(fns[0]), set_int=address(fns[1]),
            do_step=address(fns[2]), get_real=address(fns[3]), get_int=address(fns[4]),
            hb=ctypes.addressof(hb), t_slot=t_slot,
            c_set_real=codes[0], c_set_int=codes[1], c_do_step=codes[2], c_get_real=codes[3],
            c_get_int=codes[4],
            n_in_real=self._n_in_real, n_in_int=len(self._vr_in_int),
            n_out_real=self._n_out_real, n_out_int=len(self._vr_out_int),
            n_out=len(self._read),
            vr_in_real=self._vr_in_real.ctypes.data, vr_in_int=self._vr_in_int.ctypes.data,
            vr_out_real=self._vr_out_real.ctypes.data, vr_out_int=self._vr_out_int.ctypes.data,
            inputs=self.inputs.ctypes.data, in_int=self._in_int.ctypes.data,
            outputs=self._read.ctypes.data,
            out_int=ctypes.addressof(self._out_int), out_int_positions=positions.ctypes.data,
            last_ints=last_ints.ctypes.data, have_last=0, status=0, fmi3=int(fmi3), flags=0,
            last_time=0.0,
        )  # fmt: skip
        # what the context points to lives as long as the context does
        self._exchange = (ctx, hb, positions, last_ints, self.inputs, self._read)
        ref = ctypes.c_void_p(ctypes.addressof(ctx))
        c_push, c_step = ex.camt_exchange_push, ex.camt_exchange_step_read
        c_push_step = ex.camt_exchange_push_step_read
        hbv, dead, fail, name = self._hb, self._dead, self._fail, self.name
        setting, getting_real, getting_int = _HOT_NAMES[self.fmi_version]  # as _bind_hot_path's
        calls = {native.EX_DO_STEP: "doStep", native.EX_GET_REAL: getting_real,
                 native.EX_GET_INT: getting_int}  # fmt: skip
        nonfinite, pushing = native.EX_NONFINITE, (native.EX_SET_REAL, native.EX_SET_INT)

        def push_status() -> int:
            """Set the inputs: 0 (or Warning) on success, else the failing status."""
            return ctx.status if c_push(ref) else 0

        def failed(code: int, t: float) -> None:
            if code == nonfinite:
                self._check_finite(fmi_calls[2], t)  # fmi2DoStep / fmi3DoStep
            elif code == native.EX_FLAGS:  # FMI 3 only
                if ctx.flags & 1:
                    raise SlaveError(name, "doStep", t, "terminateSimulation",
                                     "the FMU asked to end the simulation", self.log)  # fmt: skip
                what = (
                    f"the FMU returned early at {ctx.last_time!r} s, which the master did "
                    "not allow (earlyReturnAllowed = false)"
                )
                raise SlaveError(name, "doStep", t, "earlyReturn", what, self.log)
            elif code in pushing:  # at the last communication point (this FMU's time)
                fail(setting, hbv[t_slot], _StatusError(ctx.status))
            else:
                fail(calls[code], t, _StatusError(ctx.status))

        def push() -> None:
            if dead[0]:
                raise SlaveError(name, setting, hbv[t_slot], "refused",
                                 "the instance returned Fatal")  # fmt: skip
            if c_push(ref):
                fail(setting, hbv[t_slot], _StatusError(ctx.status))

        def step_and_read(t: float, h: float) -> None:
            if dead[0]:
                raise SlaveError(name, "doStep", t, "refused", "the instance returned Fatal")
            code = c_step(ref, t, h)
            if code:
                failed(code, t)

        def push_step_and_read(t: float, h: float) -> None:
            if dead[0]:
                raise SlaveError(name, "doStep", t, "refused", "the instance returned Fatal")
            code = c_push_step(ref, t, h)
            if code:
                failed(code, t)

        self._push_status = push_status
        # (a Python stack at a crash in the FMU names these: the step and its read)
        self.push, self.step, self.advance = push, step_and_read, push_step_and_read
        # the master's C segment loop calls the helper itself and raises through this
        self._exchange_failed = failed

    def set_inputs(self, values) -> None:
        """The inputs in the contract's input-port order."""
        self.inputs[:] = np.asarray(values, dtype=np.float64)[self.input_order]
        self.push()

    def _beat(self, fmi_call: str) -> None:
        """The call's code into the heartbeat; `fmi_call` is the FMI 2 name (or "dlopen"),
        translated to the FMI 3 call that takes its place for an FMI 3 FMU."""
        if self.fmi_version == 3:
            fmi_call = FMI3_CALL.get(fmi_call, fmi_call)
            if fmi_call is None:
                return
        self._hb[0] = self._code0 + _CALL[fmi_call]

    def _call(self, call: str, t: float, fn, fmi_call: str | None = None):
        if self._dead[0]:
            raise SlaveError(self.name, call, t, "refused", "the instance returned Fatal before")
        if fmi_call is not None:
            self._beat(fmi_call)
        try:
            return fn()
        except Exception as exc:
            self._fail(call, t, exc)

    def _check_finite(self, call: str, t: float) -> None:
        """A non-finite Real output is a failure of the FMU (it would poison the other slave's
        inputs silently): SlaveError naming the port(s). Only the Reals can be NaN or inf."""
        out = self._read
        bad = [f"{self._out_names[k]} = {float(out[k])!r}" for k in self._out_real_positions
               if not math.isfinite(out[k])]  # fmt: skip
        if bad:  # else the sum overflowed: every value is finite
            getter = "fmi3GetFloat64" if self.fmi_version == 3 else "fmi2GetReal"
            detail = f"{', '.join(bad)} (read by {getter})"
            raise SlaveError(self.name, call, t, "a non-finite output", detail, self.log)

    def _fail(self, call: str, t: float, exc: Exception):
        status_code = getattr(exc, "status", None)
        if not isinstance(status_code, int):  # not an FMI status: a crash of the binding
            if isinstance(exc, SlaveError):
                raise exc
            raise SlaveError(self.name, call, t, "exception", repr(exc), self.log) from exc
        if status_code >= 4:
            self._dead[0] = True  # fmi2Fatal: the standard allows no further call
        status = _STATUS.get(status_code, str(status_code))
        raise SlaveError(self.name, call, t, status, str(exc), self.log) from None

    def _set_parameters(self) -> None:
        if self.fmi_version == 3:
            self._set_parameters_fmi3()
            return
        reals = [(self._variables[k].valueReference, float(v)) for k, v in self._parameters.items()
                 if self._variables[k].type == "Real"]  # fmt: skip
        ints = [(self._variables[k].valueReference, int(v)) for k, v in self._parameters.items()
                if self._variables[k].type in ("Integer", "Enumeration")]  # fmt: skip
        bools = [(self._variables[k].valueReference, bool(v)) for k, v in self._parameters.items()
                 if self._variables[k].type == "Boolean"]  # fmt: skip
        fmu = self._fmu
        if reals:
            self._beat("fmi2SetReal")
            fmu.setReal([r for r, _ in reals], [v for _, v in reals])
        if ints:
            self._beat("fmi2SetInteger")
            fmu.setInteger([r for r, _ in ints], [v for _, v in ints])
        if bools:
            self._beat("fmi2SetBoolean")
            fmu.setBoolean([r for r, _ in bools], [v for _, v in bools])

    def _raise_status(self, status: int) -> None:
        if status:
            raise _StatusError(status)

    def initialize(self, start: float, stop: float, inputs: list | None) -> None:
        fmu = self._fmu
        self._hb[1 + self._slot] = start
        if self.fmi_version == 3:  # the experiment's times come with the mode
            self._call(
                "enterInitializationMode", start,
                lambda: fmu.enterInitializationMode(startTime=start, stopTime=stop),
                "fmi2EnterInitializationMode",
            )  # fmt: skip
        else:
            self._call(
                "setupExperiment",
                start,
                lambda: fmu.setupExperiment(startTime=start, stopTime=stop),
                "fmi2SetupExperiment",
            )
            self._call(
                "enterInitializationMode", start, fmu.enterInitializationMode,
                "fmi2EnterInitializationMode",
            )  # fmt: skip
        self._call("setParameters", start, self._set_parameters)
        if inputs is not None:
            self.inputs[:] = np.asarray(inputs, dtype=np.float64)[self.input_order]
            self._call("setInputs", start, lambda: self._raise_status(self._push_status()))
        self._call(
            "exitInitializationMode", start, fmu.exitInitializationMode,
            "fmi2ExitInitializationMode",
        )  # fmt: skip
        if self.early_return:  # eventModeUsed: the start is an event (FMI 3 eventMode)
            self._settle_event(start)
        self._call("getOutputs", start, lambda: self._raise_status(self._read_status()[0]))
        if self._read is not self.outputs:
            self.outputs.put(self._present, self._read)
        if self.log and any(m.startswith(("Error", "Fatal")) for m in self.log):
            raise SlaveError(
                self.name, "exitInitializationMode", start, "Error", "see the log", self.log
            )
        self._check_finite("fmi2GetReal", start)

    def terminate(self) -> None:
        if self._dead[0]:
            return
        self._beat("fmi2Terminate")
        with contextlib.suppress(Exception):  # after Error, terminate may be refused
            self._fmu.terminate()
        self._beat("fmi2FreeInstance")
        with contextlib.suppress(Exception):
            if self.fmi_version == 3:  # fmi3FreeInstance; fmpy unloads the library
                self._fmu.freeInstance()
            else:  # the library is kept for the next instance (KEEP_LOADED) or unloaded
                self._fmu.fmi2FreeInstance(self._fmu.component)
                _release(self._fmu, self.md, self._unzipdir)
        self._hb[0] = 0.0  # no call of this instance under way any more
