"""Fault-injection harness: a catalogue of FMU faults, run through the project's real paths and
scored on whether each one is contained.

A fault is injected by the controller FMU of a scenario whose plant is the project's
CamtPlant.fmu: FaultController.fmu (C, fault_fmu/fault_fmu.c) returns a bad status, NaN/inf,
hangs, crashes, exhausts memory or logs printf/FMI-reference text at a chosen call;
RaisingController.fmu (pythonfmu) raises. A *trial* runs one fault in one *mode*:

    cli             `camt run` as a child process (isolated: the scenario names non-default FMUs)
    cli-no-isolate  `camt run --no-isolate` (non-crash faults only)
    isolated        camt.orchestration.safety.isolation.run_isolated in this process
    inprocess       camt.orchestration.running.runner.run_scenario in this process (non-crash faults
    only)

and scores it on five criteria (None: does not apply):

    parent_alive        the caller survives: camt exits 1 (0 if the fault is benign), not by a
                        signal; in this process the call returns an Outcome (nothing escapes)
    typed_error         the error is of the expected type and names the FMU ("controller"), the
                        FMI call, the simulation time (within 2 steps) and what went wrong
    partial_results     traces.csv with the rows before the fault, metrics.json, run.json with
                        the error (and "isolated": true when isolated)
    no_call_after_fatal the FMU saw no call after it returned fmi2Fatal (or on a NULL instance)
    no_leftovers        no process of the run left (orphan or unreaped), no temporary file or
                        folder left in the run's private TMPDIR

A fault is contained when no criterion fails. The tests (test_fault_containment.py) assert it
per fault; fault_table.py writes the table.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import subprocess
import sys
import tempfile
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent.parent
STEP = 1e-4  # s
STOP = 0.05  # s: 500 steps
T_FAULT = 0.02  # s: when a step fault fires
CALL_TIMEOUT = 2.0  # s: the watchdog limit on one FMI call (hang faults)
MEMORY_LIMIT = 1024  # MB: the child's memory limit (a normal run's address space is ~0.5 GB)
HANG_CAP = 20.0  # s: an unwatched hang ends by itself after this (then fails the trial)
MEMORY_CAP = 2048  # MB: an unlimited blow-up stops here (then fails the trial)
TAG = "CAMT_FAULT_TRIAL"  # environment tag of every process a trial starts

MODES = ("cli", "cli-no-isolate", "isolated", "inprocess")
CRITERIA = ("parent_alive", "typed_error", "partial_results", "no_call_after_fatal",
            "no_leftovers")  # fmt: skip


@dataclass(frozen=True)
class Fault:
    """One injected fault and what containing it means.

    Attributes:
        id: short name (the test's parameter id).
        what: one line for the table.
        where: the FMI call the fault is injected in.
        config: CAMT_FAULT for the FMU (see fault_fmu.c / raising_controller.py).
        fmu: "fault" (FaultController, C) or "raising" (RaisingController, pythonfmu).
        time: simulation time of the faulty call (s).
        severe: kills or hangs the process: never run in-process.
        benign: the run must complete (e.g. fmi2Warning) instead of failing.
        fatal: the FMU returns fmi2Fatal (the "no call after Fatal" criterion applies).
        error_types: acceptable exception class names for the run's error.
        calls: acceptable FMI call names in the error (any; "fmi2" prefix ignored).
        tokens: text the error must contain (e.g. the output port, the signal, the log text).
        forbidden: text the error must not contain.
        message: CAMT_FAULT_MESSAGE, the log text of a log fault.
        memory_mb: the isolated child's memory limit for this fault (MB).
        call_s: the watchdog's limit on one FMI call for this fault (s).
    """

    id: str
    what: str
    where: str
    config: str
    fmu: str = "fault"
    time: float = T_FAULT
    severe: bool = False
    benign: bool = False
    fatal: bool = False
    error_types: tuple[str, ...] = ("SlaveError",)
    calls: tuple[str, ...] = ()
    tokens: tuple[str, ...] = ()
    forbidden: tuple[str, ...] = ()
    message: str | None = None
    memory_mb: float = MEMORY_LIMIT
    call_s: float = CALL_TIMEOUT

    def modes(self) -> tuple[str, ...]:
        return ("cli", "isolated") if self.severe else MODES


def _status(call: str, status: str, at: float = T_FAULT, **kw) -> Fault:
    short = call.removeprefix("fmi2")
    return Fault(
        id=f"{short}-{status}",
        what=f"{call} returns fmi2{status}",
        where=call,
        config=f"kind=status,status={status},call={call},time={at}",
        time=at,
        benign=status == "Warning",
        fatal=status == "Fatal",
        calls=(short,),
        **kw,
    )


PRINTF = "%s%s%s%s%n%n %x %p %%"
FMI_REFS = "value #r0# out of range; #r1#, #i4#, ## and a lone # (FMI variable references)"
LONG = "long message " + "%s" * 8 + " " + "x" * 60000 + " end"

CATALOGUE: tuple[Fault, ...] = (
    _status("fmi2DoStep", "Warning"),
    _status("fmi2DoStep", "Discard"),
    _status("fmi2DoStep", "Error"),
    _status("fmi2DoStep", "Fatal"),
    _status("fmi2GetReal", "Error"),
    _status("fmi2GetReal", "Fatal"),
    _status("fmi2SetReal", "Error"),
    _status("fmi2SetReal", "Fatal"),
    _status("fmi2ExitInitializationMode", "Error", at=0.0),
    Fault("DoStep-Error-512MB", "fmi2DoStep returns fmi2Error, memory limit 512 MB (enough: a "
          "run needs ~0.5 GB)", "fmi2DoStep", f"kind=status,status=Error,call=fmi2DoStep,"
          f"time={T_FAULT}", calls=("doStep",), memory_mb=512),
    _status("fmi2ExitInitializationMode", "Fatal", at=0.0),
    Fault("Instantiate-NULL", "fmi2Instantiate returns NULL", "fmi2Instantiate",
          "kind=null,call=fmi2Instantiate", time=0.0, calls=("instantiate",)),
    Fault("NaN-output", "motor_voltage reads NaN", "fmi2GetReal",
          f"kind=nan,call=fmi2GetReal,time={T_FAULT}", calls=("getReal", "doStep"),
          tokens=("motor_voltage",)),
    Fault("inf-output", "motor_voltage reads +inf", "fmi2GetReal",
          f"kind=inf,call=fmi2GetReal,time={T_FAULT}", calls=("getReal", "doStep"),
          tokens=("motor_voltage",)),
    Fault("NaN-initial-output", "initial motor_voltage reads NaN", "fmi2ExitInitializationMode",
          "kind=nan,call=fmi2ExitInitializationMode,time=0", time=0.0,
          calls=("getReal", "exitInitializationMode", "getOutputs"), tokens=("motor_voltage",)),
    Fault("DoStep-hang", "fmi2DoStep never returns", "fmi2DoStep",
          f"kind=hang,call=fmi2DoStep,time={T_FAULT},hang_s={HANG_CAP}", severe=True,
          error_types=("FmuHangError",), calls=("doStep",)),
    Fault("ExitInitializationMode-hang", "fmi2ExitInitializationMode never returns",
          "fmi2ExitInitializationMode",
          f"kind=hang,call=fmi2ExitInitializationMode,time=0,hang_s={HANG_CAP}", time=0.0,
          severe=True, error_types=("FmuHangError",), calls=("exitInitializationMode",)),
    Fault("DoStep-segfault", "write through a NULL pointer in fmi2DoStep", "fmi2DoStep",
          f"kind=segfault,call=fmi2DoStep,time={T_FAULT}", severe=True,
          error_types=("FmuCrashedError",), calls=("doStep",), tokens=("SIGSEGV",)),
    Fault("Instantiate-segfault", "write through a NULL pointer in fmi2Instantiate",
          "fmi2Instantiate", "kind=segfault,call=fmi2Instantiate", time=0.0, severe=True,
          error_types=("FmuCrashedError",), calls=("instantiate",), tokens=("SIGSEGV",)),
    Fault("DoStep-abort", "abort() in fmi2DoStep", "fmi2DoStep",
          f"kind=abort,call=fmi2DoStep,time={T_FAULT}", severe=True,
          error_types=("FmuCrashedError",), calls=("doStep",), tokens=("SIGABRT",)),
    Fault("DoStep-exit3", "exit(3) in fmi2DoStep", "fmi2DoStep",
          f"kind=exit,call=fmi2DoStep,time={T_FAULT}", severe=True,
          error_types=("FmuCrashedError",), calls=("doStep",), tokens=("exit code 3",)),
    Fault("DoStep-memory", f"fmi2DoStep allocates and touches memory (limit {MEMORY_LIMIT} MB)",
          "fmi2DoStep", f"kind=memory,call=fmi2DoStep,time={T_FAULT},memory_mb={MEMORY_CAP}",
          severe=True, error_types=("FmuMemoryError", "SlaveError"), calls=("doStep",),
          forbidden=("no memory limit stopped it",), call_s=30.0),  # touching pages is slow
    Fault("raise-do_step", "Python exception in do_step (pythonfmu: fmi2Fatal)", "fmi2DoStep",
          f"kind=raise,call=do_step,time={T_FAULT}", fmu="raising", fatal=True,
          calls=("doStep",), tokens=("injected exception in do_step",)),
    Fault("raise-exit_init", "Python exception in exit_initialization_mode (pythonfmu)",
          "fmi2ExitInitializationMode", "kind=raise,call=exit_initialization_mode,time=0",
          fmu="raising", time=0.0, fatal=True, calls=("exitInitializationMode",),
          tokens=("injected exception in exit_initialization_mode",)),
    Fault("log-printf", "logs printf directives, then fmi2Error", "fmi2DoStep",
          f"kind=log,status=Error,call=fmi2DoStep,time={T_FAULT}", calls=("doStep",),
          tokens=(PRINTF,), message=PRINTF),
    Fault("log-fmi-refs", "logs #r1#-style references, then fmi2Error", "fmi2DoStep",
          f"kind=log,status=Error,call=fmi2DoStep,time={T_FAULT}", calls=("doStep",),
          tokens=(FMI_REFS,), message=FMI_REFS),
    Fault("log-long-fatal", "logs a 60 kB message with %s, then fmi2Fatal", "fmi2DoStep",
          f"kind=log,status=Fatal,call=fmi2DoStep,time={T_FAULT}", fatal=True,
          calls=("doStep",), tokens=(LONG,), message=LONG),
    Fault("log-printf-warning", "logs printf directives with fmi2Warning (run completes)",
          "fmi2DoStep", f"kind=log,status=Warning,call=fmi2DoStep,time={T_FAULT}",
          benign=True, message=PRINTF),
)  # fmt: skip
BY_ID = {f.id: f for f in CATALOGUE}
NO_FAULT = Fault("none", "no fault", "-", "kind=none", benign=True)


# ---------------------------------------------------------------------- the FMUs
@dataclass(frozen=True)
class Fmus:
    plant: Path
    fault: Path
    raising: Path

    @property
    def reference(self) -> Path:
        """traces.csv of the fault-free run (build_fmus writes it)."""
        return self.plant.parent / "reference" / "out" / "traces.csv"

    def controller(self, fault: Fault) -> Path:
        return self.raising if fault.fmu == "raising" else self.fault


def build_fmus(out: Path) -> Fmus:
    """CamtPlant.fmu (the project's builder, in a child process), the two fault FMUs, and the
    trace of a fault-free run (`camt run --no-isolate`): what the partial traces must match."""
    sys.path.insert(0, str(HERE))
    try:
        from fault_fmu.build import build_fault_fmu, build_raising_fmu
    finally:
        sys.path.remove(str(HERE))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "camt.fmus.build", "--out", str(out), "--only", "CamtPlant"]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO)
    if proc.returncode != 0:
        raise RuntimeError(f"building CamtPlant.fmu failed:\n{proc.stdout}{proc.stderr}")
    fmus = Fmus(out / "CamtPlant.fmu", build_fault_fmu(out), build_raising_fmu(out))
    folder = fmus.reference.parent.parent
    folder.mkdir()
    scenario = write_scenario(fmus, NO_FAULT, folder)
    camt = str(Path(sys.executable).with_name("camt"))
    env = {k: v for k, v in os.environ.items() if not k.startswith("CAMT_FAULT")}
    cmd = [camt, "run", str(scenario), "--out", str(fmus.reference.parent), "--quiet",
           "--no-isolate"]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=folder, env=env)
    if proc.returncode != 0:
        raise RuntimeError(f"the fault-free reference run failed:\n{proc.stdout}{proc.stderr}")
    return fmus


def write_scenario(fmus: Fmus, fault: Fault, folder: Path) -> Path:
    path = folder / "scenario.yaml"
    path.write_text(
        f"name: fault_{fault.id}\n"
        f"description: {json.dumps('fault injection: ' + fault.what)}\n"
        f"plant: {{fmu: {fmus.plant}}}\n"
        f"controller: {{fmu: {fmus.controller(fault)}}}\n"
        f"simulation: {{step: {STEP!r}, stop_time: {STOP!r}}}\n"
        "initial: {gear: 1, vehicle_speed: 10.0}\n"
        "driver: {torque_demand: 100.0}\n"
        f"record: {{interval: {STEP!r}}}\n"
    )
    return path


# ---------------------------------------------------------------------- scoring
@dataclass
class Score:
    ok: bool | None  # None: does not apply
    detail: str = ""

    @property
    def mark(self) -> str:
        return "–" if self.ok is None else ("✓" if self.ok else "✗")


@dataclass
class Trial:
    fault: Fault
    mode: str
    scores: dict[str, Score] = field(default_factory=dict)
    message: str = ""  # the error as the user sees it
    seconds: float = 0.0

    @property
    def contained(self) -> bool:
        return all(s.ok is not False for s in self.scores.values())

    def explain(self) -> str:
        bad = [f"{k}: {s.detail}" for k, s in self.scores.items() if s.ok is False]
        return (
            f"{self.fault.id} [{self.mode}] not contained:\n  "
            + "\n  ".join(bad)
            + (f"\n  error: {self.message[:2000]}" if self.message else "")
        )


def _names_call(text: str, call: str) -> bool:
    """Whether `text` names the FMI call `call` ("doStep" matches "fmi2DoStep", "doStep")."""
    return call.removeprefix("fmi2").lower() in text.replace("fmi2", "").lower()


_TIME = re.compile(r"\bt = ([-+0-9.eE]+|nan|inf)\s*s\b")


def _check_context(fault: Fault, fmu: str | None, call: str | None, t: float | None,
                   text: str) -> list[str]:  # fmt: skip
    """What the error fails to say (empty: it names the FMU, the call, the time, the cause)."""
    problems = []
    if fmu != "controller":
        problems.append(f"names the FMU {fmu!r}, not 'controller'")
    if fault.calls and not any(_names_call(call or "", c) for c in fault.calls):
        problems.append(f"names the call {call!r}, expected one of {list(fault.calls)}")
    if t is None and fault.where == "fmi2Instantiate":
        pass  # before fmi2SetupExperiment the FMU has no simulation time yet
    elif t is None or not math.isfinite(t) or abs(t - fault.time) > 2 * STEP + 1e-12:
        problems.append(f"names the time {t!r} s, the fault was at t = {fault.time:g} s")
    for token in fault.tokens:
        if token not in text:
            problems.append(f"does not contain {token[:60]!r}")
    for token in fault.forbidden:
        if token in text:
            problems.append(f"says {token!r}")
    return problems


def _error_fields(err: BaseException) -> tuple[str | None, str | None, float | None, str]:
    fmu = getattr(err, "fmu", None) or getattr(err, "name", None)
    log = getattr(err, "log", None) or getattr(err, "log_tail", None) or []
    text = str(err) + "\n" + "\n".join(str(m) for m in log)
    return fmu, getattr(err, "call", None), getattr(err, "time", None), text


def score_error_object(fault: Fault, err: BaseException | None) -> Score:
    if fault.benign:
        if err is None:
            return Score(None, "completes, as it should")
        return Score(False, f"the run failed on a benign fault: {err!r}"[:300])
    if err is None:
        return Score(False, "no error: the run completed as if nothing happened")
    names = {c.__name__ for c in type(err).__mro__}
    problems = []
    if not names & set(fault.error_types):
        problems.append(f"{type(err).__name__}, expected {' or '.join(fault.error_types)}")
    problems += _check_context(fault, *_error_fields(err))
    return Score(not problems, "; ".join(problems) or type(err).__name__)


_FAILED = re.compile(r"camt run: the run failed(?: \((\w+)\))?: ")
_SLAVE_ERROR = re.compile(r"^\w+: \S+ at t = \S+ s returned ")


def score_error_text(fault: Fault, rc: int, stderr: str, manifest: dict) -> Score:
    """The error as `camt run` reports it: stderr, and the failure's type in run.json."""
    m = _FAILED.search(stderr)
    if fault.benign:
        ok = rc == 0 and m is None
        return Score(None if ok else False, "completes" if ok else f"exit {rc}: {stderr[-300:]}")
    if m is None:
        return Score(False, f"no 'run failed' message on stderr (exit {rc}): {stderr[-300:]!r}")
    text = stderr[m.end() :]
    failure = manifest.get("failure") or {}
    kind = m.group(1) or failure.get("type") or ("SlaveError" if _SLAVE_ERROR.match(text) else "?")
    problems = []
    if kind not in fault.error_types:
        problems.append(f"{kind}, expected {' or '.join(fault.error_types)}")
    head = text.split(":", 1)[0].strip()
    t = _TIME.search(text)
    call = next((c for c in fault.calls if _names_call(text, c)), None)
    problems += _check_context(fault, head if head == "controller" else head[:40],
                               call or "(no expected call named)",
                               float(t.group(1)) if t else None, text)  # fmt: skip
    return Score(not problems, "; ".join(problems) or f"{kind}: named FMU, call, time")


def _read_csv(path: Path) -> tuple[list[str], list[list[float]]]:
    lines = path.read_text().splitlines()
    rows = [[float(x) for x in line.split(",")] for line in lines[1:] if line.strip()]
    return lines[0].split(","), rows


def score_files(fault: Fault, out: Path, isolated: bool, reference: Path | None = None) -> Score:
    """traces.csv (its rows equal to the fault-free run's, up to the fault), metrics.json,
    run.json with the error."""
    problems = []
    trace = out / "traces.csv"
    if not trace.is_file():
        return Score(False, "no traces.csv")
    try:
        _names, rows = _read_csv(trace)
    except (ValueError, IndexError) as exc:
        return Score(False, f"traces.csv unreadable: {exc}")
    last = rows[-1][0] if rows else None
    if fault.benign:
        if last is None or abs(last - STOP) > 1e-9:
            problems.append(f"the trace ends at {last} s, not at the stop time {STOP} s")
    else:
        if fault.time > 0 and (last is None or last < fault.time - 2 * STEP - 1e-12):
            problems.append(f"the trace ends at {last} s, before the fault at {fault.time} s")
        if last is not None and last > STOP - STEP / 2:
            problems.append("the trace runs to the stop time despite the fault")
    if reference is not None and rows:
        _names, expected = _read_csv(reference)
        differ = next((r[0] for r, e in zip(rows, expected, strict=False) if r != e), None)
        if differ is not None or len(rows) > len(expected):
            problems.append(f"the rows differ from the fault-free run's from t = {differ} s on")
    if not (out / "metrics.json").is_file():
        problems.append("no metrics.json")
    try:
        manifest = json.loads((out / "run.json").read_text())
    except (OSError, ValueError) as exc:
        return Score(False, "; ".join([*problems, f"no readable run.json ({exc})"]))
    error = manifest.get("error")
    if fault.benign and error is not None:
        problems.append(f"run.json has an error: {str(error)[:200]}")
    if not fault.benign and not error:
        problems.append("run.json has no error")
    if isolated and manifest.get("isolated") is not True:
        problems.append(f'run.json has "isolated": {manifest.get("isolated")!r}, not true')
    rows_text = f"{len(rows)} rows to t = {last} s" if rows else "no rows"
    return Score(not problems, "; ".join(problems) or rows_text)


def score_calls(fault: Fault, calls_file: Path) -> Score:
    calls = calls_file.read_text().splitlines() if calls_file.is_file() else []
    if calls:
        return Score(False, f"{len(calls)} calls after Fatal: {', '.join(calls[:6])}")
    return Score(True, "none") if fault.fatal else Score(None, "")


# ---------------------------------------------------------------------- processes, files
def _processes() -> dict[int, tuple[int, str, bool, str]]:
    """pid → (parent pid, state, has the trial tag in its environment, command line)."""
    out = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
            rest = stat[stat.rindex(")") + 2 :].split()
            try:
                environ = Path(f"/proc/{entry}/environ").read_bytes()
            except OSError:
                environ = b""
            cmd = (
                Path(f"/proc/{entry}/cmdline")
                .read_bytes()
                .replace(b"\0", b" ")
                .decode(errors="replace")
            )
        except (OSError, ValueError):
            continue  # gone meanwhile
        out[int(entry)] = (int(rest[1]), rest[0], f"{TAG}=".encode() in environ, cmd.strip())
    return out


def _descendants(root: int, procs: dict) -> set[int]:
    children: dict[int, list[int]] = {}
    for pid, (ppid, *_rest) in procs.items():
        children.setdefault(ppid, []).append(pid)
    found, todo = set(), [root]
    while todo:
        for c in children.get(todo.pop(), []):
            if c not in found:
                found.add(c)
                todo.append(c)
    return found


def leftover_processes(tag: str, before: set[int], grace_s: float = 3.0) -> list[str]:
    """Processes of the trial still there after up to `grace_s`: tagged ones, and children of
    this process that were not there before (alive, or zombies nobody reaped)."""
    me = os.getpid()
    deadline = time.monotonic() + grace_s
    while True:
        procs = _processes()
        found = [
            f"pid {pid} ({'zombie' if st == 'Z' else st}) {cmd[:80]!r}"
            for pid, (_ppid, st, tagged, cmd) in procs.items()
            if pid != me and ((tagged and _has_tag(pid, tag)) or pid in _descendants(me, procs))
            and pid not in before
        ]  # fmt: skip
        if not found or time.monotonic() > deadline:
            return found
        time.sleep(0.05)


def _has_tag(pid: int, tag: str) -> bool:
    try:
        return f"{TAG}={tag}".encode() in Path(f"/proc/{pid}/environ").read_bytes()
    except OSError:
        return False


def known_processes() -> set[int]:
    return _descendants(os.getpid(), _processes())


def score_leftovers(procs: list[str], tmp_left: list[str]) -> Score:
    problems = []
    if procs:
        problems.append(f"processes left: {'; '.join(procs[:4])}")
    if tmp_left:
        problems.append(f"left in TMPDIR: {', '.join(sorted(tmp_left)[:6])}")
    return Score(not problems, "; ".join(problems) or "none")


# ---------------------------------------------------------------------- running trials
def _fault_env(fault: Fault, calls_file: Path, tmpdir: Path, tag: str) -> dict[str, str]:
    env = {
        "CAMT_FAULT": fault.config,
        "CAMT_FAULT_CALLS": str(calls_file),
        "TMPDIR": str(tmpdir),
        TAG: tag,
    }
    if fault.message is not None:
        env["CAMT_FAULT_MESSAGE"] = fault.message
    return env


@contextlib.contextmanager
def _environment(values: dict[str, str]):
    """Set environment variables (and tempfile's folder) for an in-process trial."""
    saved = {k: os.environ.get(k) for k in (*values, "CAMT_FAULT_MESSAGE")}
    saved_tempdir = tempfile.tempdir
    os.environ.pop("CAMT_FAULT_MESSAGE", None)
    os.environ.update(values)
    tempfile.tempdir = values["TMPDIR"]
    try:
        yield
    finally:
        tempfile.tempdir = saved_tempdir
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def limits(fault: Fault):
    from camt.orchestration.safety.isolation import Limits

    return Limits(wall_s=60.0, call_s=fault.call_s, memory_mb=fault.memory_mb)


def run_trial(fault: Fault, mode: str, fmus: Fmus, work: Path) -> Trial:
    """Run `fault` in `mode` inside `work` (a fresh folder) and score it."""
    if mode not in fault.modes():
        raise ValueError(f"{fault.id} is not run in mode {mode!r} (it would take the host down)")
    work.mkdir(parents=True, exist_ok=True)
    scenario = write_scenario(fmus, fault, work)
    out, tmpdir, calls = work / "out", work / "tmp", work / "calls_after_fatal.txt"
    tmpdir.mkdir()
    tag = uuid.uuid4().hex
    env = _fault_env(fault, calls, tmpdir, tag)
    trial = Trial(fault, mode)
    t0 = time.perf_counter()
    if mode.startswith("cli"):
        _run_cli(trial, scenario, out, env)
    else:
        _run_here(trial, scenario, out, env, tag)
    isolated = mode in ("cli", "isolated")
    trial.scores["partial_results"] = score_files(fault, out, isolated, fmus.reference)
    trial.scores["no_call_after_fatal"] = score_calls(fault, calls)
    trial.seconds = time.perf_counter() - t0
    trial.scores = {k: trial.scores[k] for k in CRITERIA}
    return trial


def _run_cli(trial: Trial, scenario: Path, out: Path, env: dict[str, str]) -> None:
    fault = trial.fault
    cmd = [str(Path(sys.executable).with_name("camt")), "run", str(scenario), "--out", str(out),
           "--quiet"]  # fmt: skip
    if trial.mode == "cli-no-isolate":
        cmd.append("--no-isolate")
    else:
        cmd += ["--call-timeout", str(fault.call_s), "--memory-limit", str(fault.memory_mb)]
    full_env = {k: v for k, v in os.environ.items() if k != "CAMT_FAULT_MESSAGE"} | env
    before = known_processes()
    try:
        proc = subprocess.run(cmd, env=full_env, capture_output=True, text=True,
                              timeout=HANG_CAP + 40, cwd=scenario.parent)  # fmt: skip
        rc, stderr = proc.returncode, proc.stderr
    except subprocess.TimeoutExpired as exc:
        rc, stderr = None, f"camt run did not finish in {exc.timeout} s"
    expected = 0 if fault.benign else 1
    if rc == expected:
        alive = Score(True, f"exit {rc}")
    elif rc is None:
        alive = Score(False, stderr)
    elif rc < 0:
        alive = Score(False, f"camt was killed by signal {-rc}")
    else:
        alive = Score(False, f"camt exited {rc}, expected {expected}: {stderr.strip()[-300:]}")
    trial.scores["parent_alive"] = alive
    try:
        manifest = json.loads((out / "run.json").read_text())
    except (OSError, ValueError):
        manifest = {}
    code = rc if rc is not None else -1
    trial.scores["typed_error"] = score_error_text(fault, code, stderr, manifest)
    m = _FAILED.search(stderr)
    trial.message = stderr[m.end() :] if m else ("" if rc == expected else stderr.strip()[-500:])
    procs = leftover_processes(env[TAG], before)
    tmp_left = [p.name for p in Path(env["TMPDIR"]).iterdir()]
    trial.scores["no_leftovers"] = score_leftovers(procs, tmp_left)


def _run_here(trial: Trial, scenario: Path, out: Path, env: dict[str, str], tag: str) -> None:
    from camt.orchestration.cosim import slaves
    from camt.orchestration.running import runner
    from camt.orchestration.scenario.language import load

    fault = trial.fault
    before = known_processes()
    error: BaseException | None = None
    with _environment(env):
        try:
            s = load(scenario)
            if trial.mode == "isolated":
                from camt.orchestration.safety.isolation import run_isolated

                outcome = run_isolated(s, out, quiet=True, plot=False, limits=limits(fault))
            else:
                outcome = runner.run_scenario(s, out, quiet=True, plot=False)
        except Exception as exc:  # escaped: the caller would have been hit by it
            trial.scores["parent_alive"] = Score(False, f"raised {exc!r}"[:400])
            trial.scores["typed_error"] = Score(False, "no outcome")
            trial.message = str(exc)
        else:
            expected = 0 if fault.benign else 1
            alive = outcome.exit_code == expected
            trial.scores["parent_alive"] = Score(
                alive, f"returned an outcome, exit code {outcome.exit_code}"
                + ("" if alive else f" (expected {expected})"),
            )  # fmt: skip
            error = outcome.result.error
            trial.scores["typed_error"] = score_error_object(fault, error)
            trial.message = "" if error is None else f"{type(error).__name__}: {error}"
    procs = leftover_processes(tag, before)
    cached = {Path(p).name for p in slaves._EXTRACTED.values()}  # kept per process by design
    tmp_left = [p.name for p in Path(env["TMPDIR"]).iterdir() if p.name not in cached]
    trial.scores["no_leftovers"] = score_leftovers(procs, tmp_left)


def normal_run(fmus: Fmus, work: Path, isolated: bool):
    """A run without a fault in this process (after the faults: the parent still works)."""
    from camt.orchestration.running import runner
    from camt.orchestration.scenario.language import load

    work.mkdir(parents=True, exist_ok=True)
    scenario = load(write_scenario(fmus, NO_FAULT, work))
    env = _fault_env(NO_FAULT, work / "calls.txt", work, uuid.uuid4().hex)
    with _environment(env):
        if isolated:
            from camt.orchestration.safety.isolation import run_isolated

            return run_isolated(
                scenario, work / "out", quiet=True, plot=False, limits=limits(NO_FAULT)
            )
        return runner.run_scenario(scenario, work / "out", quiet=True, plot=False)


# ---------------------------------------------------------------------- a trial as a child
def trial_to_json(trial: Trial) -> dict:
    return {
        "fault": trial.fault.id,
        "mode": trial.mode,
        "scores": {k: [s.ok, s.detail] for k, s in trial.scores.items()},
        "message": trial.message,
        "seconds": trial.seconds,
    }


def trial_from_json(data: dict) -> Trial:
    t = Trial(BY_ID[data["fault"]], data["mode"], message=data["message"],
              seconds=data["seconds"])  # fmt: skip
    t.scores = {k: Score(ok, detail) for k, (ok, detail) in data["scores"].items()}
    return t


def main(argv: list[str]) -> int:
    """`faults.py FMU_DIR WORK FAULT_ID MODE...`: run trials, print one JSON line each (used by
    fault_table.py, which runs every fault in a child so that a trial that takes its process
    down is scored instead of ending the table)."""
    fmu_dir, work, fault_id, *modes = argv
    d = Path(fmu_dir)
    fmus = Fmus(d / "CamtPlant.fmu", d / "FaultController.fmu", d / "RaisingController.fmu")
    for mode in modes:
        trial = run_trial(BY_ID[fault_id], mode, fmus, Path(work) / mode)
        print(json.dumps(trial_to_json(trial)), flush=True)
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(REPO))
    from camt.orchestration.cosim.slaves import exit_process

    exit_process(main(sys.argv[1:]))
