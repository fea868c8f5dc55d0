"""FMI call-sequence properties (issue 10, item 3): hypothesis draws random legal and illegal
sequences of FMI calls against CamtPlant.fmu and ShiftController.fmu through fmpy; a
reference model of the FMI 2.0 co-simulation state machine (fmi_sequences_model.py, written
from the standard and the modelDescription, not from the FMUs' code) predicts every outcome
and fmi_sequences_cases.py checks it (status, log, values; see there).

How pythonfmu 0.7.0 routes the calls (its C++ wrapper, read and probed through fmpy): every
fmi2 function except those listed as out of scope below calls one Python method of the
slave, with no state or argument check of its own. A Python method can end in only three
ways: return (fmi2OK), return False from do_step (fmi2Discard), or raise (fmi2Fatal — and
the wrapper then releases the instance's Python objects without forgetting them: a later
call on the instance, fmi2FreeInstance included, works on freed memory). **There is no way to
return fmi2Error from Python**, and raising is not acceptable. Before this work an
out-of-order call mostly succeeded silently (setupExperiment or a fixed parameter after
initialization, doStep after terminate, exitInitializationMode without enter) and a get of
an unknown or wrong-type value reference was fmi2Fatal.

The rules the FMUs now enforce (fmus/slave_support.py), for the states a pythonfmu slave can
be in (doStep never returns Pending or a partial step: no stepInProgress, no stepFailed):

=========================== =========================================================
call                        legal in
=========================== =========================================================
setupExperiment             instantiated; startTime finite, stopTime finite and >=
                            startTime, tolerance finite and > 0 (each when given)
enterInitializationMode     instantiated, after setupExperiment
exitInitializationMode      initializationMode (the component is built: a failure to
                            build it from the values set is an Error, error state)
doStep(t, h)                stepComplete; h finite and > 0, t the last communication
                            point, t + h not past stopTime, inputs accepted — else the
                            step is *rejected*: Discard, nothing computed, still
                            stepComplete, the master may retry
terminate                   stepComplete
get{Real,Integer,...}       initializationMode, stepComplete, terminated, error; every
                            value reference a variable of that type
set{Real,Integer,...}       instantiated, initializationMode: inputs and parameters;
                            stepComplete: inputs and tunable parameters only (outputs
                            never; a fixed parameter only before exitInitialization)
get/set/serialize/          every state; setFMUstate only with a state of this FMU (not
deSerializeFMUstate         another FMU's, not a corrupt blob); it restores the FMI state
                            the state was saved in — the way out of the error state that
                            the standard names, next to reset
=========================== =========================================================

An illegal call is *refused*: no effect (a set is all or nothing), an Error message naming
the fmi2 function, the state and the reason, and the instance goes to the error state as
after fmi2Error. Its status is fmi2OK — fmi2Discard for doStep — since Python has no Error
to give; in the error state every doStep is refused with Discard, so a master that does not
read the log stops at its next step. That decision is what the tests check: never Fatal,
never a crash, never a silent success (always the Error message and the error state).

Out of scope — answered in C by pythonfmu, the Python slave never sees them, so they cannot
be checked or enforced from Python:

* fmi2Instantiate's checks (GUID, fmuType, resource location), fmi2FreeInstance;
* fmi2FreeFMUstate: a decref in C; a state freed twice, or passed to fmi2SetFMUstate or
  fmi2SerializeFMUstate after it was freed, is a use-after-free in C (never drawn here);
* fmi2Reset: always answered by a new Python instance, in any state (it is legal in every
  state the slave can be in, so nothing is lost; after Fatal it would double-free);
* fmi2SetDebugLogging, fmi2CancelStep, fmi2GetStatus and fmi2Get{Integer,Boolean,String}
  Status (constant answers), fmi2GetRealStatus's state rule (its value, lastSuccessfulTime,
  is checked after every doStep), and the directional-derivative functions (Error,
  "not supported", which is right for an FMU that does not provide them);
* argument encoding in C: value references above 2^31 - 1 reach Python as negative numbers
  (still refused, but named negative), and a fmi2SetString value that is not UTF-8 leaves a
  NULL in the list Python receives (our FMUs have no String variable; fmpy always encodes).

Why a child process: the property tests load pythonfmu binaries, which put the FMUs'
resources/ first on sys.path, share the interpreter with the host and were seen to corrupt
the heap at teardown; a crash — the very thing these tests look for — would also kill
pytest and every other result of `make test`. So the hypothesis tests run in a fresh
`pytest tests/robustness/fmi_sequences_cases.py` with the same hypothesis profile; this test
reports its failures (with hypothesis's falsifying sequence) and a crash as a signal. In the
child the FMUs are extracted once per file and registered with orchestration.slaves, so
orchestration/pytest_exit.py ends it with pytest's status. BLAS runs single-threaded there:
the plant's small matrix exponentials only slow down under thread contention.

    make test    # profile "fast": 60 sequences per FMU, derandomized (same cases every run)

and the long profile (5000 sequences per FMU, random), with `make fuzz` or

    CAMT_HYPOTHESIS_PROFILE=long .venv/bin/python -m pytest <this file>

Both print the numbers of sequences, calls and outcomes per FMU.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import settings

pytestmark = pytest.mark.integration

REPO = Path(__file__).resolve().parents[2]
CASES = Path(__file__).with_name("fmi_sequences_cases.py")
MODELS = ("CamtPlant", "ShiftController")
#: outcomes each FMU's run must have produced: the test exercised both legal and illegal calls
REQUIRED = ("outcome ok", "outcome refused", "outcome rejected", "steps accepted",
            "states restored", "resets")  # fmt: skip


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory) -> Path:
    from orchestration.runner import build_fmus

    out = tmp_path_factory.mktemp("fmus")
    build_fmus(out)  # in a child process: no FMU module is imported into this one
    return out


def test_model_uses_the_fmus_time_tolerance():
    from fmi_sequences_model import TIME_TOLERANCE

    from fmus.slave_support import TIME_TOLERANCE as FMU_TOLERANCE

    assert TIME_TOLERANCE == FMU_TOLERANCE


def _report(request, line: str) -> None:
    """A line on the terminal, as the other robustness modules print their case counts."""
    reporter = request.config.pluginmanager.get_plugin("terminalreporter")
    capture = request.config.pluginmanager.get_plugin("capturemanager")
    if reporter is not None and capture is not None:
        with capture.global_and_fixture_disabled():
            reporter.write_line(line)


def test_call_sequences_hold_for_both_fmus(fmu_dir, tmp_path, request):
    stats_file = tmp_path / "stats.json"
    env = {**os.environ, "CAMT_FMI_SEQ_FMU_DIR": str(fmu_dir),
           "CAMT_FMI_SEQ_STATS": str(stats_file)}  # fmt: skip
    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env.setdefault(name, "1")
    long = os.environ.get("CAMT_HYPOTHESIS_PROFILE") == "long"
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", str(CASES), "-q", "-x", "-p", "no:cacheprovider"],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=None if long else 900,
    )
    how = f"signal {-proc.returncode}" if proc.returncode < 0 else f"exit code {proc.returncode}"
    assert proc.returncode == 0, (
        f"the call-sequence tests failed ({how}):\n{proc.stdout[-12000:]}\n{proc.stderr[-4000:]}"
    )
    stats = json.loads(stats_file.read_text())
    for model in MODELS:
        s = stats[model]
        _report(request, (
            f"\n{CASES.name} on {model}: {s['sequences']} sequences, {s['FMI calls']} FMI "
            f"calls, every one as predicted ({s['calls checked']} checked: "
            f"{s.get('outcome ok', 0)} legal, {s.get('outcome refused', 0)} refused, "
            f"{s.get('outcome rejected', 0)} rejected steps, {s.get('outcome failed', 0)} "
            f"failed initializations; {s.get('steps accepted', 0)} steps accepted, "
            f"{s.get('states restored', 0)} states restored, {s.get('resets', 0)} resets)"
        ))  # fmt: skip
        assert s["sequences"] >= settings().max_examples, (model, s)
        missing = [k for k in REQUIRED if not s.get(k)]
        assert not missing, (model, missing, s)
