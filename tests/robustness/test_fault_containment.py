"""Fault containment (issue 10): every fault an FMU can throw at the master is contained.

Each fault of faults.CATALOGUE (bad statuses, NaN/inf, hangs, crashes, memory blow-up, Python
exceptions, printf/#-text in log messages) is injected by the controller FMU of a scenario
whose plant is the project's CamtPlant.fmu, and run through the real paths: in this process
(isolated, and for the faults that cannot take a process down also in-process) and, for a
sample, through `camt run`. A trial passes when the caller survives, the error is typed and
names FMU, call and time, the partial results are on disk, the FMU saw no call after
fmi2Fatal, and no process or temporary file of the run is left (faults.py explains each).
`tests/robustness/fault_table.py` runs the whole catalogue in every mode and writes the table.
"""

from __future__ import annotations

import json
import os
import subprocess
import uuid

import pytest
from faults import (
    BY_ID,
    CATALOGUE,
    NO_FAULT,
    STOP,
    TAG,
    build_fmus,
    known_processes,
    leftover_processes,
    normal_run,
    run_trial,
    score_calls,
    score_error_object,
    score_files,
    score_leftovers,
)

pytestmark = pytest.mark.integration

#: make test runs the fast profile (~40 s): every fault in-process that cannot take the process
#: down, isolated every severe fault and one of each other kind, through `camt run` a crash and
#: a log fault. CAMT_FAULT_PROFILE=full runs the whole catalogue in every mode (~3 min), as
#: fault_table.py does.
FULL = os.environ.get("CAMT_FAULT_PROFILE", "fast") == "full"
FAST_ISOLATED = {f.id for f in CATALOGUE if f.severe} | {
    "DoStep-Warning", "DoStep-Fatal", "DoStep-Error-512MB", "Instantiate-NULL", "raise-do_step",
    "log-long-fatal",
}  # fmt: skip
FAST_CLI = {"DoStep-segfault"}
FAST_CLI_NO_ISOLATE = {"log-printf"}


def _chosen(mode: str, fast: set[str]) -> list:
    return [f for f in CATALOGUE if mode in f.modes() and (FULL or f.id in fast)]


def _cases(faults) -> list:
    return [pytest.param(f, id=f.id) for f in faults]


@pytest.fixture(scope="session")
def fault_fmus(tmp_path_factory):
    return build_fmus(tmp_path_factory.mktemp("fault_fmus"))


def test_the_fault_fmus_fit_the_controller_contract(fault_fmus):
    from camt.orchestration.interop.conformance import check_fmu

    report = check_fmu(fault_fmus.fault, "controller")
    assert report.ok and not report.findings, report.text()  # not even a warning
    report = check_fmu(fault_fmus.raising, "controller")
    assert report.ok, report.text()


def test_without_a_fault_the_fault_fmu_runs_to_the_end(fault_fmus, tmp_path):
    outcome = normal_run(fault_fmus, tmp_path, isolated=False)
    assert outcome.exit_code == 0, outcome.result.error
    assert score_files(
        NO_FAULT, tmp_path / "out", isolated=False, reference=fault_fmus.reference
    ).ok
    assert abs(outcome.result.trace[-1, 0] - STOP) < 1e-9


