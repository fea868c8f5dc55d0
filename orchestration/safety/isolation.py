"""Process isolation: a co-simulation in a child process, watched by its parent.

A crash (segfault, abort, exit), a hang (one FMI call, or the whole run, past its limit) or a
memory blow-up inside an FMU becomes a typed error in the parent — :class:`FmuCrashedError`,
:class:`FmuHangError`, :class:`FmuMemoryError`, with the FMU's name, the call in progress, the
simulation time and the FMU's log tail — the trace computed so far is written like any failed
run's, and the parent stays usable (`camt run --isolate`; every point of `camt sweep`)::

    parent (run_isolated)                       child: python -m camt.orchestration.safety.isolation
    JOB PID
    checks the scenario (ScenarioError), JOB/ ─► RLIMIT_AS; FMUs extracted under JOB/tmp
    watchdog: exit (pidfd), heartbeat, wall   ◄─ master.run recording into JOB/trace
    reads the rows, writes traces.csv,           FmuSlave: heartbeat into JOB/heartbeat,
      metrics.json, plot, run.json                 FMU log lines appended to JOB/fmu.log
    removes JOB/ (extraction folders too)       result.pkl (RunResult without rows), _exit

Why a fresh interpreter rather than fork: a Python-written (pythonfmu) FMU runs inside its
host's interpreter, and a Dask worker has threads; a spawned child shares no FMU binary, module or
lock with the parent. Why files mapped into memory: the rows and the heartbeat written by the
child live in the page cache, so they outlive its death (SIGKILL included) without a
protocol; cleaning up is removing one folder. A warm child's rows (below) are an anonymous
memory file (memfd) that parent and child hold open instead: no dirty pages for the kernel
to write back to disk while the child records, no name to leave behind. The heartbeat is a
few float stores per call (camt.orchestration.cosim.slaves.Heartbeat); the parent times how
long it stays unchanged, so the hot path reads no clock. A child that outlives its parent
(the parent was SIGKILLed) is killed by the kernel (PR_SET_PDEATHSIG).

Memory: RLIMIT_AS (address space) in the child, so an allocation beyond the limit fails
inside the FMU (MemoryError in Python, NULL from malloc) instead of the machine swapping. A
normal run's address space peaks at ~0.5 GB (numpy, scipy, fmpy and the FMUs); the
default limit is 4096 MB. A run that fails with a MemoryError, or after its address space
came within max(128 MB, 10 %) of the limit *and* grew since the FMUs were loaded by at least
min(64 MB, half the room that was left) — a normal run grows by ~30 MB —, is an FmuMemoryError.

Cost: a fresh child (`run_isolated`, `camt run --isolate`) costs ~0.6–1 s per run (its
interpreter start and imports, ~80 %, then loading the FMUs); per step ~0.3 µs for the
heartbeat. A sweep point runs in a warm child instead (:func:`summarize_isolated`,
:class:`WarmChild`): a child started once per worker thread (or ahead of time,
:func:`prestart_warm_child`), with everything imported, that runs points one after another —
each in its own job folder, with the parent's environment and working directory of that
moment, watched the same way — and keeps its FMU extractions and loaded FMU libraries (one
per FMU file, a fresh instance per point: camt.orchestration.cosim.slaves, KEEP_LOADED). It computes
the point's metrics itself, so that only the row crosses back, and resets its rows' time
column after reporting the point done, while the parent takes the row. It is replaced
after any point that failed (a crash, a hang, a memory blow-up, or any error the child
survived), after a point with a Python-written FMU (which runs inside the child's
interpreter and may leave state behind), when its resident memory passes half its limit,
and after WARM_MAX_POINTS points. Its rows are a memfd, mapped once for the child's life
(_shared_rows, _mapped_rows): a mapping per job cost ~1000 page faults a point. What
isolation then costs the parent is ~4 ms of CPU a point (the example sweep, one point after
another: its job files and their removal ~2 ms, the watchdog's ~6 wake-ups ~1.5 ms, the
result ~0.5 ms), the child a few ms more than the same point in-process (make bench-sweep:
the points' CPU alone); a point is ~200-300 ms.

A parent that is itself SIGKILLed leaves its job folder (camt-isolated-*) and its warm
child's folder (camt-warm-*) in the temporary folder; its children are killed regardless.
"""

