"""Process isolation: a co-simulation in a child process, watched by its parent.

A crash (segfault, abort, exit), a hang (one FMI call, or the whole run, past its limit) or a
memory blow-up inside an FMU becomes a typed error in the parent — :class:`FmuCrashedError`,
:class:`FmuHangError`, :class:`FmuMemoryError`, with the FMU's name, the call in progress, the
simulation time and the FMU's log tail — the trace computed so far is written like any failed
run's, and the parent stays usable (`camt run --isolate`; every point of `camt sweep`)::

    parent (run_isolated)                       child: python -m orchestration.isolation JOB PID
    checks the scenario (ScenarioError), JOB/ ─► RLIMIT_AS; FMUs extracted under JOB/tmp
    watchdog: exit (pidfd), heartbeat, wall   ◄─ master.run recording into JOB/trace
    reads the rows, writes traces.csv,           FmuSlave: heartbeat into JOB/heartbeat,
      metrics.json, plot, run.json                 FMU log lines appended to JOB/fmu.log
    removes JOB/ (extraction folders too)       result.pkl (RunResult without rows), _exit

Why a fresh interpreter rather than fork: a Python-written (pythonfmu) FMU runs inside its
host's interpreter, and a Dask worker has threads; a spawned child shares no FMU binary, module or
lock with the parent. Why files mapped into memory: the rows and the heartbeat written by the
child live in the page cache, so they outlive its death (SIGKILL included) without a
protocol; cleaning up is removing one folder. The heartbeat is a few float stores per call
(orchestration.slaves.Heartbeat); the parent times how long it stays unchanged, so the hot
path reads no clock. A child that outlives its parent (the parent was SIGKILLed) is killed by
the kernel (PR_SET_PDEATHSIG).

Memory: RLIMIT_AS (address space) in the child, so an allocation beyond the limit fails
inside the FMU (MemoryError in Python, NULL from malloc) instead of the machine swapping. A
normal run's address space peaks at ~0.5 GB (numpy, scipy, fmpy and the FMUs); the
default limit is 4096 MB. A run that fails with a MemoryError, or after its address space
came within max(128 MB, 10 %) of the limit *and* grew since the FMUs were loaded by at least
min(64 MB, half the room that was left) — a normal run grows by ~30 MB —, is an FmuMemoryError.

Cost: ~0.6–1 s per run (the child's interpreter start and imports, ~80 %, then loading the
FMUs afresh); per step ~0.3 µs for the heartbeat. A parent that is itself SIGKILLed leaves
its job folder (camt-isolated-*) in the temporary folder; its child is killed regardless.
"""

from __future__ import annotations

import contextlib
import json
import math
import mmap
import os
import pickle
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import traceback
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from . import master, runner
from .scenario import Scenario
from .slaves import Heartbeat, SlaveError

MB = 1 << 20
POLL_S = 0.05  # watchdog period; the child's exit wakes the parent at once (pidfd)
LOG_TAIL = 20  # log messages kept in an error
_LOG_ROTATE_BYTES = 4 * MB  # fmu.log is rotated to fmu.log.1 past this size

#: SlaveError's call names → the FMI call
_FMI_NAME = {
    "instantiate": "fmi2Instantiate",
    "setupExperiment": "fmi2SetupExperiment",
    "enterInitializationMode": "fmi2EnterInitializationMode",
    "setParameters": "fmi2SetReal",
    "setInputs": "fmi2SetReal",
    "setReal/setInteger": "fmi2SetReal",
    "exitInitializationMode": "fmi2ExitInitializationMode",
    "getOutputs": "fmi2GetReal",
    "doStep": "fmi2DoStep",
    "getReal": "fmi2GetReal",
    "getInteger": "fmi2GetInteger",
}


@dataclass(frozen=True)
class Limits:
    """What the watchdog allows a child; None = no limit."""

    wall_s: float | None = None  # whole run, wall-clock seconds
    call_s: float | None = 30.0  # a single FMI call (instantiate, doStep, get/set ...)
    memory_mb: float | None = 4096  # address-space limit of the child process (MB = 2**20 B)

    def __post_init__(self) -> None:
        for name in ("wall_s", "call_s", "memory_mb"):
            value = getattr(self, name)
            if value is not None and not (isinstance(value, int | float) and value > 0):
                raise ValueError(f"Limits.{name} must be > 0 or None, got {value!r}")


