"""`camt sweep --scheduler tcp://…` on an existing Dask cluster, as a user runs one: a `dask
scheduler` and two `dask worker` processes on 127.0.0.1 (separate processes, started here),
the FMUs delivered to the workers by the sweep (no shared folder needed), one worker killed
(SIGKILL, its process group) while the sweep runs: every point is in results.csv exactly
once, all of them ok — the killed worker's point ran again on the other one (the
scheduler's `allowed-failures`). Then everything is torn down."""

from __future__ import annotations

import contextlib
import csv
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from camt.orchestration.studies.sweep import load_sweep, point_id

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
# four points of a 1→2 upshift (0.8 s, 8000 steps each), long enough to be caught running
BASE = """\
name: cluster_base
controller: {parameters: {t_D: 0.1}}
simulation: {step: 1.0e-4, stop_time: 0.8}
initial: {gear: 1, vehicle_speed: 10.0}
driver: {torque_demand: 200.0, shifts: [{at: 0.05, gear: 2}]}
"""
SWEEP = """\
name: cluster_sweep
base: base.yaml
parameters:
  controller.t_release: [0.03, 0.05, 0.07, 0.09]
metrics: [duration, peak_jerk]
timeout: 60.0
"""
DASK = Path(sys.executable).parent / "dask"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(args: list[str], log: Path, env: dict) -> subprocess.Popen:
    return subprocess.Popen(args, stdout=log.open("w"), stderr=subprocess.STDOUT, env=env,
                            cwd=log.parent, start_new_session=True)  # fmt: skip


def _stop(proc: subprocess.Popen) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)  # the process and its children (nanny, warm child)
    proc.wait(timeout=30)


def _workers(address: str) -> int:
    from distributed import Client

    with Client(address, timeout=10) as client:
        return len(client.scheduler_info()["workers"])


def _wait_for_workers(address: str, n: int, log: Path, timeout: float = 60.0) -> None:
    """Until the scheduler at `address` answers with `n` workers (else fail, with its log)."""
    deadline = time.monotonic() + timeout
    while True:
        with contextlib.suppress(OSError, TimeoutError):
            if _workers(address) == n:
                return
        assert time.monotonic() < deadline, log.read_text()[-2000:]
        time.sleep(0.5)


def _running_on(address: str, name: str, timeout: float) -> set[str]:
    """The sweep points (ids) the worker `name` is processing, once it processes one."""
    from distributed import Client

    deadline = time.monotonic() + timeout
    with Client(address, timeout=10) as client:
        while time.monotonic() < deadline:
            workers = client.scheduler_info()["workers"]
            where = next(a for a, w in workers.items() if w.get("name") == name)
            keys = client.processing(workers=[where]).get(where, ())
            ids = {str(k).removeprefix("camt-point-") for k in keys}
            if ids:
                return ids
            time.sleep(0.02)
    return set()


def test_a_sweep_on_an_existing_cluster_survives_a_dying_worker(tmp_path):
    if not DASK.exists():
        pytest.skip("the dask command line is not installed")
    (tmp_path / "base.yaml").write_text(BASE)
    sweep_file = tmp_path / "sweep.yaml"
    sweep_file.write_text(SWEEP)
    out = tmp_path / "out"
    env = dict(os.environ, TMPDIR=str(tmp_path))
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = []
    try:
        scheduler = _start([str(DASK), "scheduler", "--host", "127.0.0.1", "--port", str(port),
                            "--no-dashboard"], tmp_path / "scheduler.log", env)  # fmt: skip
        procs.append(scheduler)
        workers = {}
        for name in ("wA", "wB"):
            folder = tmp_path / name
            folder.mkdir()
            workers[name] = _start(
                [str(DASK), "worker", address, "--name", name, "--nthreads", "1",
                 "--nworkers", "1", "--no-dashboard", "--local-directory", str(folder)],
                folder / "worker.log", env,
            )  # fmt: skip
            procs.append(workers[name])
        _wait_for_workers(address, 2, tmp_path / "scheduler.log")

        sweep = subprocess.Popen(
            [sys.executable, "-m", "camt.orchestration.cli", "sweep", str(sweep_file), "--out",
             str(out), "--scheduler", address],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT, env=env,
        )  # fmt: skip
        procs.append(sweep)
        results = out / "results.csv"
        deadline = time.monotonic() + 120
        while not (results.exists() and len(results.read_text().splitlines()) >= 2):
            assert sweep.poll() is None, sweep.stdout.read()
            assert time.monotonic() < deadline, "no point finished within 120 s"
            time.sleep(0.05)
        lost = _running_on(address, "wA", timeout=30)
        assert lost, "worker wA never ran a point"
        with open(results) as f:
            finished_before_kill = {r["id"] for r in csv.DictReader(f)}
        _stop(workers["wA"])  # the worker, its nanny and its warm child: gone at once
        assert not lost & finished_before_kill  # wA died while its point was running
        output, _ = sweep.communicate(timeout=180)
        assert sweep.returncode == 0, output[-3000:]
    finally:
        for proc in reversed(procs):
            if proc.poll() is None:
                _stop(proc)

    with open(out / "results.csv") as f:
        rows = list(csv.DictReader(f))
    expected = {point_id(p) for p in load_sweep(sweep_file).points}
    ids = [r["id"] for r in rows]
    assert sorted(ids) == sorted(expected)  # every point exactly once
    assert all(r["status"] == "ok" for r in rows), [(r["status"], r["error"]) for r in rows]
    assert {r["worker"] for r in rows} <= {"wA", "wB"}
    # the point wA was running when it died ran again, on wB
    assert {r["worker"] for r in rows if r["id"] in lost} == {"wB"}


def test_a_sweep_on_a_cluster_with_no_worker_stops_with_a_clear_error(tmp_path, monkeypatch,
                                                                      capsys):  # fmt: skip
    """A scheduler that has no worker (none started, all gone): `camt sweep` gives up after
    NO_WORKERS_TIMEOUT_S with a message naming the scheduler and --resume, and exit 1 —
    before, it waited for a worker forever."""
    from camt.orchestration import cli
    from camt.orchestration.studies import sweep as sweep_module

    if not DASK.exists():
        pytest.skip("the dask command line is not installed")
    (tmp_path / "base.yaml").write_text(BASE)
    (tmp_path / "sweep.yaml").write_text(SWEEP)
    monkeypatch.setattr(sweep_module, "NO_WORKERS_TIMEOUT_S", 3.0)
    monkeypatch.setattr(sweep_module, "WATCH_INTERVAL_S", 0.2)
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    args = [str(DASK), "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"]
    scheduler = _start(args, tmp_path / "scheduler.log", dict(os.environ))
    try:
        _wait_for_workers(address, 0, tmp_path / "scheduler.log")
        t0 = time.monotonic()
        rc = cli.main(["sweep", str(tmp_path / "sweep.yaml"), "--out", str(tmp_path / "out"),
                       "--scheduler", address])  # fmt: skip
        waited = time.monotonic() - t0
    finally:
        _stop(scheduler)
    err = capsys.readouterr().err
    assert rc == 1, err
    assert f"scheduler {address}: no Dask worker for" in err and "--resume" in err, err
    assert "4 point(s) left" in err, err
    assert 3.0 <= waited < 60.0
    # what was computed (nothing) is on disk: the results file with its header
    assert (tmp_path / "out" / "results.csv").read_text().startswith("id,")
