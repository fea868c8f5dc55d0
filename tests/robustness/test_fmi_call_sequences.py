"""FMI call-sequence properties (issue 10, item 3): hypothesis draws random legal and illegal
sequences of FMI calls against CamtPlant.fmu and ShiftController.fmu through fmpy; a
reference model of the FMI 2.0.4 co-simulation state machine (fmi_sequences_model.py,
written from the standard and the modelDescription, not from the FMUs' code) predicts every
outcome and fmi_sequences_cases.py checks it (status, log, values; see there).

Both FMUs are native C FMUs (fmus/native/fmi2_functions.c: the FMI 2.0 functions written
once over the C cores), so every status the standard defines can be returned and is
checked as the model predicts it (the model's docstring gives each rule with the standard's
text behind it):

=========================== =========================================================
call                        legal in
=========================== =========================================================
setupExperiment             instantiated; startTime finite, stopTime finite and >=
                            startTime, tolerance finite and > 0 (each when given)
enterInitializationMode     instantiated, after setupExperiment
exitInitializationMode      initializationMode (the component is built: a failure to
                            build it from the values set is fmi2Error, error state)
doStep(t, h)                stepComplete; h finite and > 0, t the last communication
                            point, t + h not past stopTime, inputs accepted, for the
                            controller the run's h — else the step is *rejected*:
                            fmi2Discard, nothing computed, still stepComplete, the
                            master may retry; fmi2Warning for an accepted controller
                            step with omega_c·h > max_omega_c_h
terminate                   stepComplete
get{Real,Integer,...}       initializationMode, stepComplete, terminated, error; every
                            value reference a variable of that type
set{Real,Integer,...}       instantiated, initializationMode: inputs and parameters;
                            stepComplete: inputs and tunable parameters only (outputs
                            never; a fixed parameter only before exitInitialization)
reset, get/set/free/        every state; deSerializeFMUstate only with a serialized
serialize/deSerialize       state of this FMU (not another FMU's, not a corrupt blob),
FMUstate                    setFMUstate only with a state of this FMU; a state restores
                            the FMI state it was saved in — the way out of the error
                            state the standard names, next to reset
=========================== =========================================================

An illegal call is *refused*: fmi2Error, no effect (a set is all or nothing), a message of
status Error naming the fmi2 function, the state and the reason, and the instance in the
error state (where only get, reset and the FMU-state functions are legal). The tests check
that: never Fatal, never a crash, never a silent success; every message is logged with the
status the call returns.

Not drawn here (checked by tests/fmus): fmi2Instantiate's checks (GUID, fmuType),
fmi2FreeInstance, fmi2SetDebugLogging, fmi2CancelStep, fmi2GetStatus and the other status
inquiries but lastSuccessfulTime (read after every doStep), the derivative functions, NULL
pointers and a state freed twice (fmpy never passes them).

Why a child process: a crash — the very thing these tests look for — would kill pytest and
every other result of `make test`. So the hypothesis tests run in a fresh
`pytest tests/robustness/fmi_sequences_cases.py` with the same hypothesis profile; this test
reports its failures (with hypothesis's falsifying sequence) and a crash as a signal. In the
child the FMUs are extracted once per file through camt.orchestration.cosim.slaves (which removes
the
extractions at exit). BLAS runs single-threaded there.

    make test    # profile "fast": 60 sequences per FMU, derandomized (same cases every run)

and the long profile (5000 sequences per FMU, random), with `make fuzz` or

    CAMT_HYPOTHESIS_PROFILE=long .venv/bin/python -m pytest <this file>

Both print the numbers of sequences, calls and outcomes per FMU.
"""

from __future__ import annotations

import json
import os
import re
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
#: and per FMU: the controller's first step at the project's larger step sizes warns
REQUIRED_FOR = {"ShiftController": ("outcome ok with Warning",)}


@pytest.fixture(scope="module")
def fmu_dir(project_fmu_dir) -> Path:
    return project_fmu_dir  # built once per session (tests/conftest.py)


def _c_constant(name: str) -> float:
    # the FMI 2 and FMI 3 functions share them (fmu_instance.h)
    text = (REPO / "fmus" / "native" / "fmu_instance.h").read_text()
    match = re.search(rf"^#define {name} (\S+)", text, re.MULTILINE)
    assert match, f"no #define {name} in fmus/native/fmu_instance.h"
    return float(match.group(1))


def test_model_uses_the_fmus_time_tolerances():
    """The slack on t and the controller's fixed-h tolerance are the FMUs' own numbers (no
    standard gives them): the model and the C source must agree."""
    from fmi_sequences_cases import _controller_time_ok
    from fmi_sequences_model import TIME_TOLERANCE

    assert _c_constant("TIME_TOLERANCE") == TIME_TOLERANCE
    rtol = _c_constant("STEP_RTOL")
    assert _controller_time_ok(1e-3, 0.0, 1e-3 * (1 + 0.5 * rtol))
    assert not _controller_time_ok(1e-3, 0.0, 1e-3 * (1 + 2 * rtol))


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
            f"{s.get('outcome ok', 0)} legal ({s.get('outcome ok with Warning', 0)} with "
            f"Warning), {s.get('outcome refused', 0)} refused, "
            f"{s.get('outcome rejected', 0)} rejected steps, {s.get('outcome failed', 0)} "
            f"failed initializations; {s.get('steps accepted', 0)} steps accepted, "
            f"{s.get('states restored', 0)} states restored, {s.get('resets', 0)} resets)"
        ))  # fmt: skip
        assert s["sequences"] >= settings().max_examples, (model, s)
        missing = [k for k in (*REQUIRED, *REQUIRED_FOR.get(model, ())) if not s.get(k)]
        assert not missing, (model, missing, s)