# ---------------------------------------------------------------------- typed errors
class IsolatedRunError(RuntimeError):
    """The isolated child did not finish normally: which FMU, which call, at what time."""

    def __init__(
        self,
        message: str,
        fmu: str | None = None,
        call: str | None = None,
        time: float | None = None,
        log_tail: list[str] | tuple = (),
        exit_status: str = "",
        trace_path: Path | None = None,
    ) -> None:
        self.fmu, self.call, self.time = fmu, call, time
        self.log_tail = list(log_tail)
        self.exit_status = exit_status
        self.trace_path = trace_path
        tail = "".join(f"\n    [{m}]" for m in self.log_tail[-8:])
        super().__init__(message + (f"\n  FMU log:{tail}" if tail else ""))
        self._message = message

    def __reduce__(self):
        args = (self._message, self.fmu, self.call, self.time, self.log_tail, self.exit_status,
                self.trace_path)  # fmt: skip
        return type(self), args


class FmuCrashedError(IsolatedRunError):
    """The child died: a signal (segfault, abort), or an exit without a result."""


class FmuHangError(IsolatedRunError):
    """The watchdog killed the child: one FMI call or the whole run exceeded its limit."""


class FmuMemoryError(IsolatedRunError):
    """The child ran out of its memory limit (MemoryError, a failed allocation, killed)."""


def _at(t: float | None) -> str:
    return "" if t is None else f" at t = {t:.6g} s"


def _where(fmu: str | None, call: str | None, t: float | None) -> str:
    if call is None:
        return "outside any FMU call"
    return f"in {fmu}'s {call}{_at(t)}"


# ---------------------------------------------------------------------- the parent
def run_isolated(
    scenario: Scenario,
    out_dir: Path,
    backend: str = "fmu",
    quiet: bool = False,
    plot: bool = True,
    limits: Limits = Limits(),
) -> runner.Outcome:
    """runner.run_scenario with the co-simulation in a child process: the same files and
    Outcome; the error of a crash, hang or memory blow-up is an IsolatedRunError subclass,
    an FMU failure the child survived is the usual SlaveError. run.json says
    "isolated": true and how the child ended."""
    runner.prepare(scenario, backend, quiet)  # ScenarioError here, before any process
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    result, info = _run_child(scenario, backend, quiet, limits)
    error = result.error
    if isinstance(error, IsolatedRunError):
        error.trace_path = out_dir / "traces.csv"
    extra = {"isolated": True, **info, "failure": _failure(error)}
    return runner.write_outputs(scenario, out_dir, backend, result, plot, manifest_extra=extra)


def simulate_isolated(
    scenario: Scenario,
    backend: str = "fmu",
    limits: Limits = Limits(),
    quiet: bool = True,
) -> master.RunResult:
    """Only the co-simulation, in a child (no checks, no files): what a sweep point needs."""
    return _run_child(scenario, backend, quiet, limits)[0]


def _failure(error: BaseException | None) -> dict | None:
    if isinstance(error, IsolatedRunError):
        return {"type": type(error).__name__, "fmu": error.fmu, "call": error.call,
                "time": error.time, "exit_status": error.exit_status,
                "log_tail": error.log_tail}  # fmt: skip
    if isinstance(error, SlaveError):
        t = error.time if math.isfinite(error.time) else None
        return {"type": "SlaveError", "fmu": error.name, "call": error.call, "time": t,
                "status": error.status, "log_tail": error.log[-LOG_TAIL:]}  # fmt: skip
    if error is not None:
        return {"type": type(error).__name__}
    return None