def test_the_fault_fmu_records_calls_after_fatal(fault_fmus, tmp_path, monkeypatch):
    """The recorder behind "no call after Fatal" sees a host that keeps calling."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    calls = tmp_path / "calls.txt"
    monkeypatch.setenv("CAMT_FAULT", "kind=status,status=Fatal,call=fmi2DoStep,time=0")
    monkeypatch.setenv("CAMT_FAULT_CALLS", str(calls))
    md = read_model_description(str(fault_fmus.fault))
    unzipped = extract(str(fault_fmus.fault), unzipdir=str(tmp_path / "fmu"))
    fmu = FMU2Slave(
        guid=md.guid,
        unzipDirectory=unzipped,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="probe",
    )
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    raw = fmu._functions  # the C entry points: no status check in between
    statuses = [raw["fmi2DoStep"](fmu.component, 0.0, 1e-4, 1) for _ in range(2)]
    statuses.append(raw["fmi2Terminate"](fmu.component))
    assert statuses == [4, 4, 4]
    assert calls.read_text().splitlines() == [
        "fmi2DoStep after fmi2Fatal",
        "fmi2Terminate after fmi2Fatal",
    ]
    assert not score_calls(BY_ID["DoStep-Fatal"], calls).ok


def test_the_scoring_catches_what_is_not_contained(tmp_path):
    """Each criterion fails on the wrong answer (the harness cannot pass by construction)."""
    from camt.orchestration.cosim.slaves import SlaveError

    fault = BY_ID["DoStep-Fatal"]
    right = SlaveError("controller", "doStep", 0.02, "Fatal", "status 4")
    assert score_error_object(fault, right).ok
    for wrong in (
        SlaveError("plant", "doStep", 0.02, "Fatal", "status 4"),  # blames the other FMU
        SlaveError("controller", "getReal", 0.02, "Fatal", "status 4"),  # another call
        SlaveError("controller", "doStep", float("nan"), "Fatal", "status 4"),  # no time
        RuntimeError("controller: doStep at t = 0.02 s"),  # untyped
        None,  # nothing reported
    ):
        assert score_error_object(fault, wrong).ok is False, wrong
    assert score_error_object(BY_ID["DoStep-Warning"], right).ok is False  # benign must complete
    assert score_files(fault, tmp_path, isolated=False).ok is False  # nothing on disk
    (tmp_path / "traces.csv").write_text("time,x\n0,1\n0.0001,1\n")
    (tmp_path / "metrics.json").write_text("{}")
    (tmp_path / "run.json").write_text(json.dumps({"error": "x"}))
    assert "before the fault" in score_files(fault, tmp_path, isolated=False).detail
    reference = tmp_path / "reference.csv"
    reference.write_text("time,x\n0,1\n0.0001,2\n")
    assert (
        "differ from the fault-free run's from t = 0.0001"
        in score_files(fault, tmp_path, isolated=False, reference=reference).detail
    )
    assert score_leftovers(["pid 1"], []).ok is False
    assert score_leftovers([], ["tmpabc"]).ok is False


def test_the_leftover_detector_sees_a_stray_process_and_a_temporary_file(tmp_path):
    """A process a trial leaves behind (tagged, here a child of this process) is found."""
    tag = uuid.uuid4().hex
    before = known_processes()
    stray = subprocess.Popen(["sleep", "30"], env={**os.environ, TAG: tag})
    try:
        found = leftover_processes(tag, before, grace_s=0.2)
        assert any(f"pid {stray.pid} " in p for p in found), found
    finally:
        stray.kill()
        stray.wait()
    assert leftover_processes(tag, before, grace_s=0.2) == []


@pytest.mark.parametrize("fault", _cases(_chosen("inprocess", set(BY_ID))))
def test_in_process(fault, fault_fmus, tmp_path):
    trial = run_trial(fault, "inprocess", fault_fmus, tmp_path)
    assert trial.contained, trial.explain()


@pytest.mark.parametrize("fault", _cases(_chosen("isolated", FAST_ISOLATED)))
def test_isolated(fault, fault_fmus, tmp_path):
    trial = run_trial(fault, "isolated", fault_fmus, tmp_path)
    assert trial.contained, trial.explain()


@pytest.mark.parametrize("fault", _cases(_chosen("cli", FAST_CLI)))
def test_camt_run(fault, fault_fmus, tmp_path):
    trial = run_trial(fault, "cli", fault_fmus, tmp_path)
    assert trial.contained, trial.explain()


@pytest.mark.parametrize("fault", _cases(_chosen("cli-no-isolate", FAST_CLI_NO_ISOLATE)))
def test_camt_run_no_isolate(fault, fault_fmus, tmp_path):
    trial = run_trial(fault, "cli-no-isolate", fault_fmus, tmp_path)
    assert trial.contained, trial.explain()


def test_after_the_faults_this_process_still_runs_scenarios(fault_fmus, tmp_path):
    """Last in this file: the faults above ran in this process; it is still a working host."""
    for isolated in (False, True):
        work = tmp_path / ("isolated" if isolated else "inprocess")
        outcome = normal_run(fault_fmus, work, isolated=isolated)
        assert outcome.exit_code == 0, outcome.result.error
        assert score_files(NO_FAULT, work / "out", isolated, fault_fmus.reference).ok
