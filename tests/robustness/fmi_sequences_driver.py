"""The FMI side of the call-sequence tests: the project's FMUs under fmpy's FMU2Slave.

One extraction per FMU file and process, shared by every instance and registered with
orchestration.slaves (so that the pytest plugin orchestration/pytest_exit.py ends the
process without the interpreter teardown that pythonfmu binaries were seen to corrupt).
Every call goes through :meth:`Instance.call`, which returns the FMI status (never raises
for one), the value and the log messages the call produced; anything else than an
FMICallException out of fmpy would be a broken binding and is passed on.
"""

from __future__ import annotations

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

    @property
    def errors(self) -> list[str]:
        return [m for s, m in self.logs if s >= 3]


class Session:
    """One FMU file: its modelDescription and its one extraction."""

    def __init__(self, path: Path) -> None:
        from fmpy import read_model_description

        from orchestration import slaves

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
        from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

        self.session = session
        self.logs: list[tuple[int, str]] = []

        def logger(_env, _instance, status, _category, message):
            self.logs.append((int(status), message.decode("utf-8", "replace") if message else ""))

        # the wrapper keeps a pointer to the callbacks: they live as long as this object
        self._logger = fmi2CallbackLoggerTYPE(logger)
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = self._logger
        md = session.md
        self.fmu = FMU2Slave(
            guid=md.guid,
            unzipDirectory=session.unzipdir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.fatal = False
        result = self.call("instantiate", callbacks=self._callbacks, loggingOn=True)
        if result.status != "OK":
            raise RuntimeError(f"fmi2Instantiate of {session.path.name}: {result}")

    def call(self, name: str, *args, **kwargs) -> Result:
        from fmpy.fmi1 import FMICallException

        first = len(self.logs)
        self.session.calls += 1
        try:
            value = getattr(self.fmu, name)(*args, **kwargs)
            status = "OK"
        except FMICallException as exc:
            value, status = None, STATUS.get(exc.status, str(exc.status))
        if status == "Fatal":
            self.fatal = True
        return Result(status, value, self.logs[first:])

    def last_successful_time(self) -> float:
        result = self.call("getRealStatus", LAST_SUCCESSFUL_TIME)
        return result.value if result.status == "OK" else math.nan

    def close(self, states) -> None:
        """Free the FMU states still held and the instance (not after Fatal: the wrapper has
        released the instance's objects already, freeing it again would be a double free)."""
        if self.fatal:
            return
        for state in states:
            self.call("freeFMUstate", state)
        self.call("freeInstance")