def _run_child(scenario: Scenario, backend: str, quiet: bool, limits: Limits):
    """Run the child, watch it, turn how it ended into a RunResult; always reaps it and
    removes its job folder."""
    job = Path(tempfile.mkdtemp(prefix="camt-isolated-"))
    proc = None
    try:
        shape = (scenario.n_steps + 1, len(master.SIGNALS))
        rows = np.memmap(job / "trace", dtype=np.float64, mode="w+", shape=shape)
        rows.fill(np.nan)
        rows.flush()
        del rows
        (job / "heartbeat").write_bytes(bytes(Heartbeat.SIZE))
        (job / "tmp").mkdir()
        spec = {"scenario": scenario, "backend": backend, "quiet": quiet,
                "memory_mb": limits.memory_mb, "shape": shape}  # fmt: skip
        (job / "job.pkl").write_bytes(pickle.dumps(spec))
        env = dict(os.environ, TMPDIR=str(job / "tmp"))  # fmpy extracts under TMPDIR
        started = time.monotonic()
        proc = subprocess.Popen(
            [sys.executable, "-m", "orchestration.isolation", str(job), str(os.getpid())],
            env=env,
            stdin=subprocess.DEVNULL,
            start_new_session=True,  # its own process group: killed as a whole; no Ctrl-C
        )
        with open(job / "heartbeat", "rb") as f:
            beat_map = mmap.mmap(f.fileno(), Heartbeat.SIZE, access=mmap.ACCESS_READ)
        heartbeat = Heartbeat(beat_map)
        watch = _watch(proc, heartbeat, limits, started)
        wall = time.monotonic() - started
        result, info = _outcome(job, proc, heartbeat, watch, limits, shape, wall)
        del heartbeat
        with contextlib.suppress(BufferError):
            beat_map.close()
        return result, info
    finally:
        if proc is not None and proc.returncode is None:  # KeyboardInterrupt, an error here
            _kill(proc)
            proc.wait()
        shutil.rmtree(job, ignore_errors=True)


@dataclass
class _Watch:
    """What the watchdog saw: why it killed the child (None: it exited), the heartbeat
    record at that moment, and the largest address space sampled."""

    killed: str | None = None  # "call" or "wall"
    fmu: str | None = None
    call: str | None = None
    time: float | None = None
    stuck_s: float = 0.0
    vm_peak_kb: int = 0


def _watch(proc: subprocess.Popen, heartbeat: Heartbeat, limits: Limits, started: float):
    w = _Watch()
    try:
        pidfd = os.pidfd_open(proc.pid)  # readable when the child exits: no exit latency
    except (AttributeError, OSError):  # no pidfd (Linux < 5.3): poll
        pidfd = None
    try:
        last, since = heartbeat.snapshot(), time.monotonic()
        while True:
            if pidfd is not None:
                if select.select([pidfd], [], [], POLL_S)[0]:
                    return w
            else:
                time.sleep(POLL_S)
                if proc.poll() is not None:
                    return w
            now = time.monotonic()
            snap = heartbeat.snapshot()
            if snap != last:
                last, since = snap, now
            w.vm_peak_kb = max(w.vm_peak_kb, _vm_peak_kb(proc.pid))
            w.fmu, w.call, w.time = heartbeat.read()
            w.stuck_s = now - since
            if limits.call_s is not None and w.call is not None and w.stuck_s > limits.call_s:
                w.killed = "call"
            elif limits.wall_s is not None and now - started > limits.wall_s:
                w.killed = "wall"
            if w.killed:
                _kill(proc)
                return w
    finally:
        if pidfd is not None:
            os.close(pidfd)


def _kill(proc: subprocess.Popen) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, signal.SIGKILL)  # the child leads its own process group
    with contextlib.suppress(ProcessLookupError):
        proc.kill()


def _vm_peak_kb(pid: int) -> int:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmPeak:"):
                    return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        pass
    return 0


def _exit_status(returncode: int) -> str:
    if returncode < 0:
        try:
            name = signal.Signals(-returncode).name
        except ValueError:
            name = "?"
        return f"signal {-returncode} ({name})"
    return f"exit code {returncode}"


def _grew_to_limit(peak_kb: int, baseline_kb: int, memory_mb: float | None) -> bool:
    """Whether the address space came within max(128 MB, 10 %) of the limit and grew, since
    `baseline_kb` (the FMUs loaded), by at least min(64 MB, half the room that was left):
    a run that is merely close to a tight limit from the start did not blow up."""
    if not memory_mb or not peak_kb:
        return False
    limit, peak, base = memory_mb * MB, peak_kb * 1024, baseline_kb * 1024
    if peak < limit - max(128 * MB, 0.1 * limit):
        return False
    return peak - base >= min(64 * MB, 0.5 * max(limit - base, 0))


def _baseline_kb(job: Path) -> int:
    """VmPeak the child recorded after loading the FMUs (or at its start)."""
    try:
        return int(_read_text(job / "vm_baseline").strip() or 0)
    except ValueError:
        return 0


