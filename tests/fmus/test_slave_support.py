"""SafeSlave in-process: an unexpected exception never escapes do_step (pythonfmu would make
it fmi2Fatal), is logged with '%' escaped, and latches the instance."""

from __future__ import annotations

from pythonfmu.enums import Fmi2Status

from fmus.slave_support import SafeSlave, escape_log
from plant.ports import Port


class _Exploding(SafeSlave):
    PORTS = (
        Port("x", "input", "Real", "", "an input", 0.0),
        Port("y", "output", "Real", "", "an output", 0.0),
    )

    def _create(self, start_time):
        self.calls = 0

    def _step(self, t, h):
        self.calls += 1
        if self.calls == 2:
            raise ZeroDivisionError("50% of %s went wrong")
        self._write_outputs([self.x * 2])

    def _component_state(self):
        return {"calls": self.calls}

    def _restore_component_state(self, state):
        self.calls = state["calls"]


def _slave():
    s = _Exploding(instance_name="probe")
    s.setup_experiment(0.0, 1.0, None)
    s.exit_initialization_mode()
    return s


def test_escape_log():
    assert escape_log("100% %s") == "100%% %%s"


def test_unexpected_exception_is_contained_logged_and_latched():
    s = _slave()
    s.x = 1.5
    assert s.do_step(0.0, 0.1) is True and s.y == 3.0
    assert s.do_step(0.1, 0.1) is False  # the exception: Discard, not an uncaught raise
    messages = [m for m in s.log_queue if m.status == Fmi2Status.error]
    assert messages and "50%% of %%s went wrong" in messages[0].msg
    assert "ZeroDivisionError" in messages[0].msg
    assert s.do_step(0.1, 0.1) is False  # latched: no call after a failure succeeds
    assert "refused" in s.log_queue[-1].msg
    assert s.calls == 2


def test_state_round_trip_includes_failure_and_time():
    s = _slave()
    s.do_step(0.0, 0.1)
    state = s._fmu_state_from_bytes(s._fmu_state_to_bytes(s._get_fmu_state()))
    assert state["time"] == 0.1 and state["failed"] is None
