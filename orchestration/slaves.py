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
import math
import shutil
from dataclasses import dataclass, field

from controller import ControllerInputs, ShiftController, initial_outputs
from controller.ports import INPUT_PORTS as CONTROLLER_INPUTS
from controller.ports import OUTPUT_PORTS as CONTROLLER_OUTPUTS
from controller.ports import parameters_from_ports as controller_parameters
from plant import Plant, PlantInputs, consistent_initial_state
from plant.ports import INPUT_PORTS as PLANT_INPUTS
from plant.ports import OUTPUT_PORTS as PLANT_OUTPUTS
from plant.ports import PARAMETER_PORTS as PLANT_PARAMETERS
from plant.ports import parameters_from_ports as plant_parameters

ROLES = {
    "plant": (PLANT_INPUTS, PLANT_OUTPUTS),
    "controller": (CONTROLLER_INPUTS, CONTROLLER_OUTPUTS),
}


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

    def __reduce__(self):  # pickled by the isolated child (orchestration.isolation)
        return SlaveError, (self.name, self.call, self.time, self.status, self.detail, self.log)


# ---------------------------------------------------------------------- Python backend
class PythonPlant:
    """The plant component in-process (no FMI), with the FMU adapter's semantics."""

    name = "plant (python)"

    def __init__(self, parameters: dict) -> None:
        values = {p.name: p.start for p in PLANT_PARAMETERS}
        values.update(parameters)
        self._values = values
        self._params = plant_parameters(values)
        self._plant: Plant | None = None
        self._inputs = PlantInputs()
        self.outputs: list = []

    def initialize(self, start: float, stop: float, inputs: list) -> None:
        v = self._values
        init = consistent_initial_state(
            self._params, int(v["initial_gear"]), float(v["initial_vehicle_speed"]),
            float(v["initial_motor_torque"]), road_grade=float(v["initial_road_grade"]),
        )  # fmt: skip
        self._plant = Plant(self._params, init, start_time=start)
        self.outputs = list(self._plant.outputs[1:])

    def set_inputs(self, values: list) -> None:
        self._inputs = PlantInputs(*values)

    def step(self, t: float, h: float) -> None:
        try:
            self.outputs = list(self._plant.step(t, h, self._inputs)[1:])
        except Exception as exc:
            raise SlaveError(self.name, "step", t, "error", str(exc)) from exc

    def terminate(self) -> None:
        pass

    @property
    def events(self):
        return self._plant.events if self._plant else []


class PythonController:
    """The shift controller in-process (no FMI), with the FMU adapter's semantics."""

    name = "controller (python)"

    def __init__(self, parameters: dict) -> None:
        self._params = controller_parameters(parameters)
        self._ctl = ShiftController(self._params)
        self._inputs: ControllerInputs | None = None
        self.outputs: list = []

    def initialize(self, start: float, stop: float, inputs: list | None) -> None:
        if inputs is None:  # the FMU's start values
            inputs = [p.start for p in CONTROLLER_INPUTS]
        self._inputs = ControllerInputs(*inputs)
        self.outputs = list(initial_outputs(self._params, self._inputs))

    def set_inputs(self, values: list) -> None:
        self._inputs = ControllerInputs(*values)

    def step(self, t: float, h: float) -> None:
        try:
            self.outputs = list(self._ctl.step(t + h, h, self._inputs))
        except Exception as exc:
            raise SlaveError(self.name, "step", t, "error", str(exc)) from exc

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
)  # fmt: skip
_CALL = {name: k for k, name in enumerate(FMI_CALLS) if name}


