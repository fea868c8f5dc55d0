"""What every FMU adapter of this project shares: ports → pythonfmu variables, the FMI 2.0
co-simulation state machine, safe steps, state.

What pythonfmu 0.7.0 does with a call (its C++ wrapper, read and probed through fmpy): every
fmi2 function except fmi2FreeInstance, fmi2Reset, fmi2FreeFMUstate, fmi2SetDebugLogging,
fmi2CancelStep and the fmi2Get*Status inquiries calls one method of this class, without any
state or argument check of its own; fmi2Reset replaces the Python instance by a new one. The
returned status depends only on how the method ends: a normal return is fmi2OK (`do_step`
returning False: fmi2Discard), any Python exception is fmi2Fatal — and the wrapper has then
released the instance's Python objects without forgetting them, so a later call on that
instance, even fmi2FreeInstance, works on freed memory. **A Python method cannot make a call
return fmi2Error.** Log text reaches the host as a printf format string
(../shared/docs/INTEROP.md). :class:`SafeSlave` therefore

* registers the component's declared ports (name, causality, type, variability, start) in
  declaration order, so value references follow the declaration;
* never lets an exception out of an FMI method;
* enforces the FMI 2.0 co-simulation state machine (FMI 2.0.4 §4.2.4) with the states a
  pythonfmu slave can be in — instantiated, initializationMode, stepComplete, terminated,
  error (a doStep never returns Pending or a partial step, so there is no stepInProgress
  nor stepFailed). An illegal call (wrong state, unknown value reference, wrong type, an
  output or a fixed parameter set after initialization, bad setupExperiment arguments, a
  foreign or corrupt FMU state) is *refused*: it has no effect, it is logged with status
  Error naming the fmi2 function, the state and the reason, and it puts the instance in the
  error state, as fmi2Error would. Since Python cannot return fmi2Error, the call itself
  returns fmi2OK (fmi2DoStep: fmi2Discard); in the error state every fmi2DoStep is refused
  with fmi2Discard, so a master that ignores the log still stops at its next step. Only
  fmi2Reset or fmi2SetFMUstate with a state saved before the error leave the error state;
  values can still be read there (for diagnosis), as the standard allows;
* checks every step in stepComplete (h > 0 and finite, t continuing from the last
  communication point, not past the stop time) and catches every exception inside
  `do_step`: a step refused for its arguments or for a typed input error
  (`INPUT_ERRORS`) returns fmi2Discard with nothing computed (lastSuccessfulTime = t), the
  component unchanged and the instance still in stepComplete, so the master may retry; an
  unexpected exception puts the instance in the error state;
* serializes the whole instance (ports, time, FMI state, component) for fmi2Get/SetFMUstate;
  a restored state brings back the FMI state it was saved in.

Log messages have `%` escaped and are made valid UTF-8 (the wrapper encodes them; a lone
surrogate would make that fail). This module is packed into each FMU under a name unique to
that FMU; it imports nothing from the project.
"""

from __future__ import annotations

import contextlib
import json
import math
import numbers
import traceback
from typing import Any

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Causality, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real

_CAUSALITY = {
    "input": Fmi2Causality.input,
    "output": Fmi2Causality.output,
    "parameter": Fmi2Causality.parameter,
}
_VARIABILITY = {
    "continuous": Fmi2Variability.continuous,
    "discrete": Fmi2Variability.discrete,
    "fixed": Fmi2Variability.fixed,
    "tunable": Fmi2Variability.tunable,
}
_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean}
_KINDS = ("Real", "Integer", "Boolean", "String")
#: what a refused get returns for a value reference it cannot read
_FILL = {"Real": math.nan, "Integer": 0, "Boolean": False, "String": ""}
_ARTICLE = {"Real": "a Real", "Integer": "an Integer", "Boolean": "a Boolean", "String": "a String"}
_CONVERT = {"Real": float, "Integer": int, "Boolean": bool, "String": str}
TIME_TOLERANCE = 1e-9
_INF = math.inf