def _outcome(job, proc, heartbeat, w: _Watch, limits: Limits, shape, wall: float):
    """The RunResult (rows so far, the typed error) and run.json's facts about the child."""
    proc.wait()
    status = _exit_status(proc.returncode)
    rows = np.memmap(job / "trace", dtype=np.float64, mode="r", shape=shape)
    trace = np.array(rows[: master.recorded(rows)])
    del rows
    payload = None
    with contextlib.suppress(FileNotFoundError, EOFError, pickle.UnpicklingError):
        payload = pickle.loads((job / "result.pkl").read_bytes())
    fmu, call, t = heartbeat.read()
    if w.killed is None:
        w.fmu, w.call, w.time = fmu, call, t
    info = {"exit_status": status, "limits": asdict(limits)}
    stack = _read_text(job / "faulthandler.txt")
    if stack:
        info["python_stack"] = stack
    baseline_kb = _baseline_kb(job)
    if payload is not None:  # the child finished its run (a kill came too late to matter)
        vm_peak_kb = max(w.vm_peak_kb, payload["vm_peak_kb"])
        info["vm_peak_mb"] = round(vm_peak_kb / 1024, 1)
        error = payload["error"]
        if error is not None and _memory_failure(error, vm_peak_kb, baseline_kb, limits.memory_mb):
            error = _memory_error_from(error, status, limits)
        result = master.RunResult(
            trace, payload["steps_done"], payload["wall_s"], payload["time_in_slaves_s"], error,
            payload["plant_events"], payload["controller_events"],
        )  # fmt: skip
        return result, info
    # the child did not finish: killed by the watchdog, or died
    info["vm_peak_mb"] = round(w.vm_peak_kb / 1024, 1)
    tail = _log_tail(job, w.fmu)
    where = _where(w.fmu, w.call, w.time)
    if w.killed == "call":
        status = (
            f"killed by watchdog: no progress for {w.stuck_s:.3g} s (call_s = {limits.call_s:g})"
        )
        message = (f"{w.fmu}: {w.call}{_at(w.time)} did not return within {limits.call_s:g} s; "
                   "the child was killed")  # fmt: skip
        cls = FmuHangError
    elif w.killed == "wall":
        status = f"killed by watchdog: wall time {wall:.3g} s > wall_s = {limits.wall_s:g}"
        message = f"the run exceeded its wall-time limit of {limits.wall_s:g} s {where}; killed"
        cls = FmuHangError
    else:
        exception = _read_text(job / "exception.txt")
        if exception:
            status += f" ({exception.strip().splitlines()[-1]})"
        if proc.returncode == -signal.SIGKILL:
            status += ", not sent by the watchdog (the kernel's OOM killer?)"
        memory = "MemoryError" in exception or _grew_to_limit(
            w.vm_peak_kb, baseline_kb, limits.memory_mb
        )
        if memory:
            message = f"{_memory_exceeded(limits)} {where}"
            cls = FmuMemoryError
        else:
            message = f"the isolated co-simulation process died ({status}) {where}"
            cls = FmuCrashedError
    if w.fmu is not None:
        message = message if message.startswith(f"{w.fmu}:") else f"{w.fmu}: {message}"
    error = cls(message, w.fmu, w.call, w.time, tail, status)
    steps = max(len(trace) - 1, 0)
    info["exit_status"] = status
    return master.RunResult(trace, steps, wall, 0.0, error), info


def _memory_failure(error: BaseException, peak_kb: int, baseline_kb: int, memory_mb) -> bool:
    if isinstance(error, MemoryError):
        return True
    if isinstance(error, SlaveError):
        text = " ".join([error.detail, *error.log[-LOG_TAIL:]])
        return "MemoryError" in text or _grew_to_limit(peak_kb, baseline_kb, memory_mb)
    return False


def _memory_error_from(error: BaseException, status: str, limits: Limits) -> FmuMemoryError:
    if isinstance(error, SlaveError):
        t = error.time if math.isfinite(error.time) else None
        fmu, call, tail = error.name, _FMI_NAME.get(error.call, error.call), error.log[-LOG_TAIL:]
        first = str(error).splitlines()[0]
    else:
        fmu, call, t, tail, first = None, None, None, [], f"{type(error).__name__}: {error}"
    message = f"{_memory_exceeded(limits)} {_where(fmu, call, t)}: {first}"
    if fmu is not None:
        message = f"{fmu}: {message}"
    return FmuMemoryError(message, fmu, call, t, tail, f"{status} after the FMU failed")


def _memory_exceeded(limits: Limits) -> str:
    if limits.memory_mb is None:
        return "out of memory (no limit set)"
    return f"memory limit of {limits.memory_mb:g} MB exceeded"