from __future__ import annotations

import atexit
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
import threading
import time
import traceback
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from camt.orchestration.cosim import master
from camt.orchestration.cosim.slaves import Heartbeat, SlaveError
from camt.orchestration.running import runner
from camt.orchestration.scenario.language import Scenario

MB = 1 << 20
READY = b"r"  # a warm child's first byte on its done pipe: imported, ready for jobs
WARM_MAX_POINTS = 500  # a warm child is replaced after this many points (bounds any slow leak)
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
    result, info, _ = _run_child(scenario, backend, quiet, limits)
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
    warm: bool = True,
) -> master.RunResult:
    """Only the co-simulation, in a child (no checks, no files).
    warm=True: in this thread's warm child (:class:`WarmChild`); False: a fresh child."""
    return summarize_isolated(scenario, None, backend, limits, quiet, warm)[0]


def summarize_isolated(
    scenario: Scenario,
    summary,
    backend: str = "fmu",
    limits: Limits = Limits(),
    quiet: bool = True,
    warm: bool = True,
) -> tuple[master.RunResult, object]:
    """simulate_isolated, and `summary(scenario, result)` computed in the child from the
    finished run: what a sweep point needs. `summary` must pickle (a module-level function,
    or a functools.partial of one) and its value too; it sees the full RunResult. Returns
    (result, value): when the run succeeded, the result carries no trace (the parent
    copies no rows: only the value crosses) and `value` is the summary's — or the exception
    it raised, returned, not raised; when the run failed, the rows so far and value None."""
    if not warm:
        result, _info, value = _run_child(scenario, backend, quiet, limits, summary)
    else:
        result, _info, value = _run_warm(scenario, backend, quiet, limits, summary)
    return result, value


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


def _run_child(scenario: Scenario, backend: str, quiet: bool, limits: Limits, summary=None):
    """Run the child, watch it, turn how it ended into a RunResult (and run.json's facts,
    the summary's value); always reaps it and removes its job folder."""
    job = Path(tempfile.mkdtemp(prefix="camt-isolated-"))
    proc = None
    try:
        shape = _write_job(job, scenario, backend, quiet, limits, summary=summary)
        env = dict(os.environ, TMPDIR=str(job / "tmp"))  # fmpy extracts under TMPDIR
        started = time.monotonic()
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "camt.orchestration.safety.isolation",
                str(job),
                str(os.getpid()),
            ],
            env=env,
            stdin=subprocess.DEVNULL,
            start_new_session=True,  # its own process group: killed as a whole; no Ctrl-C
        )
        with open(job / "heartbeat", "rb") as f:
            beat_map = mmap.mmap(f.fileno(), Heartbeat.SIZE, access=mmap.ACCESS_READ)
        heartbeat = Heartbeat(beat_map)
        watch = _watch(proc, heartbeat, limits, started)
        wall = time.monotonic() - started
        result, info, value = _outcome(job, proc, heartbeat, watch, limits, shape, wall)
        del heartbeat
        with contextlib.suppress(BufferError):
            beat_map.close()
        return result, info, value
    finally:
        if proc is not None and proc.returncode is None:  # KeyboardInterrupt, an error here
            _kill(proc)
            proc.wait()
        shutil.rmtree(job, ignore_errors=True)


