"""SafeSlave in-process: an unexpected exception never escapes do_step (pythonfmu would make
it fmi2Fatal), is logged with '%' escaped, and latches the instance; the FMI 2.0 state
machine refuses illegal calls (no effect, an Error message naming call and state, the error
state). The same rules through fmpy and the built FMUs: tests/robustness/
test_fmi_call_sequences.py."""

from __future__ import annotations

import json
import math

from pythonfmu.enums import Fmi2Status

from camt.fmus.slave_support import ERROR, STEP_COMPLETE, TERMINATED, SafeSlave, escape_log
from camt.plant.ports import Port


class _Exploding(SafeSlave):
    PORTS = (
        Port("x", "input", "Real", "", "an input", 0.0),
        Port("y", "output", "Real", "", "an output", 0.0),
        Port("k", "parameter", "Real", "", "a fixed parameter", 1.0, (), "fixed"),
        Port("n", "input", "Integer", "", "an integer input", 0, (), "discrete"),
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
    s.enter_initialization_mode()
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


def _errors(s):
    return [m.msg for m in s.log_queue if m.status == Fmi2Status.error]


def test_escape_log_makes_a_lone_surrogate_encodable():
    # the wrapper encodes log text as UTF-8; a lone surrogate crashed the host (SIGSEGV)
    assert escape_log("bad \udc80 %") == "bad \\udc80 %%"
    escape_log("\udc80").encode("utf-8")


def test_illegal_call_is_refused_logged_and_puts_the_instance_in_error():
    s = _slave()
    s.set_real([2], [5.0])  # k is a fixed parameter: only before exitInitializationMode
    assert s.k == 1.0 and s._state == ERROR
    assert _errors(s)[-1] == (
        "fmi2SetReal refused in state stepComplete: value reference 2 (k) is a fixed "
        "parameter: it can be set only before fmi2ExitInitializationMode"
    )
    assert s.do_step(0.0, 0.1) is False  # every step refused from now on
    assert "fmi2DoStep refused in state error: the instance failed earlier" in _errors(s)[-1]
    assert s.get_real([0, 1, 2]) == [0.0, 0.0, 1.0]  # reading stays allowed, for diagnosis


def test_set_is_all_or_nothing_and_outputs_are_never_settable():
    s = _Exploding(instance_name="probe")
    s.set_real([0, 1], [3.0, 4.0])  # x is an input, y an output
    assert (s.x, s.y) == (0.0, 0.0)
    assert "value reference 1 (y) is an output" in _errors(s)[-1]


def test_get_before_initialization_and_unknown_references_are_refused():
    s = _Exploding(instance_name="probe")
    assert s.get_real([0]) == [0.0]  # the value, but refused: not before initializationMode
    assert "fmi2GetReal refused in state instantiated" in _errors(s)[-1]
    s = _slave()
    values = s.get_real([0, 99, 3])  # 3 is the Integer n
    assert values[0] == 0.0 and math.isnan(values[1]) and math.isnan(values[2])
    assert "value reference 99 is not a variable of this FMU" in _errors(s)[-1]
    assert s.get_integer([1]) == [0] and "(y) is a Real, not an Integer" in _errors(s)[-1]


def test_calls_out_of_order_are_refused():
    s = _Exploding(instance_name="probe")
    s.enter_initialization_mode()  # setupExperiment first
    assert "fmi2SetupExperiment was not called" in _errors(s)[-1] and s._state == ERROR
    s = _slave()
    s.setup_experiment(5.0, 7.0, None)  # after initialization
    assert s._start_time == 0.0 and s._stop_time == 1.0 and s._state == ERROR
    s = _slave()
    s.terminate()
    assert s._state == TERMINATED
    s.set_real([], [])  # nothing is settable after terminate, not even nothing
    assert "fmi2SetReal refused in state terminated" in _errors(s)[-1] and s._state == ERROR
    s = _slave()
    s.terminate()
    assert s.do_step(0.0, 0.1) is False and "was terminated" in _errors(s)[-1]
    s = _Exploding(instance_name="probe")
    s.setup_experiment(1.0, 0.5, None)  # stop before start
    assert "stopTime = 0.5 s is not a finite number >= startTime" in _errors(s)[-1]


def test_rejected_step_changes_nothing_and_may_be_retried():
    s = _slave()
    assert s.do_step(0.0, -0.1) is False and s._state == STEP_COMPLETE
    assert "fmi2DoStep at t = 0.0 s rejected" in _errors(s)[-1]
    s.x = 1.0
    assert s.do_step(0.0, 0.1) is True and s.y == 2.0


def test_state_restores_the_fmi_state_and_leaves_the_error_state():
    s = _slave()
    saved = s._fmu_state_from_bytes(s._fmu_state_to_bytes(s._get_fmu_state()))
    s.set_real([1], [9.0])  # illegal: error state
    s._set_fmu_state(saved)
    assert s._state == STEP_COMPLETE and s._failed is None
    s.x = 1.0
    assert s.do_step(0.0, 0.1) is True and s.y == 2.0
    fresh = _Exploding(instance_name="other")  # restored into an instance never initialized
    fresh._set_fmu_state(saved)
    assert fresh._state == STEP_COMPLETE and fresh.do_step(0.0, 0.1) is True


def test_foreign_or_corrupt_states_are_refused():
    s = _slave()
    foreign = {**s._get_fmu_state(), "model": "SomeOtherModel"}
    s._set_fmu_state(foreign)
    assert "belongs to 'SomeOtherModel'" in _errors(s)[-1] and s._state == ERROR
    s = _slave()
    s._set_fmu_state(s._fmu_state_from_bytes(b"\xff not json"))
    assert "the serialized FMU state is not readable" in _errors(s)[-1]
    assert s._state == ERROR
    assert math.isnan(json.loads(s._fmu_state_to_bytes({"x": math.nan}))["x"])  # NaN survives