def _read_text(path: Path) -> str:
    try:
        return path.read_text(errors="replace")
    except OSError:
        return ""


def _log_tail(job: Path, fmu: str | None) -> list[str]:
    """The last log messages of `fmu` (of every FMU, prefixed, when it is not known)."""
    messages = []
    for name in ("fmu.log.1", "fmu.log"):
        for line in _read_text(job / name).splitlines():
            try:
                who, text = json.loads(line)
            except (ValueError, TypeError):
                continue  # a line cut short by the crash
            if fmu is None:
                messages.append(f"{who}: {text}")
            elif who == fmu:
                messages.append(text)
    return messages[-LOG_TAIL:]


# ---------------------------------------------------------------------- the child
class _LogFile:
    """LOG_SINK of the child: one JSON line per FMU message, flushed at once (a crash right
    after keeps it); rotated past _LOG_ROTATE_BYTES so that a chatty FMU fills no disk."""

    def __init__(self, job: Path) -> None:
        self.path = job / "fmu.log"
        self.f = open(self.path, "a", encoding="utf-8")  # noqa: SIM115 - the child's lifetime
        self.size = 0

    def __call__(self, name: str, line: str) -> None:
        text = json.dumps([name, line]) + "\n"
        self.f.write(text)
        self.f.flush()
        self.size += len(text)
        if self.size > _LOG_ROTATE_BYTES:
            self.f.close()
            self.path.replace(self.path.with_name("fmu.log.1"))
            self.f = open(self.path, "a", encoding="utf-8")  # noqa: SIM115
            self.size = 0


def _die_with_parent(parent: int) -> None:
    """SIGKILL this process when the parent dies (Linux PR_SET_PDEATHSIG)."""
    import ctypes

    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != parent:  # the parent died before the prctl
        os._exit(1)


def _child(job: Path, parent: int) -> None:
    import faulthandler
    import resource

    _die_with_parent(parent)
    stack_file = open(job / "faulthandler.txt", "w")  # noqa: SIM115 - until os._exit
    faulthandler.enable(stack_file, all_threads=True)  # a Python stack at a fatal signal
    spec = pickle.loads((job / "job.pkl").read_bytes())
    if spec["memory_mb"] is not None:
        limit = int(spec["memory_mb"] * MB)
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    from . import slaves

    with open(job / "heartbeat", "r+b") as f:
        beat_map = mmap.mmap(f.fileno(), Heartbeat.SIZE)
    slaves.HEARTBEAT = Heartbeat(beat_map)
    slaves.LOG_SINK = _LogFile(job)
    rows = np.memmap(job / "trace", dtype=np.float64, mode="r+", shape=spec["shape"])
    baseline = job / "vm_baseline"
    baseline.write_text(str(_vm_peak_kb(os.getpid())))

    def loaded() -> None:  # what a normal run's address space grows from (_grew_to_limit)
        baseline.write_text(str(_vm_peak_kb(os.getpid())))

    result = runner.simulate(
        spec["scenario"], spec["backend"], spec["quiet"], rows=np.asarray(rows), on_slaves=loaded
    )
    payload = {
        "steps_done": result.steps_done,
        "wall_s": result.wall_s,
        "time_in_slaves_s": result.time_in_slaves_s,
        "error": _picklable(result.error),
        "plant_events": _picklable(result.plant_events),
        "controller_events": _picklable(result.controller_events),
        "vm_peak_kb": _vm_peak_kb(os.getpid()),
    }
    tmp = job / "result.pkl.tmp"
    tmp.write_bytes(pickle.dumps(payload))
    tmp.replace(job / "result.pkl")
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)  # no interpreter teardown after FMUs were loaded (slaves.exit_process)


def _picklable(value):
    """`value` if it survives pickling, else a stand-in that does (an exception as
    RuntimeError with its text, anything else as its repr)."""
    try:
        pickle.loads(pickle.dumps(value))
        return value
    except Exception:
        if isinstance(value, BaseException):
            return RuntimeError(f"{type(value).__name__}: {value}")
        return repr(value)


def main(argv: list[str]) -> None:
    job, parent = Path(argv[0]), int(argv[1])
    try:
        _child(job, parent)
    except BaseException:
        with contextlib.suppress(BaseException):
            (job / "exception.txt").write_text(traceback.format_exc())
        sys.stderr.flush()
        os._exit(1)


if __name__ == "__main__":
    main(sys.argv[1:])