def _write_job(job: Path, scenario: Scenario, backend: str, quiet: bool, limits: Limits,
               trace: Path | None = None, clean: bool = False, summary=None,
               own_tmp: bool = True):  # fmt: skip
    """The job folder a child runs from: the rows (time NaN: not recorded; in `trace` when
    given, else job/trace; clean: a warm child already reset them, see _run_job), the
    heartbeat, a temporary folder (own_tmp; a warm child has its own for its life), job.pkl
    (the scenario, the parent's environment and working directory, the summary to compute);
    returns the rows' shape."""
    shape = (scenario.n_steps + 1, len(master.SIGNALS))
    trace = job / "trace" if trace is None else trace
    size = shape[0] * shape[1] * 8
    # a warm child's trace file is reused from point to point: its pages are in place (a
    # fresh 5 MB file costs page allocation and dirty writeback, ~40 ms a point)
    fresh = not trace.exists() or trace.stat().st_size != size
    if fresh or not clean:
        rows = np.memmap(trace, dtype=np.float64, mode="w+" if fresh else "r+", shape=shape)
        # a row is recorded once its time is (master.run writes the time last): only the
        # time column needs NaN; no flush — parent and child share the pages (MAP_SHARED)
        rows[:, 0] = np.nan
        del rows
    (job / "heartbeat").write_bytes(bytes(Heartbeat.SIZE))
    if own_tmp:
        (job / "tmp").mkdir()
    spec = {"scenario": scenario, "backend": backend, "quiet": quiet,
            "memory_mb": limits.memory_mb, "shape": shape, "environ": dict(os.environ),
            "cwd": os.getcwd(), "trace": str(trace), "summary": summary}  # fmt: skip
    (job / "job.pkl").write_bytes(pickle.dumps(spec))
    return shape


# ---------------------------------------------------------------------- warm children
class WarmChild:
    """A child process (`python -m camt.orchestration.safety.isolation --serve`) started once,
    with the co-simulation's modules imported, that runs jobs one after another: the parent writes a
    job folder's path on the child's stdin, the child runs it as a fresh child would and
    writes one byte on its `done` pipe. Its RLIMIT_AS is set once (`memory_mb`)."""

    def __init__(self, memory_mb: float | None) -> None:
        self.memory_mb = memory_mb
        self.points = 0
        self.trace_clean = False  # its trace's time column was reset after the last job
        self.folder = Path(tempfile.mkdtemp(prefix="camt-warm-"))
        (self.folder / "tmp").mkdir()
        self.trace_fd, self.trace = _shared_rows(self.folder)
        done_r, done_w = os.pipe()
        kept = (done_w,) if self.trace_fd is None else (done_w, self.trace_fd)
        try:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "camt.orchestration.safety.isolation", "--serve",
                 str(self.folder),
                 str(os.getpid()), repr(memory_mb or 0), str(done_w)],
                env=dict(os.environ, TMPDIR=str(self.folder / "tmp")),
                stdin=subprocess.PIPE,
                pass_fds=kept,  # the same numbers in the child: self.trace names its rows too
                start_new_session=True,  # its own process group: killed as a whole; no Ctrl-C
            )  # fmt: skip
        except BaseException:
            os.close(done_r)
            self._close_rows()
            shutil.rmtree(self.folder, ignore_errors=True)
            raise
        finally:
            os.close(done_w)
        self.done = done_r
        self.ready = False  # its READY byte was read (wait_ready, or _watch at the first job)
        self.status = _ProcStatus(self.proc.pid)  # sampled by _watch, job after job

    def wait_ready(self, timeout_s: float) -> bool:
        """Wait up to `timeout_s` for the child to have imported everything; whether it has
        (False: it is still importing, or it died)."""
        if not self.ready and select.select([self.done], [], [], timeout_s)[0]:
            self.ready = os.read(self.done, 1) == READY
        return self.ready

    def alive(self) -> bool:
        return self.proc.poll() is None

    def submit(self, job: Path) -> bool:
        """Hand the child a job; False when it is gone (a broken pipe)."""
        try:
            self.proc.stdin.write(f"{job}\n".encode())
            self.proc.stdin.flush()
            return True
        except (BrokenPipeError, OSError, ValueError):
            return False

    def rss_kb(self) -> int:
        """The child's resident memory [kB] (0: it is gone)."""
        return self.status.kb(b"VmRSS:")

    def close(self) -> None:
        """End the child (EOF on its stdin, then SIGKILL after 5 s) and remove its folder."""
        with contextlib.suppress(OSError, ValueError):
            self.proc.stdin.close()
        try:
            self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            _kill(self.proc)
            self.proc.wait()
        with contextlib.suppress(OSError):
            os.close(self.done)
        self.status.close()
        self._close_rows()
        shutil.rmtree(self.folder, ignore_errors=True)

    def _close_rows(self) -> None:
        if self.trace_fd is not None:
            with contextlib.suppress(OSError):
                os.close(self.trace_fd)
            self.trace_fd = None