# FMI 2.0 co-simulation states (FMI 2.0.4 §4.2.4) a pythonfmu slave can be in
INSTANTIATED = "instantiated"
INITIALIZATION_MODE = "initializationMode"
STEP_COMPLETE = "stepComplete"
TERMINATED = "terminated"
ERROR = "error"
STATES = (INSTANTIATED, INITIALIZATION_MODE, STEP_COMPLETE, TERMINATED, ERROR)
#: fmi2GetXXX is allowed from initialization mode on, and in the error state for diagnosis
_READABLE = frozenset((INITIALIZATION_MODE, STEP_COMPLETE, TERMINATED, ERROR))
_STATE_KEYS = ("model", "fmi_state", "setup", "ports", "time", "stop_time", "start_time",
               "failed", "component")  # fmt: skip


def escape_log(message: str) -> str:
    """A log message safe to pass as a printf format string (`%` → `%%`) and to encode as
    UTF-8 (a lone surrogate becomes its backslash escape)."""
    text = str(message).encode("utf-8", "backslashreplace").decode("utf-8")
    return text.replace("%", "%%")


class StepRejectedError(ValueError):
    """A step was refused because of its arguments or inputs; the component is unchanged."""


class SafeSlave(Fmi2Slave):
    """Base of the project's FMU adapters. Subclasses define PORTS, `_create`, `_step`,
    `_component_state` and `_restore_component_state`, and list their typed input errors in
    `INPUT_ERRORS` (caught as rejected input rather than as a failure)."""

    PORTS: tuple = ()
    INPUT_ERRORS: tuple[type[BaseException], ...] = ()

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self._state = INSTANTIATED
        self._setup_done = False
        self._created = False  # `_create` succeeded: the component exists
        self._start_time = 0.0
        self._stop_time: float | None = None
        self._time: float | None = None
        self._failed: str | None = None  # why the instance is in the error state
        for port in self.PORTS:
            setattr(self, port.name, port.start)
            cls = _TYPES[port.type]
            self.register_variable(
                cls(
                    port.name,
                    causality=_CAUSALITY[port.causality],
                    variability=_VARIABILITY[port.variability],
                    description=port.description,
                )
            )
        self._output_names = tuple(p.name for p in self.PORTS if p.causality == "output")
        # value reference → attribute name, per type; value references are declaration order
        readable: dict[str, dict[int, str]] = {kind: {} for kind in _KINDS}
        before: dict[str, dict[int, str]] = {kind: {} for kind in _KINDS}  # up to exitInit
        stepping: dict[str, dict[int, str]] = {kind: {} for kind in _KINDS}  # in stepComplete
        for vr, port in enumerate(self.PORTS):
            readable[port.type][vr] = port.name
            if port.causality in ("input", "parameter"):
                before[port.type][vr] = port.name
            if port.causality == "input" or port.variability == "tunable":
                stepping[port.type][vr] = port.name
        self._get_names = readable
        # type → state → settable names; no entry for terminated and error: nothing is settable
        self._settable = {
            kind: {INSTANTIATED: before[kind], INITIALIZATION_MODE: before[kind],
                   STEP_COMPLETE: stepping[kind]}
            for kind in _KINDS
        }  # fmt: skip

    # ------------------------------------------------------------------ value access
    # pythonfmu's own getters go through a lambda and an isinstance per variable, and raise
    # (fmi2Fatal) on a bad value reference; these read the instance dict directly and refuse
    # a bad call instead. A refused get returns what it can read and NaN / 0 / False / "".
    def _get(self, kind: str, vrs) -> list:
        if self._state in _READABLE:
            if self._state == INITIALIZATION_MODE:
                self._calculate_initial_outputs()
            d, names, convert = self.__dict__, self._get_names[kind], _CONVERT[kind]
            try:
                return [convert(d[names[vr]]) for vr in vrs]
            except KeyError:
                pass
        return self._refused_get(kind, vrs)

    def get_real(self, vrs):
        return self._get("Real", vrs)

    def get_integer(self, vrs):
        return self._get("Integer", vrs)

    def get_boolean(self, vrs):
        return self._get("Boolean", vrs)

    def get_string(self, vrs):
        return self._get("String", vrs)

    # all or nothing: every name is looked up before any value is written, so a refused call
    # changes no value; in terminated and error nothing is settable, not even an empty list
    def _set(self, kind: str, vrs, values) -> None:
        names = self._settable[kind].get(self._state)
        if names is not None:
            try:
                keys = [names[vr] for vr in vrs]
            except KeyError:
                pass
            else:
                d = self.__dict__
                for key, value in zip(keys, values, strict=True):
                    d[key] = value
                return
        self._refuse_set(kind, vrs)

    def set_real(self, vrs, values):
        self._set("Real", vrs, values)

    def set_integer(self, vrs, values):
        self._set("Integer", vrs, values)

    def set_boolean(self, vrs, values):
        self._set("Boolean", vrs, values)

    def set_string(self, vrs, values):
        self._set("String", vrs, values)

    def _refuse_set(self, kind: str, vrs) -> None:
        if self._state not in self._settable[kind]:
            why = f"no variable can be set in state {self._state}"
        else:
            why = self._why_not_settable(kind, vrs)
        self._refuse(f"fmi2Set{kind}", why)

    # ------------------------------------------------------------------ FMI hooks
    def setup_experiment(self, start_time: float, stop_time: float | None, tolerance):
        call = "fmi2SetupExperiment"
        if self._state != INSTANTIATED:
            self._refuse(call, "allowed only in state instantiated, before initialization")
            return
        if not _finite(start_time):
            self._refuse(call, f"startTime = {start_time!r} s is not a finite number")
        elif stop_time is not None and not (_finite(stop_time) and stop_time >= start_time):
            self._refuse(call, f"stopTime = {stop_time!r} s is not a finite number >= "
                               f"startTime = {start_time!r} s")  # fmt: skip
        elif tolerance is not None and not (_finite(tolerance) and tolerance > 0.0):
            self._refuse(call, f"tolerance = {tolerance!r} is not a finite number > 0")
        else:
            self._start_time = float(start_time)
            self._stop_time = None if stop_time is None else float(stop_time)
            self._setup_done = True

    def enter_initialization_mode(self):
        call = "fmi2EnterInitializationMode"
        if self._state != INSTANTIATED:
            self._refuse(call, "allowed only in state instantiated")
        elif not self._setup_done:
            self._refuse(call, "fmi2SetupExperiment was not called (FMI 2.0 requires it first)")
        else:
            self._state = INITIALIZATION_MODE

    def exit_initialization_mode(self):
        if self._state != INITIALIZATION_MODE:
            self._refuse("fmi2ExitInitializationMode", "allowed only in state initializationMode")
            return
        try:
            self._create(self._start_time)
        except Exception as exc:  # must never reach pythonfmu (it would become fmi2Fatal)
            self._fail(f"fmi2ExitInitializationMode: initialization failed: {exc}", exc)
            return
        self._created = True
        self._time = self._start_time
        self._state = STEP_COMPLETE

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._state != STEP_COMPLETE:
            self._refuse("fmi2DoStep", self._why_no_step())
            return False
        try:
            self._check_step(current_time, step_size)
            self._step(current_time, step_size)
        except StepRejectedError as exc:
            self._log_error(f"fmi2DoStep at t = {current_time!r} s rejected: {exc}")
            return False
        except self.INPUT_ERRORS as exc:
            self._log_error(f"fmi2DoStep at t = {current_time!r} s rejected: {exc}")
            return False
        except Exception as exc:
            self._fail(f"fmi2DoStep at t = {current_time!r} s failed: {exc}", exc)
            return False
        self._time = current_time + step_size
        return True

    def terminate(self):
        if self._state != STEP_COMPLETE:
            self._refuse("fmi2Terminate", "allowed only in state stepComplete")
            return
        self._state = TERMINATED

    def _get_fmu_state(self) -> dict[str, Any]:
        try:
            component = self._component_state() if self._created else None
        except Exception as exc:  # a snapshot that cannot be restored, rather than fmi2Fatal
            self._fail(f"fmi2GetFMUstate failed: {exc}", exc)
            return {"invalid": f"the component state could not be saved: {exc}"}
        return {
            "model": type(self).__name__,
            "fmi_state": self._state,
            "setup": self._setup_done,
            "ports": {p.name: getattr(self, p.name) for p in self.PORTS},
            "time": self._time,
            "stop_time": self._stop_time,
            "start_time": self._start_time,
            "failed": self._failed,
            "component": component,
        }

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        problem = self._state_problem(state)
        if problem is not None:
            self._refuse("fmi2SetFMUstate", problem)
            return
        ports = state["ports"]
        try:
            self.__dict__.update(ports)  # the parameters first: `_create` reads them
            if state["component"] is not None:
                if not self._created:  # a state saved by another instance, before this one
                    self._build_for_restore(state["start_time"])  # was initialized
                    self._created = True
                self._restore_component_state(state["component"])
        except Exception as exc:
            self._fail(f"fmi2SetFMUstate failed: {exc}", exc)
            return
        self.__dict__.update(ports)
        self._state = state["fmi_state"]
        self._setup_done = state["setup"]
        self._time = state["time"]
        self._stop_time = state["stop_time"]
        self._start_time = state["start_time"]
        self._failed = state["failed"]

    # pythonfmu calls these two on the class (no instance to log to): they never raise, a
    # blob that cannot be read becomes a state that fmi2SetFMUstate refuses with the reason.
    @staticmethod
    def _fmu_state_to_bytes(state: dict[str, Any]) -> bytes:
        try:
            return json.dumps(state).encode("utf-8")
        except Exception as exc:
            return json.dumps({"invalid": f"the FMU state could not be serialized: {exc}"}).encode()

    @staticmethod
    def _fmu_state_from_bytes(state: bytes) -> dict[str, Any]:
        try:
            loaded = json.loads(bytes(state).decode("utf-8"))
        except Exception as exc:
            return {"invalid": f"the serialized FMU state is not readable: {exc}"}
        if not isinstance(loaded, dict):
            return {"invalid": "the serialized FMU state is not a saved state"}
        return loaded

    # ------------------------------------------------------------------ helpers
    def _check_step(self, t: float, h: float) -> None:
        # the fast path (every call from a C host passes floats): a few comparisons
        last, stop = self._time, self._stop_time
        if (
            type(h) is float
            and 0.0 < h < _INF
            and type(t) is float
            and abs(t - last) <= TIME_TOLERANCE * max(1.0, abs(last))
            and (stop is None or t + h <= stop + TIME_TOLERANCE * max(1.0, abs(stop)))
        ):
            return
        self._check_step_slow(t, h)

    def _check_step_slow(self, t: float, h: float) -> None:
        """Raise StepRejectedError naming the first bad argument (or return if none)."""
        if not (_finite(h) and h > 0.0):
            raise StepRejectedError(f"communication step size h = {h!r} s must be finite and > 0")
        if not _finite(t):
            raise StepRejectedError(f"communication point t = {t!r} s is not finite")
        if abs(t - self._time) > TIME_TOLERANCE * max(1.0, abs(self._time)):
            raise StepRejectedError(
                f"communication point t = {t!r} s does not continue from the last one, "
                f"t = {self._time!r} s"
            )
        stop = self._stop_time
        if stop is not None and t + h > stop + TIME_TOLERANCE * max(1.0, abs(stop)):
            raise StepRejectedError(f"step to t = {t + h!r} s goes past the stop time {stop!r} s")

    def _why_no_step(self) -> str:
        if self._state == ERROR:
            return f"the instance failed earlier ({self._failed})"
        if self._state == TERMINATED:
            return "the instance was terminated (fmi2Reset it to simulate again)"
        return "allowed only in state stepComplete, after fmi2ExitInitializationMode"

    def _why_not_settable(self, kind: str, vrs) -> str:
        allowed = self._settable[kind][self._state]
        for vr in vrs:
            if vr in allowed:
                continue
            port = self.PORTS[vr] if 0 <= vr < len(self.PORTS) else None
            if port is None:
                return f"value reference {vr} is not a variable of this FMU"
            what = f"value reference {vr} ({port.name})"
            if port.type != kind:
                return f"{what} is {_ARTICLE[port.type]}, not {_ARTICLE[kind]}"
            if port.causality == "output":
                return f"{what} is an output: outputs are computed by the FMU"
            return (f"{what} is a {port.variability} parameter: it can be set only before "
                    "fmi2ExitInitializationMode")  # fmt: skip
        return "no value reference is settable"  # pragma: no cover (called after a refusal)

    def _calculate_initial_outputs(self) -> None:
        """The outputs in initialization mode, from the parameters and inputs set so far.

        FMI 2.0 lets a master read the outputs (InitialUnknowns) in initialization mode and
        expects them computed from the values set: a master with an initialization pass
        (fmpy's container FMU, OMSimulator) hands the plant's initial outputs to the
        controller and the controller's holding command to the plant before either leaves
        initialization. A component that cannot be built yet (a value still to be set) keeps
        its outputs; the error, if it stays, is exitInitializationMode's to report.
        """
        with contextlib.suppress(Exception):  # not an error before exitInitializationMode
            self._create(self._start_time)

    def _refused_get(self, kind: str, vrs) -> list:
        names, d = self._get_names[kind], self.__dict__
        convert, fill = _CONVERT[kind], _FILL[kind]
        values = [convert(d[names[vr]]) if vr in names else fill for vr in vrs]
        call = f"fmi2Get{kind}"
        if self._state not in _READABLE:
            self._refuse(call, "variables can be read from initializationMode on")
            return values
        for vr in vrs:
            if vr not in names:
                port = self.PORTS[vr] if 0 <= vr < len(self.PORTS) else None
                if port is None:
                    self._refuse(call, f"value reference {vr} is not a variable of this FMU")
                else:
                    self._refuse(call, f"value reference {vr} ({port.name}) is "
                                       f"{_ARTICLE[port.type]}, not {_ARTICLE[kind]}")  # fmt: skip
                break
        return values

    def _state_problem(self, state: Any) -> str | None:
        if not isinstance(state, dict):
            return "not an FMU state of this FMU"
        if "invalid" in state:
            return str(state["invalid"])
        if state.get("model") != type(self).__name__:
            return f"the FMU state belongs to {state.get('model')!r}, not to {type(self).__name__}"
        if any(key not in state for key in _STATE_KEYS) or state["fmi_state"] not in STATES:
            return "the FMU state is incomplete"
        ports = state["ports"]
        if not isinstance(ports, dict) or set(ports) != {p.name for p in self.PORTS}:
            return "the FMU state does not hold this FMU's variables"
        return None

    def _write_outputs(self, values) -> None:
        self.__dict__.update(zip(self._output_names, values, strict=True))

    def _log_error(self, message: str) -> None:
        self.log(escape_log(message), Fmi2Status.error)

    def _refuse(self, call: str, why: str) -> None:
        """An illegal call: no effect, an Error message, and the instance in the error state."""
        state = self._state
        self._log_error(f"{call} refused in state {state}: {why}")
        if state != ERROR:
            self._failed = f"{call} was refused in state {state}: {why}"
            self._state = ERROR

    def _fail(self, message: str, exc: BaseException) -> None:
        if self._state != ERROR:
            self._failed = message
            self._state = ERROR
        tail = "".join(traceback.format_exception(exc)[-3:]).strip()
        self._log_error(f"{message}\n{tail}")

    # ------------------------------------------------------------------ to implement
    def _create(self, start_time: float) -> None:
        raise NotImplementedError

    def _step(self, t: float, h: float) -> None:
        raise NotImplementedError

    def _build_for_restore(self, start_time: float) -> None:
        """A component whose state `_restore_component_state` replaces next (fmi2SetFMUstate
        on an instance not initialized yet). By default `_create`; override it where
        `_create` also checks or computes from the current inputs."""
        self._create(start_time)

    def _component_state(self) -> dict[str, Any]:
        raise NotImplementedError

    def _restore_component_state(self, state: dict[str, Any]) -> None:
        raise NotImplementedError


def _finite(x: Any) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool) and math.isfinite(x)
