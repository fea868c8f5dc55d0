"""Process isolation (camt.orchestration.safety.isolation): an FMU that segfaults, aborts, hangs or
blows
up its memory becomes a typed error in the parent, with the FMU, the call, the time and the
log tail; the rows before the fault are on disk; no child process or temporary folder is left;
the parent runs the next scenario as if nothing happened.

The misbehaving FMU is the project's own controller adapter with a subclass that faults at a
chosen time (CAMT_ISOLATION_FAULT="kind@time", read at initialization), built once per module
with the project's builder — so up to the fault the run is the normal co-simulation.
"""

from __future__ import annotations

import dataclasses
import json
import os
import tempfile
from pathlib import Path

import numpy as np
import pytest

from camt.orchestration.cli import main
from camt.orchestration.cosim import master
from camt.orchestration.cosim.slaves import SlaveError
from camt.orchestration.running.runner import read_trace, run_scenario
from camt.orchestration.safety.isolation import (
    FmuCrashedError,
    FmuHangError,
    FmuMemoryError,
    Limits,
    run_isolated,
)
from camt.orchestration.scenario.language import load
from camt.orchestration.studies.sweep import run_point

REPO = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.integration

FAULTY = '''

import ctypes as _ctypes
import os as _os
import time as _time


class FaultyController(ShiftController):
    """The project's controller until CAMT_ISOLATION_FAULT="kind@time" strikes in do_step."""

    def _create(self, start_time):
        super()._create(start_time)
        kind, _, at = _os.environ.get("CAMT_ISOLATION_FAULT", "none@0").partition("@")
        self._fault, self._fault_at = kind, float(at)
        self.log(f"fault armed: {kind} at t = {at} s")

    def _step(self, t, h):
        armed = self._fault != "none"
        if armed and t >= self._fault_at - 1e-9:
            if self._fault == "segfault":
                _ctypes.string_at(0)
            elif self._fault == "abort":
                _os.abort()
            elif self._fault == "hang":
                _time.sleep(600)
            elif self._fault == "memory":
                hog = []
                while True:  # until the address-space limit makes it a MemoryError
                    hog.append(bytearray(64 << 20))
        elif armed and t + 2 * h >= self._fault_at - 1e-9:
            self.log(f"t = {t:.4f} s: the fault is next")
        super()._step(t, h)
        if armed and self._fault == "nan" and t >= self._fault_at - 1e-9:
            self.motor_voltage = float("nan")
'''

T_FAULT = 0.03
H = 1.0e-4


@pytest.fixture(scope="module")
def faulty_fmu(tmp_path_factory, controller_variant_fmu) -> Path:
    folder = tmp_path_factory.mktemp("faulty")
    return controller_variant_fmu(folder, "FaultyController", "faulty_controller", FAULTY)


@pytest.fixture
def scenario_file(faulty_fmu, tmp_path) -> Path:
    path = tmp_path / "faulty.yaml"
    path.write_text(
        "name: faulty\n"
        f"controller: {{fmu: {faulty_fmu}, parameters: {{t_D: 0.05}}}}\n"
        "simulation: {step: 1.0e-4, stop_time: 0.05}\n"
        "initial: {gear: 1, vehicle_speed: 10.0}\n"
        "driver: {torque_demand: 150.0, shifts: [{at: 0.02, gear: 2}]}\n"
        "record: {interval: 1.0e-4}\n"
    )
    return path