def _shared_rows(folder: Path) -> tuple[int | None, Path]:
    """Where a warm child records its rows: an anonymous memory file (memfd) that parent and
    child both hold open — (its descriptor, /proc/self/fd/N, a path valid in both since the
    child inherits the same number) — else, without memfd (not Linux), folder/trace.
    Why memory, not a file in the temporary folder: a MAP_SHARED file on disk has its dirty
    pages written back by the kernel every few seconds and write-protected again, so the
    child's next writes to them fault; a memfd has no backing store, no name, nothing to
    leave behind when a parent is SIGKILLed, and its pages outlive the child (the parent's
    descriptor) like the file's did."""
    try:
        fd = os.memfd_create("camt-warm-rows", os.MFD_CLOEXEC)  # CLOEXEC: no other child
    except (AttributeError, OSError):
        return None, folder / "trace"
    return fd, Path(f"/proc/self/fd/{fd}")


_WARM = threading.local()  # this thread's warm child (Dask workers may run several threads)
_ALL_WARM: list[WarmChild] = []  # closed at exit
_SPARE: list[WarmChild] = []  # started ahead (prestart_warm_child), taken by the next thread


def prestart_warm_child(memory_mb: float | None = Limits().memory_mb, wait_s: float = 0.0) -> None:
    """Start a warm child now, for the next point of this process that needs one: a sweep's
    worker plugin calls it when the worker starts, so that the child's interpreter start and
    imports (~1 s of CPU) are part of the cluster's start-up instead of delaying the first
    point, or — on 2 cores, with the points of the other worker running — slowing them.
    wait_s: how long to wait for the child to be ready [s] (0: not at all)."""
    child = WarmChild(memory_mb)
    _ALL_WARM.append(child)
    _SPARE.append(child)
    if wait_s > 0:
        child.wait_ready(wait_s)


@atexit.register
def close_warm_children() -> None:
    """Close every warm child of this process (at exit; tests call it to start afresh)."""
    while _ALL_WARM:
        _ALL_WARM.pop().close()
    _SPARE.clear()
    _WARM.__dict__.clear()


def _warm_child(memory_mb: float | None) -> WarmChild:
    child = getattr(_WARM, "child", None)
    if child is not None and (not child.alive() or child.memory_mb != memory_mb):
        _retire(child)
        child = None
    while child is None and _SPARE:
        spare = _SPARE.pop()
        if spare.alive() and spare.memory_mb == memory_mb:
            child = _WARM.child = spare
        else:
            _retire(spare)
    if child is None:
        child = _WARM.child = WarmChild(memory_mb)
        _ALL_WARM.append(child)
    return child


def _retire(child: WarmChild) -> None:
    child.close()
    with contextlib.suppress(ValueError):
        _ALL_WARM.remove(child)
    if getattr(_WARM, "child", None) is child:
        del _WARM.child


_NATIVE: dict[tuple, bool] = {}


def _native_fmus(scenario: Scenario) -> bool:
    """Whether both FMUs are native (needsExecutionTool="false"): a Python-written FMU runs
    in the child's interpreter, whose module state then carries over to the next point."""
    from fmpy import read_model_description

    for component in (scenario.plant, scenario.controller):
        path = Path(component.fmu)
        try:
            key = (str(path), path.stat().st_mtime_ns)
        except OSError:
            return False
        if key not in _NATIVE:
            try:
                md = read_model_description(str(path), validate=False)
                _NATIVE[key] = not md.coSimulation.needsExecutionTool
            except Exception:
                _NATIVE[key] = False
        if not _NATIVE[key]:
            return False
    return True


