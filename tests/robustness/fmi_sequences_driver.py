"""The FMI side of the call-sequence tests: the project's FMUs under fmpy's FMU2Slave.

One extraction per FMU file and process, shared by every instance, made by
camt.orchestration.cosim.slaves (its safe extraction, removed at exit). Every call goes through
:meth:`Instance.call`, which returns the FMI status (never raises for one), the value and
the log messages the call produced, each with the status it was logged with; anything else
than an FMICallException out of fmpy would be a broken binding and is passed on.

The logger callback is variadic: the FMUs pass their text as the argument of a "%s" format,
which a ctypes callback cannot read. fmpy's native logger proxy (fmpy.logging.addLoggerProxy)
formats the message with its arguments and hands the text to the Python logger. The proxy
keeps one logger for the whole process (a static pointer: the last one added), so every
instance here gets the same one, created once and never freed, and its messages are routed
to the instance by the componentEnvironment pointer, a number per instance.

fmpy raises an FMICallException for a status above fmi2Warning and otherwise drops the
status (FMU2Slave.doStep returns None): :class:`FMU2StatusSlave` keeps the status of every
fmi2 function a method called, so that fmi2Warning is told from fmi2OK.
"""

from __future__ import annotations

import ctypes
import itertools
import math
from dataclasses import dataclass
from pathlib import Path

from fmi_sequences_model import FmuInfo

STATUS = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending"}
LAST_SUCCESSFUL_TIME = 2  # fmi2StatusKind fmi2LastSuccessfulTime


@dataclass
class Result:
    status: str
    value: object
    logs: list[tuple[int, str]]

    def messages(self, status: int) -> list[str]:
        """The messages logged with exactly this fmi2Status (1 Warning, 2 Discard, 3 Error)."""
        return [m for s, m in self.logs if s == status]

    @property
    def problems(self) -> list[tuple[int, str]]:
        """Every message of status Warning or worse."""
        return [(s, m) for s, m in self.logs if s >= 1]


def _status_slave():
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave

    class FMU2StatusSlave(FMU2Slave):  # fmpy finds the fmi2 functions by the "FMU2" prefix
        """FMU2Slave that records the status of every fmi2 function it calls."""

        statuses: list[int]

        def _call(self, fname: str, *args):
            try:
                result = super()._call(fname, *args)
            except FMICallException as exc:
                self.statuses.append(exc.status)
                raise
            if self._functions[fname].restype is ctypes.c_int:
                self.statuses.append(result)
            return result

    return FMU2StatusSlave


#: componentEnvironment → the log list of the instance it was given to
_ROUTES: dict[int, list[tuple[int, str]]] = {}
_NEXT_ENVIRONMENT = itertools.count(1)
_LOGGER: list = []  # the one ctypes logger of the process (fmpy's proxy points to it)


def _route(env, _instance, status, _category, message) -> None:
    logs = _ROUTES.get(env or 0)
    if logs is not None:
        logs.append((int(status), message.decode("utf-8", "replace") if message else ""))


def _callbacks(logs: list) -> tuple[int, object]:
    """Callbacks whose logger appends (status, text) to `logs`; (the environment key, the
    struct, which must outlive the instance)."""
    from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
    from fmpy.logging import addLoggerProxy

    if not _LOGGER:
        _LOGGER.append(fmi2CallbackLoggerTYPE(_route))
    key = next(_NEXT_ENVIRONMENT)
    _ROUTES[key] = logs
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = _LOGGER[0]
    callbacks.componentEnvironment = key
    addLoggerProxy(ctypes.byref(callbacks))  # the proxy formats "%s" + text into the text
    return key, callbacks


class Session:
    """One FMU file: its modelDescription and its one extraction."""

    def __init__(self, path: Path) -> None:
        from fmpy import read_model_description

        from camt.orchestration.cosim import slaves

        self.path = Path(path)
        self.md = read_model_description(str(self.path))
        self.info = FmuInfo.from_model_description(self.md)
        self.unzipdir = slaves._extracted(self.path)  # registered: see the docstring
        self.calls = 0

    def open(self, name: str) -> Instance:
        return Instance(self, name)


class Instance:
    """One instantiated FMU; `logs` collects every message, `calls` counts the FMI calls."""

    def __init__(self, session: Session, name: str) -> None:
        self.session = session
        self.logs: list[tuple[int, str]] = []

        # the FMU keeps a pointer to the callbacks: they live as long as this object
        self._environment, self._callbacks = _callbacks(self.logs)
        md = session.md
        self.fmu = _status_slave()(
            guid=md.guid,
            unzipDirectory=session.unzipdir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.fmu.statuses = []
        self.fatal = False
        result = self.call("instantiate", callbacks=self._callbacks, loggingOn=True)
        if result.status != "OK":
            raise RuntimeError(f"fmi2Instantiate of {session.path.name}: {result}")

    def call(self, name: str, *args, **kwargs) -> Result:
        from fmpy.fmi1 import FMICallException

        first = len(self.logs)
        self.session.calls += 1
        self.fmu.statuses = []
        try:
            value = getattr(self.fmu, name)(*args, **kwargs)
        except FMICallException:
            value = None
        worst = max(self.fmu.statuses, default=0)  # a method may call more than one function
        status = STATUS.get(worst, str(worst))
        if status == "Fatal":
            self.fatal = True
        return Result(status, value, self.logs[first:])

    def last_successful_time(self) -> float:
        result = self.call("getRealStatus", LAST_SUCCESSFUL_TIME)
        return result.value if result.status == "OK" else math.nan

    def close(self, states) -> None:
        """Free the FMU states still held and the instance (not after Fatal: FMI 2.0.4 §2.1.3,
        "it is not possible to call any other function for any of the FMU instances")."""
        if not self.fatal:
            for state in states:
                self.call("freeFMUstate", state)
            self.call("freeInstance")
        _ROUTES.pop(self._environment, None)