class Heartbeat:
    """Which FMU is in which call at what simulation time, for a watchdog in another process.

    FmuSlave stores the call's code before every call into the binary and its simulation
    time once per step: float64 stores into a buffer (~20 ns each, no clock read). In an
    isolated run (orchestration.isolation) the buffer is a file mapped by both processes, so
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


#: the heartbeat every FmuSlave created from now on writes to (orchestration.isolation
#: replaces it in the child before any slave is made)
HEARTBEAT = Heartbeat()
#: called with (instance name, log line) for every FMU log message, if set (the isolated child
#: appends them to a file, so that the log survives a crash)
LOG_SINK = None


_EXTRACTED: dict[tuple, str] = {}


def fmus_were_loaded() -> bool:
    """Whether this process has loaded an FMU binary (see :func:`exit_process`)."""
    return bool(_EXTRACTED)


def exit_process(code: int) -> None:
    """Exit with `code`; after FMUs were loaded, without the interpreter's teardown.

    pythonfmu binaries loaded into a Python host were seen to corrupt the heap while the
    interpreter finalizes ("corrupted double-linked list", exit 134), after every output was
    written — sporadically, more often after many runs in one process. Everything is flushed
    and closed by the time this is called, so skipping the teardown loses nothing and keeps
    the exit code the caller's.
    """
    import os
    import sys

    sys.stdout.flush()
    sys.stderr.flush()
    if fmus_were_loaded():
        _remove_extractions()
        os._exit(code)
    sys.exit(code)


def _extracted(path) -> str:
    """One extraction per FMU file and process, shared by all its instances.

    Each extraction holds its own copy of the pythonfmu binary, and every copy that is loaded
    stays loaded (with its static state) until the process exits: extracting per run piles up
    copies, and their teardown at exit was seen to corrupt the heap after many runs. Keyed by
    path, size and mtime, so a rebuilt FMU is extracted afresh. Removed at exit.

    Extraction goes through orchestration.fmu_archive (entry, size and compression-ratio
    limits, nothing outside a private folder; FmuArchiveError otherwise), never fmpy's
    `extract`.
    """
    from pathlib import Path

    from .fmu_archive import extract as safe_extract

    p = Path(path).resolve()
    st = p.stat()
    key = (str(p), st.st_size, st.st_mtime_ns)
    folder = _EXTRACTED.get(key)
    if folder is None:
        folder = _EXTRACTED[key] = str(safe_extract(p))
    return folder


@atexit.register
def _remove_extractions() -> None:
    for folder in _EXTRACTED.values():
        shutil.rmtree(folder, ignore_errors=True)


class _StatusError(Exception):
    """A failing FMI status returned on the hot path (same role as fmpy's FMICallException)."""

    def __init__(self, status: int) -> None:
        super().__init__(f"status {status} ({_STATUS.get(status, '?')})")
        self.status = status


@dataclass
class _Batch:
    """Value references of one type, and where their values go in the port-ordered list."""

    refs: list[int] = field(default_factory=list)
    positions: list[int] = field(default_factory=list)


class FmuSlave:
    """An FMU driven through fmpy's FMU2Slave, with the contract's port order.

    Args:
        path: the FMU.
        role: "plant" or "controller" (whose port contract applies).
        parameters: start values of parameters, by FMU variable name after `port_map`.
        port_map: contract name → the FMU's variable name (a third-party FMU's own names).
        name: the instance name used in messages.
    """

    def __init__(self, path, role: str, parameters: dict, port_map: dict, name: str) -> None:
        from fmpy import read_model_description
        from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

        self.name = name
        self.path = path
        self.md = read_model_description(str(path))
        self.log: list[str] = []
        self.events: list = []
        self._dead = False  # after Fatal: no further call
        self._slot = HEARTBEAT.register(name)
        self._hb = HEARTBEAT.slots  # after register: a full private record starts a new one
        self._code0 = 64.0 * self._slot
        self._unzipdir = _extracted(path)
        self._variables = {v.name: v for v in self.md.modelVariables}
        inputs, outputs = ROLES[role]
        rename = lambda n: port_map.get(n, n)  # noqa: E731
        self._in = self._batches([rename(p.name) for p in inputs])
        self._out = self._batches([rename(p.name) for p in outputs])
        self._out_names = [
            p.name if rename(p.name) == p.name else f"{p.name} ({rename(p.name)})" for p in outputs
        ]
        self._n_out = len(outputs)
        self._parameters = {port_map.get(k, k): v for k, v in parameters.items()}

        def logger(_env, _instance, status, category, message):
            line = f"{_STATUS.get(status, status)} {message.decode(errors='replace')}"
            self.log.append(line)
            sink = LOG_SINK
            if sink is not None:
                sink(name, line)

        self._logger = fmi2CallbackLoggerTYPE(logger)  # keep a reference: C holds a pointer
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = self._logger
        self._beat("dlopen")  # loading the binary runs its static constructors
        self._fmu = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=self._unzipdir,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self._call(
            "instantiate",
            0.0,
            lambda: self._fmu.instantiate(callbacks=callbacks, loggingOn=True),
            "fmi2Instantiate",
        )
        self.outputs: list = [0.0] * self._n_out
        self._bind_hot_path()

    def _bind_hot_path(self) -> None:
        """Raw ctypes entry points and preallocated arrays for the per-step calls.

        fmpy's convenience wrappers build new ctypes arrays and go through a generic
        dispatcher on every call; the per-step path here resolves everything once and checks
        the returned status itself (the same check: anything worse than Warning fails).
        """
        from fmpy.fmi2 import fmi2Integer, fmi2Real, fmi2ValueReference

        fmu = self._fmu
        raw = fmu._functions
        comp = fmu.component

        def arrays(batch: _Batch, ctype):
            n = len(batch.refs)
            return (fmi2ValueReference * n)(*batch.refs), (ctype * max(n, 1))(), n

        (in_r, in_i), (out_r, out_i) = self._in, self._out
        self._in_real, self._in_int = arrays(in_r, fmi2Real), arrays(in_i, fmi2Integer)
        self._out_real, self._out_int = arrays(out_r, fmi2Real), arrays(out_i, fmi2Integer)
        set_real, set_int = raw["fmi2SetReal"], raw["fmi2SetInteger"]
        get_real, get_int = raw["fmi2GetReal"], raw["fmi2GetInteger"]
        do_step = raw["fmi2DoStep"]
        in_r_pos, in_i_pos = in_r.positions, in_i.positions
        out_r_pos, out_i_pos = out_r.positions, out_i.positions
        vr_in_r, buf_in_r, n_in_r = self._in_real
        vr_in_i, buf_in_i, n_in_i = self._in_int
        vr_out_r, buf_out_r, n_out_r = self._out_real
        vr_out_i, buf_out_i, n_out_i = self._out_int
        outputs = self.outputs
        # the heartbeat (see Heartbeat): the call's code before each call, the time per step
        hb, code0, t_slot = self._hb, self._code0, 1 + self._slot
        c_set_real, c_set_int = code0 + _CALL["fmi2SetReal"], code0 + _CALL["fmi2SetInteger"]
        c_do_step, c_get_real = code0 + _CALL["fmi2DoStep"], code0 + _CALL["fmi2GetReal"]
        c_get_int = code0 + _CALL["fmi2GetInteger"]
        isfinite = math.isfinite

        last_ints: list = [None]

        def set_inputs(values) -> int:
            buf_in_r[:n_in_r] = [values[k] for k in in_r_pos]  # one C-level copy
            hb[0] = c_set_real
            status = set_real(comp, vr_in_r, n_in_r, buf_in_r) if n_in_r else 0
            if n_in_i:
                ints = [int(values[k]) for k in in_i_pos]
                if ints != last_ints[0]:  # gears and requests rarely change: set on change
                    for j, v in enumerate(ints):
                        buf_in_i[j] = v
                    hb[0] = c_set_int
                    status = max(status, set_int(comp, vr_in_i, n_in_i, buf_in_i))
                    last_ints[0] = ints
            return status

        def step_and_read(t: float, h: float) -> tuple[int, str]:
            """0 on success, a failing FMI status and the call, or -1: a non-finite output."""
            hb[0] = c_do_step
            status = do_step(comp, t, h, 1)
            if status > 1:
                return status, "doStep"
            hb[0] = c_get_real
            status = get_real(comp, vr_out_r, n_out_r, buf_out_r)
            if status > 1:
                return status, "getReal"
            reals = buf_out_r[:n_out_r]  # one C-level copy
            for k, v in zip(out_r_pos, reals, strict=True):
                outputs[k] = v
            if n_out_i:
                hb[0] = c_get_int
                status = get_int(comp, vr_out_i, n_out_i, buf_out_i)
                if status > 1:
                    return status, "getInteger"
                for k, v in zip(out_i_pos, buf_out_i[:n_out_i], strict=True):
                    outputs[k] = v
            hb[t_slot] = t + h
            if not isfinite(sum(reals)):  # one check per step; which one only if it fails
                return -1, "fmi2DoStep"
            return 0, ""

        self._set_inputs_raw, self._step_and_read = set_inputs, step_and_read

    def _batches(self, names: list[str]) -> tuple[_Batch, _Batch]:
        reals, ints = _Batch(), _Batch()
        for k, n in enumerate(names):
            v = self._variables[n]
            batch = reals if v.type == "Real" else ints
            batch.refs.append(v.valueReference)
            batch.positions.append(k)
        return reals, ints

    def _beat(self, fmi_call: str) -> None:
        self._hb[0] = self._code0 + _CALL[fmi_call]

    def _call(self, call: str, t: float, fn, fmi_call: str | None = None):
        if self._dead:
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
        reals, _ = self._out
        bad = [
            f"{self._out_names[k]} = {self.outputs[k]!r}"
            for k in reals.positions
            if not math.isfinite(self.outputs[k])
        ]
        if bad:  # else the sum overflowed: every value is finite
            detail = f"{', '.join(bad)} (read by fmi2GetReal)"
            raise SlaveError(self.name, call, t, "a non-finite output", detail, self.log)

    def _fail(self, call: str, t: float, exc: Exception):
        status_code = getattr(exc, "status", None)
        if status_code is None:  # not an FMI status: a crash of the binding itself
            raise SlaveError(self.name, call, t, "exception", repr(exc), self.log) from exc
        if status_code >= 4:
            self._dead = True  # fmi2Fatal: the standard allows no further call
        status = _STATUS.get(status_code, str(status_code))
        raise SlaveError(self.name, call, t, status, str(exc), self.log) from None

    def _set_parameters(self) -> None:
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

    def initialize(self, start: float, stop: float, inputs: list | None) -> None:
        fmu = self._fmu
        self._hb[1 + self._slot] = start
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
            self._call("setInputs", start, lambda: self.set_inputs(inputs))
        self._call(
            "exitInitializationMode", start, fmu.exitInitializationMode,
            "fmi2ExitInitializationMode",
        )  # fmt: skip
        self._call("getOutputs", start, self._read)
        if self.log and any(m.startswith(("Error", "Fatal")) for m in self.log):
            raise SlaveError(
                self.name, "exitInitializationMode", start, "Error", "see the log", self.log
            )
        self._check_finite("fmi2GetReal", start)

    def set_inputs(self, values: list) -> None:
        status = self._set_inputs_raw(values)
        if status > 1:  # at the last communication point (the heartbeat's time of this FMU)
            self._fail("setReal/setInteger", self._hb[1 + self._slot], _StatusError(status))

    def _read(self) -> None:
        reals, ints = self._out
        fmu = self._fmu
        out = self.outputs
        self._beat("fmi2GetReal")
        for k, v in zip(reals.positions, fmu.getReal(reals.refs), strict=True):
            out[k] = v
        if ints.refs:
            self._beat("fmi2GetInteger")
            for k, v in zip(ints.positions, fmu.getInteger(ints.refs), strict=True):
                out[k] = v

    def step(self, t: float, h: float) -> None:
        if self._dead:
            raise SlaveError(self.name, "doStep", t, "refused", "the instance returned Fatal")
        status, call = self._step_and_read(t, h)
        if status > 0:
            self._fail(call, t, _StatusError(status))
        elif status < 0:
            self._check_finite(call, t)

    def terminate(self) -> None:
        if self._dead:
            return
        self._beat("fmi2Terminate")
        with contextlib.suppress(Exception):  # after Error, terminate may be refused
            self._fmu.terminate()
        self._beat("fmi2FreeInstance")
        with contextlib.suppress(Exception):
            self._fmu.freeInstance()
        self._hb[0] = 0.0  # no call of this instance under way any more