def _run_warm(scenario: Scenario, backend: str, quiet: bool, limits: Limits, summary=None):
    """_run_child in this thread's warm child; the child is replaced when it died or was
    killed, after a failed point, a Python-written FMU, half its memory limit in resident
    memory, or WARM_MAX_POINTS points."""
    job = Path(tempfile.mkdtemp(prefix="camt-isolated-"))
    child = None
    try:
        child = _warm_child(limits.memory_mb)
        shape = _write_job(job, scenario, backend, quiet, limits, child.trace,
                           child.trace_clean, summary, own_tmp=False)  # fmt: skip
        started = time.monotonic()
        if not child.submit(job):  # it died between two points: once more, in a new one
            _retire(child)
            child = _warm_child(limits.memory_mb)
            shape = _write_job(job, scenario, backend, quiet, limits, child.trace,
                               summary=summary, own_tmp=False)  # fmt: skip
            started = time.monotonic()
            child.submit(job)
        child.trace_clean = False
        with open(job / "heartbeat", "rb") as f:
            beat_map = mmap.mmap(f.fileno(), Heartbeat.SIZE, access=mmap.ACCESS_READ)
        heartbeat = Heartbeat(beat_map)
        watch = _watch(child.proc, heartbeat, limits, started, done=child.done,
                       status=child.status)  # fmt: skip
        wall = time.monotonic() - started
        result, info, value = _outcome(
            job, child.proc, heartbeat, watch, limits, shape, wall, exited=not watch.done,
            trace=child.trace,
        )  # fmt: skip
        child.trace_clean = bool(info.get("trace_reset"))
        del heartbeat
        with contextlib.suppress(BufferError):
            beat_map.close()
        child.points += 1
        memory_cap = (limits.memory_mb or math.inf) * 1024 / 2  # kB
        if (not watch.done or result.error is not None or not _native_fmus(scenario)
                or child.points >= WARM_MAX_POINTS or child.rss_kb() > memory_cap):  # fmt: skip
            _retire(child)
        child = None
        return result, info, value
    finally:
        if child is not None:  # KeyboardInterrupt, an error here: the child's state is unknown
            _kill(child.proc)
            _retire(child)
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
    done: bool = False  # a warm child reported the job done (it lives on)


def _watch(proc: subprocess.Popen, heartbeat: Heartbeat, limits: Limits, started: float,
           done: int | None = None, status: _ProcStatus | None = None):  # fmt: skip
    """Watch the child until it exits, or (done: a warm child's pipe) reports the job done.
    status: the child's /proc status, kept open by a warm child (else opened here)."""
    w = _Watch()
    own_status = status is None
    if own_status:
        status = _ProcStatus(proc.pid)
    try:
        pidfd = os.pidfd_open(proc.pid)  # readable when the child exits: no exit latency
    except (AttributeError, OSError):  # no pidfd (Linux < 5.3): poll
        pidfd = None
    try:
        last, since = heartbeat.snapshot(), time.monotonic()
        waits = [fd for fd in (pidfd, done) if fd is not None]
        while True:
            if waits:
                ready = select.select(waits, [], [], POLL_S)[0]
                if done is not None and done in ready:
                    byte = os.read(done, 1)
                    w.done = byte == b"\n"  # b"": the child is gone
                    if w.done:
                        return w
                    if byte != READY:  # READY: imported (not waited for), the job comes next
                        waits.remove(done)
                if pidfd is not None and pidfd in ready:
                    return w
            if pidfd is None:
                if not waits:
                    time.sleep(POLL_S)
                if proc.poll() is not None:
                    return w
            now = time.monotonic()
            snap = heartbeat.snapshot()
            if snap != last:
                last, since = snap, now
            w.vm_peak_kb = max(w.vm_peak_kb, status.kb(b"VmPeak:"))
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
        if own_status:
            status.close()


def _kill(proc: subprocess.Popen) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, signal.SIGKILL)  # the child leads its own process group
    with contextlib.suppress(ProcessLookupError):
        proc.kill()


def _vm_peak_kb(pid: int) -> int:
    """VmPeak of process `pid` [kB] (0: unknown, e.g. the process is gone)."""
    status = _ProcStatus(pid)
    try:
        return status.kb(b"VmPeak:")
    finally:
        status.close()


