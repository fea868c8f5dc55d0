"""What every FMU adapter of this project shares: ports → pythonfmu variables, safe steps, state.

pythonfmu turns any Python exception into fmi2Fatal, after which a further call can crash the
host; it does no FMI argument checks, and passes log text as a printf format string
(../shared/docs/INTEROP.md). :class:`SafeSlave` therefore

* registers the component's declared ports (name, causality, type, variability, start) in
  declaration order, so value references follow the declaration;
* checks every step (h > 0 and finite, t continuing from the last communication point, not
  past the stop time) and catches every exception inside `do_step`, logging a clear message
  with `%` escaped and returning False (fmi2Discard, the failing status Python can produce);
  an unexpected exception latches the instance (later steps are refused), a rejected input
  does not (the component is unchanged and the master may retry);
* serializes the whole component state for fmi2Get/SetFMUstate.

This module is packed into each FMU under a name unique to that FMU; it imports nothing
from the project.
"""

from __future__ import annotations

import json
import math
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
TIME_TOLERANCE = 1e-9


def escape_log(message: str) -> str:
    """A log message safe to pass as a printf format string (`%` → `%%`)."""
    return str(message).replace("%", "%%")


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
        self._start_time = 0.0
        self._stop_time: float | None = None
        self._time: float | None = None
        self._failed: str | None = None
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
        by_type: dict[str, dict[int, str]] = {"Real": {}, "Integer": {}, "Boolean": {}}
        settable: dict[str, dict[int, str]] = {"Real": {}, "Integer": {}, "Boolean": {}}
        for vr, port in enumerate(self.PORTS):
            by_type[port.type][vr] = port.name
            if port.causality != "output":
                settable[port.type][vr] = port.name
        self._get_names, self._set_names = by_type, settable

    # ------------------------------------------------------------------ fast value access
    # pythonfmu's own getters go through a lambda and an isinstance per variable; these read
    # the instance dict directly. A value reference of the wrong type raises KeyError, as
    # pythonfmu's TypeError would; writing an output is refused with a logged error.
    def get_real(self, vrs):
        d, names = self.__dict__, self._get_names["Real"]
        return [float(d[names[vr]]) for vr in vrs]

    def get_integer(self, vrs):
        d, names = self.__dict__, self._get_names["Integer"]
        return [int(d[names[vr]]) for vr in vrs]

    def get_boolean(self, vrs):
        d, names = self.__dict__, self._get_names["Boolean"]
        return [bool(d[names[vr]]) for vr in vrs]

    def _set(self, kind: str, vrs, values) -> None:
        d, names = self.__dict__, self._set_names[kind]
        for vr, value in zip(vrs, values, strict=True):
            name = names.get(vr)
            if name is None:
                self._log_error(f"set{kind}: value reference {vr} is not a settable {kind}")
            else:
                d[name] = value

    def set_real(self, vrs, values):
        self._set("Real", vrs, values)

    def set_integer(self, vrs, values):
        self._set("Integer", vrs, values)

    def set_boolean(self, vrs, values):
        self._set("Boolean", vrs, values)

    # ------------------------------------------------------------------ FMI hooks
    def setup_experiment(self, start_time: float, stop_time: float | None, tolerance):
        self._start_time = float(start_time or 0.0)
        self._stop_time = None if stop_time is None else float(stop_time)

    def exit_initialization_mode(self):
        try:
            self._create(self._start_time)
            self._time = self._start_time
        except Exception as exc:  # must never reach pythonfmu (it would become fmi2Fatal)
            self._fail(f"initialization failed: {exc}", exc)

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._failed is not None:
            self._log_error(f"do_step refused: the instance failed earlier ({self._failed})")
            return False
        try:
            self._check_step(current_time, step_size)
            self._step(current_time, step_size)
        except StepRejectedError as exc:
            self._log_error(f"do_step at t = {current_time!r} s rejected: {exc}")
            return False
        except self.INPUT_ERRORS as exc:
            self._log_error(f"do_step at t = {current_time!r} s rejected: {exc}")
            return False
        except Exception as exc:
            self._fail(f"do_step at t = {current_time!r} s failed: {exc}", exc)
            return False
        self._time = current_time + step_size
        return True

    def _get_fmu_state(self) -> dict[str, Any]:
        ports = {p.name: getattr(self, p.name) for p in self.PORTS}
        return {
            "ports": ports,
            "time": self._time,
            "stop_time": self._stop_time,
            "start_time": self._start_time,
            "failed": self._failed,
            "component": self._component_state() if self._time is not None else None,
        }

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        for name, value in state["ports"].items():
            setattr(self, name, value)
        self._time = state["time"]
        self._stop_time = state["stop_time"]
        self._start_time = state["start_time"]
        self._failed = state["failed"]
        if state["component"] is not None:
            self._restore_component_state(state["component"])

    @staticmethod
    def _fmu_state_to_bytes(state: dict[str, Any]) -> bytes:
        return json.dumps(state).encode("utf-8")

    @staticmethod
    def _fmu_state_from_bytes(state: bytes) -> dict[str, Any]:
        return json.loads(state.decode("utf-8"))

    # ------------------------------------------------------------------ helpers
    def _check_step(self, t: float, h: float) -> None:
        if self._time is None:
            raise StepRejectedError("do_step called before the end of initialization")
        if not (isinstance(h, float | int) and math.isfinite(h) and h > 0.0):
            raise StepRejectedError(f"communication step size h = {h!r} s must be finite and > 0")
        if not (isinstance(t, float | int) and math.isfinite(t)):
            raise StepRejectedError(f"communication point t = {t!r} s is not finite")
        if abs(t - self._time) > TIME_TOLERANCE * max(1.0, abs(self._time)):
            raise StepRejectedError(
                f"communication point t = {t!r} s does not continue from the last one, "
                f"t = {self._time!r} s"
            )
        stop = self._stop_time
        if stop is not None and t + h > stop + TIME_TOLERANCE * max(1.0, abs(stop)):
            raise StepRejectedError(f"step to t = {t + h!r} s goes past the stop time {stop!r} s")

    def _write_outputs(self, values) -> None:
        self.__dict__.update(zip(self._output_names, values, strict=True))

    def _log_error(self, message: str) -> None:
        self.log(escape_log(message), Fmi2Status.error)

    def _fail(self, message: str, exc: BaseException) -> None:
        self._failed = message
        tail = "".join(traceback.format_exception(exc)[-3:]).strip()
        self._log_error(f"{message}\n{tail}")

    # ------------------------------------------------------------------ to implement
    def _create(self, start_time: float) -> None:
        raise NotImplementedError

    def _step(self, t: float, h: float) -> None:
        raise NotImplementedError

    def _component_state(self) -> dict[str, Any]:
        raise NotImplementedError

    def _restore_component_state(self, state: dict[str, Any]) -> None:
        raise NotImplementedError