@pytest.fixture
def clean(tmp_path, monkeypatch):
    """A private temporary folder for the run (checked empty afterwards) and the set of this
    process's children before it (checked unchanged: no orphan, no zombie)."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setenv("TMPDIR", str(tmp))
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    before = _children()
    yield
    assert _children() <= before, "a child process was left behind"
    assert list(tmp.iterdir()) == [], "a temporary folder was left behind"


def _children() -> set[int]:
    me, found = os.getpid(), set()
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == me:
                found.add(int(entry))
    return found


def _fault(monkeypatch, kind: str, at: float = T_FAULT) -> None:
    monkeypatch.setenv("CAMT_ISOLATION_FAULT", f"{kind}@{at}")


def _check_partial(out: Path, error, at: float = T_FAULT) -> dict:
    """traces.csv holds every row before the fault; run.json names the failure."""
    assert error.trace_path == out / "traces.csv"
    trace = read_trace(out / "traces.csv")
    assert trace["time"][-1] == pytest.approx(at, abs=1.5 * H)  # the row before the step
    assert len(trace["time"]) == round(trace["time"][-1] / H) + 1
    assert np.all(np.isfinite(trace["vehicle_speed"]))
    manifest = json.loads((out / "run.json").read_text())
    assert manifest["isolated"] is True and manifest["error"] == str(error)
    assert manifest["failure"]["type"] == type(error).__name__
    assert manifest["steps_done"] == len(trace["time"]) - 1
    assert (out / "metrics.json").is_file()
    return manifest


def test_an_isolated_run_is_bit_identical_to_the_in_process_run(tmp_path, monkeypatch, clean):
    scenario = load(REPO / "scenarios" / "upshift_1_2.yaml")
    scenario = dataclasses.replace(scenario, stop_time=0.3, n_steps=3000)
    a = run_isolated(scenario, tmp_path / "isolated", quiet=True, plot=False)
    # the in-process run keeps its FMU extraction until this process exits: elsewhere
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    b = run_scenario(scenario, tmp_path / "in_process", quiet=True, plot=False)
    assert a.result.error is None and b.result.error is None
    assert a.result.steps_done == b.result.steps_done == 3000
    assert a.result.trace.shape == (3001, len(master.SIGNALS))
    assert np.array_equal(a.result.trace, b.result.trace)  # to the last bit
    for name in ("traces.csv", "metrics.json"):
        assert (tmp_path / "isolated" / name).read_bytes() == (
            tmp_path / "in_process" / name
        ).read_bytes()
    assert a.metrics == b.metrics and a.exit_code == b.exit_code
    manifest = json.loads((tmp_path / "isolated" / "run.json").read_text())
    assert manifest["isolated"] is True and manifest["exit_status"] == "exit code 0"
    assert 0 < manifest["vm_peak_mb"] < Limits().memory_mb  # the default limit leaves room


def test_a_segfault_is_a_typed_error_and_the_cli_says_where(scenario_file, tmp_path, capsys,
                                                            monkeypatch, clean):  # fmt: skip
    """A third-party FMU: `camt run` isolates by default."""
    _fault(monkeypatch, "segfault")
    out = tmp_path / "out"
    assert main(["run", str(scenario_file), "--out", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "FmuCrashedError" in err and "signal 11 (SIGSEGV)" in err
    assert "controller: the isolated co-simulation process died" in err
    assert f"in controller's fmi2DoStep at t = {T_FAULT:g} s" in err
    assert "fault armed: segfault" in err and "the fault is next" in err  # the log tail
    manifest = json.loads((out / "run.json").read_text())
    failure = manifest["failure"]
    assert (failure["fmu"], failure["call"]) == ("controller", "fmi2DoStep")
    assert failure["time"] == pytest.approx(T_FAULT, abs=1e-9)
    assert "step_and_read" in manifest["python_stack"]  # where Python was at the signal
    trace = read_trace(out / "traces.csv")
    assert trace["time"][-1] == pytest.approx(T_FAULT, abs=1.5 * H)


def test_an_abort_keeps_the_rows_before_it_and_the_parent_runs_on(scenario_file, tmp_path,
                                                                  monkeypatch, clean):  # fmt: skip
    scenario = load(scenario_file)
    _fault(monkeypatch, "abort")
    crashed = run_isolated(scenario, tmp_path / "abort", quiet=True, plot=False)
    error = crashed.result.error
    assert isinstance(error, FmuCrashedError) and crashed.exit_code == 1
    assert (error.fmu, error.call) == ("controller", "fmi2DoStep")
    assert error.time == pytest.approx(T_FAULT, abs=1e-9)
    assert error.exit_status == "signal 6 (SIGABRT)"
    assert any("fault armed: abort" in m for m in error.log_tail)
    _check_partial(tmp_path / "abort", error)
    # the parent is usable: the same scenario without the fault runs to the end, and its
    # rows up to the fault are the ones the crashed run kept, to the last bit
    _fault(monkeypatch, "none")
    ok = run_isolated(scenario, tmp_path / "ok", quiet=True, plot=False)
    assert ok.result.error is None and ok.result.steps_done == scenario.n_steps
    n = len(crashed.result.trace)
    assert np.array_equal(ok.result.trace[:n], crashed.result.trace)


def test_a_hung_call_is_killed_by_the_call_watchdog(scenario_file, tmp_path, monkeypatch, clean):
    _fault(monkeypatch, "hang")
    outcome = run_isolated(load(scenario_file), tmp_path / "o", quiet=True, plot=False,
                           limits=Limits(call_s=2.0))  # fmt: skip
    error = outcome.result.error
    assert isinstance(error, FmuHangError) and outcome.exit_code == 1
    assert (error.fmu, error.call) == ("controller", "fmi2DoStep")
    assert error.time == pytest.approx(T_FAULT, abs=1e-9)
    assert "killed by watchdog" in error.exit_status and "call_s = 2" in error.exit_status
    assert "did not return within 2 s" in str(error)
    assert any("the fault is next" in m for m in error.log_tail)
    _check_partial(tmp_path / "o", error)


def test_the_wall_time_limit_kills_the_run(scenario_file, tmp_path, monkeypatch, clean):
    _fault(monkeypatch, "hang", at=0.01)
    outcome = run_isolated(load(scenario_file), tmp_path / "o", quiet=True, plot=False,
                           limits=Limits(wall_s=4.0, call_s=None))  # fmt: skip
    error = outcome.result.error
    assert isinstance(error, FmuHangError)
    assert "wall-time limit of 4 s" in str(error) and "wall_s = 4" in error.exit_status
    assert (error.fmu, error.call) == ("controller", "fmi2DoStep")
    assert error.time == pytest.approx(0.01, abs=1e-9)
    _check_partial(tmp_path / "o", error, at=0.01)


def test_a_memory_blow_up_hits_the_limit(scenario_file, tmp_path, monkeypatch, clean):
    _fault(monkeypatch, "memory")
    outcome = run_isolated(load(scenario_file), tmp_path / "o", quiet=True, plot=False,
                           limits=Limits(memory_mb=640))  # fmt: skip
    error = outcome.result.error
    assert isinstance(error, FmuMemoryError) and outcome.exit_code == 1
    assert (error.fmu, error.call) == ("controller", "fmi2DoStep")
    assert error.time == pytest.approx(T_FAULT, abs=1e-9)
    assert "memory limit of 640 MB exceeded" in str(error)
    assert any("MemoryError" in m for m in error.log_tail)
    manifest = _check_partial(tmp_path / "o", error)
    assert manifest["vm_peak_mb"] > 640 - 128


def test_a_nan_output_is_a_slave_error_naming_the_port(scenario_file, tmp_path, monkeypatch,
                                                       clean):  # fmt: skip
    """Not a crash: the child survives, the SlaveError comes back as it is."""
    _fault(monkeypatch, "nan")
    outcome = run_isolated(load(scenario_file), tmp_path / "o", quiet=True, plot=False)
    error = outcome.result.error
    assert type(error) is SlaveError
    assert (error.name, error.call, error.status) == ("controller", "fmi2DoStep",
                                                      "a non-finite output")  # fmt: skip
    assert error.time == pytest.approx(T_FAULT, abs=1e-9)
    assert "motor_voltage = nan" in str(error)
    manifest = json.loads((tmp_path / "o" / "run.json").read_text())
    assert manifest["exit_status"] == "exit code 0" and manifest["failure"]["fmu"] == "controller"
    trace = read_trace(tmp_path / "o" / "traces.csv")  # the NaN never reached the trace
    assert np.all(np.isfinite(trace["motor_voltage"]))


def test_a_crashing_sweep_point_is_a_failed_row(scenario_file, monkeypatch, clean):
    _fault(monkeypatch, "segfault")
    row = run_point(load(scenario_file), {}, "fmu", 60.0, 0, ("duration",))
    assert row["status"] == "failed"
    assert row["error"].startswith("FmuCrashedError: controller:") and "SIGSEGV" in row["error"]
    _fault(monkeypatch, "hang", at=0.0)
    row = run_point(load(scenario_file), {}, "fmu", 2.0, 0, ("duration",))
    assert row["status"] == "timeout" and "wall-time limit of 2 s" in row["error"]


def test_limits_need_isolation_and_must_be_positive(scenario_file, capsys):
    assert main(["run", str(scenario_file), "--no-isolate", "--timeout", "5"]) == 2
    assert "--timeout: a limit needs an isolated run" in capsys.readouterr().err
    assert main(["run", str(scenario_file), "--call-timeout", "0"]) == 2
    assert "--call-timeout: must be > 0" in capsys.readouterr().err
    with pytest.raises(ValueError, match="memory_mb"):
        Limits(memory_mb=-1)


def test_a_warm_child_runs_sweep_points_in_turn_and_is_replaced_after_a_crash(
    scenario_file, tmp_path, monkeypatch, clean
):
    """Sweep points run in one warm child (the same process, point after point), with the
    results of a fresh child; a point that crashes takes its child down, the next point gets
    a new one and the same results as before; the environment is the parent's at each point
    (the fault is armed after the child started)."""
    from camt.orchestration.safety import isolation

    native = tmp_path / "native.yaml"  # the project's own FMUs: the child is kept
    native.write_text(
        "name: native\ncontroller: {parameters: {t_D: 0.05}}\n"
        "simulation: {step: 1.0e-4, stop_time: 0.8}\n"
        "initial: {gear: 1, vehicle_speed: 10.0}\n"
        "driver: {torque_demand: 150.0, shifts: [{at: 0.02, gear: 2}]}\n"
    )
    base = load(native)
    metrics = ("duration", "peak_jerk")

    def point(scenario=base, **values):
        row = run_point(scenario, values, "fmu", 60.0, 0, metrics)
        row.pop("wall_s")
        return row

    def warm_pid():
        return isolation._WARM.child.proc.pid

    isolation.close_warm_children()
    try:
        first = point()
        pid = warm_pid()
        assert first["status"] == "ok", first
        assert point(**{"controller.t_release": 0.04})["status"] == "ok"
        assert warm_pid() == pid  # the same child ran both
        cold = run_point(base, {}, "fmu", 60.0, 0, metrics, isolation="cold")
        cold.pop("wall_s")
        assert cold == first
        _fault(monkeypatch, "segfault")
        crashed = point(load(scenario_file))
        assert crashed["status"] == "failed" and "SIGSEGV" in crashed["error"]
        monkeypatch.delenv("CAMT_ISOLATION_FAULT")
        again = point()
        assert warm_pid() != pid  # a new child
        assert again == first
    finally:
        isolation.close_warm_children()


@pytest.mark.parametrize(
    ("kind", "limits", "expected"),
    [
        ("abort", Limits(), FmuCrashedError),
        ("hang", Limits(call_s=2.0), FmuHangError),
        ("memory", Limits(memory_mb=640), FmuMemoryError),
        ("nan", Limits(), SlaveError),
    ],
)
def test_each_fault_is_contained_in_a_warm_child(scenario_file, monkeypatch, clean, kind,
                                                 limits, expected):  # fmt: skip
    """The faults of the suite above, in a warm child (what a sweep point runs in): the same
    typed error, naming the FMU, the call and the time, with the rows before the fault; the
    child is replaced (a SlaveError it survived included), nothing is left behind."""
    from camt.orchestration.safety import isolation
    from camt.orchestration.safety.isolation import simulate_isolated

    _fault(monkeypatch, kind)
    result = simulate_isolated(load(scenario_file), limits=limits)
    error = result.error
    assert type(error) is expected, error
    fmu = error.fmu if isinstance(error, isolation.IsolatedRunError) else error.name
    call = error.call if isinstance(error, isolation.IsolatedRunError) else "fmi2DoStep"
    assert (fmu, call) == ("controller", "fmi2DoStep") and error.time == pytest.approx(T_FAULT)
    assert result.trace[-1, 0] == pytest.approx(T_FAULT, abs=1.5 * H)
    assert getattr(isolation._WARM, "child", None) is None  # retired


def test_a_warm_childs_rows_are_reset_between_points(scenario_file, faulty_fmu, tmp_path,
                                                    monkeypatch, clean):  # fmt: skip
    """A sweep point's figures are computed in the warm child, which resets its rows after
    reporting the point done (the parent reads none of them); a crash in the same child at
    the next point then shows that point's rows only, none of the point before."""
    from camt.orchestration.safety import isolation

    native = tmp_path / "native.yaml"  # the faulty run with the project's controller FMU
    native.write_text(scenario_file.read_text().replace(f"fmu: {faulty_fmu}, ", ""))
    assert "fmu:" not in native.read_text()
    isolation.close_warm_children()
    try:
        row = run_point(load(native), {}, "fmu", 60.0, 0, ("t_start",))
        assert row["status"] == "ok", row
        child = isolation._WARM.child
        assert child.trace_clean  # the child reset the rows it did not send
        _fault(monkeypatch, "segfault")
        result = isolation.simulate_isolated(load(scenario_file))
        assert isinstance(result.error, FmuCrashedError)
        assert child.points == 2  # the crash was in the same child
        assert result.trace[-1, 0] == pytest.approx(T_FAULT, abs=1.5 * H)
        assert len(result.trace) == round(result.trace[-1, 0] / H) + 1
    finally:
        isolation.close_warm_children()