class _ProcStatus:
    """/proc/<pid>/status of one process, opened once and re-read with pread: the watchdog
    samples VmPeak every POLL_S, and opening the file by name, decoding it and splitting its
    ~55 lines cost ~4x the read (~60 against ~15 µs a sample; a point took ~6 samples and a
    check of VmRSS: ~1.3 ms of the parent's CPU a point, measured with the example sweep).
    The descriptor stays bound to that process: once it has been reaped, a read fails
    (ESRCH) instead of reading a new process that got its pid."""

    def __init__(self, pid: int) -> None:
        try:
            self.fd: int | None = os.open(f"/proc/{pid}/status", os.O_RDONLY | os.O_CLOEXEC)
        except OSError:
            self.fd = None

    def kb(self, field: bytes) -> int:
        """The value [kB] of `field` (e.g. b"VmPeak:"); 0 when the process is gone, or a
        zombie (its memory was released: no Vm lines)."""
        if self.fd is None:
            return 0
        try:
            data = os.pread(self.fd, 16384, 0)  # the whole file (~1.5 kB); 0: from its start
        except OSError:
            return 0
        i = data.find(b"\n" + field)
        if i < 0:
            return 0
        i += 1 + len(field)
        try:
            return int(data[i : data.index(b"kB", i)])
        except ValueError:
            return 0

    def close(self) -> None:
        if self.fd is not None:
            with contextlib.suppress(OSError):
                os.close(self.fd)
            self.fd = None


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


def _outcome(job, proc, heartbeat, w: _Watch, limits: Limits, shape, wall: float,
             exited: bool = True, trace: Path | None = None):  # fmt: skip
    """The RunResult (rows so far, the typed error), run.json's facts about the child
    (exited=False: a warm child that finished the job and lives on) and the summary's value
    (see summarize_isolated)."""
    if exited:
        proc.wait()
        status = _exit_status(proc.returncode)
    else:
        status = f"done (warm child, pid {proc.pid})"
    payload = None
    with contextlib.suppress(FileNotFoundError, EOFError, pickle.UnpicklingError):
        payload = pickle.loads((job / "result.pkl").read_bytes())
    summarized = payload is not None and "summary" in payload and payload["error"] is None
    if summarized:  # only the summary crosses (and the child may be resetting the rows)
        trace = np.empty((0, shape[1]))
    else:
        rows = np.memmap(job / "trace" if trace is None else trace, dtype=np.float64,
                         mode="r", shape=shape)  # fmt: skip
        trace = np.array(rows[: master.recorded(rows)])
        del rows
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
            event_rows=payload.get("event_rows"),  # events: align (issue 17)
        )  # fmt: skip
        info["trace_reset"] = payload.get("trace_reset", False)
        return result, info, payload.get("summary") if summarized else None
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
    return master.RunResult(trace, steps, wall, 0.0, error), info, None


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


def _set_memory_limit(memory_mb: float | None) -> None:
    import resource

    if memory_mb:
        limit = int(memory_mb * MB)
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))


def _child(job: Path, parent: int) -> None:
    _die_with_parent(parent)
    spec = pickle.loads((job / "job.pkl").read_bytes())
    _set_memory_limit(spec["memory_mb"])
    _run_job(job, spec)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)  # no interpreter teardown after FMUs were loaded (slaves.exit_process)


def _serve(folder: Path, parent: int, memory_mb: float, done: int) -> None:
    """A warm child: import everything once, then run the jobs named on stdin one after
    another, writing b"\\n" on the `done` pipe after each; exit at EOF. A job that raises
    ends the child (the parent sees it die: its error, then a new child)."""
    _die_with_parent(parent)
    _set_memory_limit(memory_mb or None)
    import fmpy.fmi2  # noqa: F401 - what a point's first slave would import

    # what the summary's metrics import on their first use (shift.lowpass_10hz): ~1-2 s of
    # CPU, which the child's first point paid (a prestarted child: while the other worker's
    # points ran) instead of the cluster's start-up
    import scipy.signal  # noqa: F401

    # what a point's summary imports
    from camt.orchestration.cosim import slaves
    from camt.orchestration.metrics import shift  # noqa: F401
    from camt.orchestration.studies import sweep  # noqa: F401

    slaves.KEEP_LOADED = True  # its points load the same FMUs: each library once (slaves)
    os.write(done, READY)  # imported: WarmChild.wait_ready

    tmp = str(folder / "tmp")
    for line in sys.stdin.buffer:
        job = Path(line.decode().strip())
        spec = pickle.loads((job / "job.pkl").read_bytes())
        # the parent's environment; TMPDIR: FMU extractions live as long as the child (slaves)
        environ = dict(spec["environ"], TMPDIR=tmp)
        if dict(os.environ) != environ:  # set afresh only when it differs from what it is:
            os.environ.clear()  # clearing and setting ~40 variables cost ~0.3 ms a job
            os.environ.update(environ)
        tempfile.tempdir = tmp
        with contextlib.suppress(OSError):
            os.chdir(spec["cwd"])
        try:
            rows = _run_job(job, spec)
        except BaseException:
            with contextlib.suppress(BaseException):
                (job / "exception.txt").write_text(traceback.format_exc())
            sys.stderr.flush()
            os._exit(1)
        sys.stdout.flush()
        sys.stderr.flush()
        os.write(done, b"\n")
        if rows is not None:  # the next job's rows, reset while the parent takes this one's
            rows[:, 0] = np.nan  # summary (it reads no rows then: result.pkl, trace_reset)
            del rows
    os._exit(0)


def _run_job(job: Path, spec: dict) -> np.memmap | None:
    """Run one job: the co-simulation recording into job/trace, its summary when asked,
    result.pkl at the end. Returns the rows when they are to be reset after the parent was
    told the job is done (a summarized run that succeeded: the parent reads no rows)."""
    import faulthandler

    stack_file = open(job / "faulthandler.txt", "w")  # noqa: SIM115 - until the next job
    faulthandler.enable(stack_file, all_threads=True)  # a Python stack at a fatal signal
    from camt.orchestration.cosim import slaves

    with open(job / "heartbeat", "r+b") as f:
        beat_map = mmap.mmap(f.fileno(), Heartbeat.SIZE)
    slaves.HEARTBEAT = Heartbeat(beat_map)
    slaves.LOG_SINK = _LogFile(job)
    rows = _mapped_rows(spec["trace"], tuple(spec["shape"]))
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
        "event_rows": result.event_rows,  # events: align: the rows at the plant's events
        "vm_peak_kb": _vm_peak_kb(os.getpid()),
    }
    summary = spec.get("summary")
    if summary is not None and result.error is None:
        try:
            value = summary(spec["scenario"], result)
            pickle.dumps(value)
        except Exception as exc:  # returned to the parent as the value (summarize_isolated)
            value = _picklable(exc)
        payload["summary"] = value
        payload["trace_reset"] = True  # see _serve
    tmp = job / "result.pkl.tmp"
    tmp.write_bytes(pickle.dumps(payload))
    tmp.replace(job / "result.pkl")
    slaves.LOG_SINK.f.close()
    faulthandler.disable()
    stack_file.close()
    return rows if payload.get("trace_reset") else None


_ROWS: dict[tuple[str, tuple], np.memmap] = {}  # the last job's rows, mapped (_mapped_rows)


def _mapped_rows(trace: str, shape: tuple) -> np.memmap:
    """The job's rows, mapped. A warm child keeps the mapping from job to job while the file
    and the shape stay the same: a fresh mapping of its ~5 MB faults on every page the run
    writes, where an in-process run writes into memory malloc recycles. perf stat on a warm
    child over 16 points of the example sweep: 15 588 page faults and 3.31 s of CPU with a
    mapping per job, 119 and 2.43 s with this (one measurement each, load ~1)."""
    key = (trace, shape)
    rows = _ROWS.get(key)
    if rows is None:
        _ROWS.clear()
        rows = _ROWS[key] = np.memmap(trace, dtype=np.float64, mode="r+", shape=shape)
    return rows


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
    if argv[0] == "--serve":
        _serve(Path(argv[1]), int(argv[2]), float(argv[3]), int(argv[4]))
        return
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
