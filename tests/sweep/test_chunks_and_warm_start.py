"""How a sweep hands its points to Dask (issue 18): chunks that shrink towards the end of
the sweep; a warm child that says when it is ready (a worker's plugin waits for it) and
records its rows in an anonymous memory file (memfd), not in a file of the temporary
folder."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from _tiny_scenario import TINY_BASE as BASE

from camt.orchestration.scenario.language import load
from camt.orchestration.studies.sweep import MAX_CHUNK, chunk_size, chunk_sizes, run_point

METRICS = ("duration", "peak_jerk")


@pytest.mark.parametrize("n_points", [0, 1, 3, 4, 17, 48, 96, 1000])
@pytest.mark.parametrize("n_workers", [1, 2, 5])
def test_isolated_chunks_cover_every_point_and_shrink_to_single_points(n_points, n_workers):
    sizes = chunk_sizes(n_points, n_workers)
    assert sum(sizes) == n_points
    assert all(1 <= s <= MAX_CHUNK for s in sizes)
    assert sizes == sorted(sizes, reverse=True)  # the largest first, the smallest last
    left = n_points
    for s in sizes:  # none is more than 1/(2 n_workers) of what was left, but 1
        assert s == 1 or s <= left / (2 * n_workers)
        left -= s
    if n_points >= 2 * n_workers:  # the last tasks are single points
        assert sizes[-n_workers:] == [1] * n_workers
    assert chunk_size(n_points, n_workers) == (sizes[0] if sizes else 1)


def test_a_small_sweep_goes_one_point_per_task():
    assert chunk_sizes(4, 2) == [1] * 4  # test_cluster reads camt-point-ID keys


def test_a_warm_child_says_when_it_is_ready_and_records_into_a_memfd(tmp_path, monkeypatch):
    from camt.orchestration.safety import isolation

    monkeypatch.setenv("TMPDIR", str(tmp_path))
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))
    (tmp_path / "base.yaml").write_text(BASE)
    base = load(tmp_path / "base.yaml")
    isolation.close_warm_children()
    try:
        isolation.prestart_warm_child(wait_s=60.0)
        child = isolation._SPARE[-1]
        assert child.ready and child.alive()
        assert child.trace_fd is not None, "no memfd on this system"
        row = run_point(base, {}, "fmu", 60.0, 0, METRICS)
        assert row["status"] == "ok", row
        assert isolation._WARM.child is child  # the started child ran the point
        target = os.readlink(f"/proc/{child.proc.pid}/fd/{child.trace_fd}")
        assert target.startswith("/memfd:camt-warm-rows")  # the child's rows, no file
        assert not (child.folder / "trace").exists()
        # a child not waited for: its READY byte is read by the watchdog, then the point's
        isolation.close_warm_children()
        cold = run_point(base, {}, "fmu", 60.0, 0, METRICS, isolation="cold")
        again = run_point(base, {}, "fmu", 60.0, 0, METRICS)
        assert not isolation._WARM.child.ready
        for r in (row, cold, again):
            r.pop("wall_s")
        assert again == row == cold
    finally:
        isolation.close_warm_children()
    assert not [p for p in Path(tmp_path).iterdir() if p.name.startswith("camt-")]


def test_a_sweep_reports_its_workers_cpu_and_tasks(tmp_path):
    """SweepOutcome: the workers' CPU over the points (with their children) and the tasks."""
    from camt.orchestration.studies.sweep import load_sweep, run_sweep, worker_cpu_s

    (tmp_path / "base.yaml").write_text(BASE)
    (tmp_path / "sweep.yaml").write_text(
        "name: cpu_sweep\nbase: base.yaml\nparameters:\n  controller.t_release: [0.03, 0.05]\n"
    )
    outcome = run_sweep(load_sweep(tmp_path / "sweep.yaml"), tmp_path / "out",
                        backend="monolithic", workers=2)  # fmt: skip
    assert (outcome.ran, outcome.failed, outcome.tasks) == (2, 0, 2)
    assert 0.0 < outcome.workers_cpu_s < 60.0
    assert worker_cpu_s() > 0.0


CRASHING = '''

import ctypes as _ctypes


class CrashingController(ShiftController):
    """The project's controller, but with t_release = 0.0666 s it segfaults at t = 0.03 s."""

    def _step(self, t, h):
        if abs(self.t_release - 0.0666) < 1e-12 and t >= 0.03:
            _ctypes.string_at(0)
        super()._step(t, h)
'''

SWEEP_RUN = """
import json, sys
from pathlib import Path
from camt.orchestration.studies.sweep import load_sweep, run_sweep
folder = Path(sys.argv[1])
o = run_sweep(load_sweep(folder / "sweep.yaml"), folder / "out", backend="fmu", workers=1,
              isolation="none", quiet=True)
print(json.dumps({"ran": o.ran, "failed": o.failed, "tasks": o.tasks}))
"""


@pytest.mark.integration
def test_a_point_that_crashes_its_worker_in_a_chunk_is_the_only_one_lost(
    tmp_path, controller_variant_fmu
):
    """In-process points go in chunks too: the point whose FMU kills the worker takes its
    chunk down (twice: the scheduler's retry), then the chunk's points run one by one, so
    that exactly that point is a "worker lost" row and the others are ok."""
    import subprocess
    import sys

    from camt.orchestration.studies.sweep import point_id
    from camt.orchestration.studies.sweep_results import read_results

    fmu = controller_variant_fmu(tmp_path, "CrashingController", "crashing_controller", CRASHING)
    (tmp_path / "base.yaml").write_text(
        BASE.replace("controller: {", f"controller: {{fmu: {fmu}, ")
    )
    (tmp_path / "sweep.yaml").write_text(
        "name: crash_sweep\nbase: base.yaml\nparameters:\n"
        "  controller.t_release: [0.03, 0.0666, 0.05, 0.04, 0.06, 0.07]\n"
        "metrics: [duration]\ntimeout: 60.0\n"
    )
    assert chunk_sizes(6, 1)[0] == 3  # the crashing point is in the first chunk of three
    # in a child process with a deadline: this sweep used to hang in 1 run of 3 (the
    # LocalCluster closed the nanny of a worker caught mid-restart: DASK_CONFIG's
    # lost-worker-timeout, _WorkerWatch); a hang must fail, not stall
    proc = subprocess.run([sys.executable, "-c", SWEEP_RUN, str(tmp_path)], capture_output=True,
                          text=True, timeout=300, cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    outcome = json.loads(proc.stdout.strip().splitlines()[-1])
    rows = {r["id"]: r for r in read_results(tmp_path / "out" / "results.csv")[1]}
    assert (outcome["ran"], outcome["failed"]) == (6, 1) and len(rows) == 6
    crashed = point_id({"controller.t_release": 0.0666})
    assert rows[crashed]["status"] == "failed" and "worker lost" in rows[crashed]["error"]
    assert all(r["status"] == "ok" for i, r in rows.items() if i != crashed), rows
    assert outcome["tasks"] == 4 + 3  # the chunks, then the lost chunk's points one by one


class _FakeCluster:
    def __init__(self, n: int) -> None:
        self.workers = {f"w{i}": object() for i in range(n)}
        self.scaled: list[int] = []

    def scale(self, n: int) -> None:
        self.scaled.append(n)


class _FakeClient:
    def __init__(self, workers: dict) -> None:
        self.workers = workers

    def scheduler_info(self) -> dict:
        return {"workers": self.workers}


def test_the_watch_reopens_the_workers_its_cluster_closed(monkeypatch):
    from camt.orchestration.studies import sweep

    clock = [100.0]
    monkeypatch.setattr(sweep.time, "monotonic", lambda: clock[0])
    cluster = _FakeCluster(1)  # of 2: the LocalCluster closed one worker's nanny
    watch = sweep._WorkerWatch(_FakeClient({"tcp://a": {}}), cluster, 2, 60.0, "here",
                               lambda: 5)  # fmt: skip
    watch()
    assert cluster.scaled == []  # not before WATCH_INTERVAL_S
    clock[0] += sweep.WATCH_INTERVAL_S
    watch()
    assert cluster.scaled == [2]
    cluster.workers["w1"] = object()
    clock[0] += sweep.WATCH_INTERVAL_S
    watch()
    assert cluster.scaled == [2]  # all there: nothing more to open


def test_the_watch_gives_up_after_the_timeout_without_a_worker(monkeypatch):
    from camt.orchestration.studies import sweep

    clock = [100.0]
    monkeypatch.setattr(sweep.time, "monotonic", lambda: clock[0])
    client = _FakeClient({})
    watch = sweep._WorkerWatch(client, None, 2, 30.0, "scheduler tcp://x:1", lambda: 7)
    for _ in range(15):  # 30 s of checks with no worker: still waiting
        clock[0] += sweep.WATCH_INTERVAL_S
        watch()
    client.workers = {"tcp://a": {}}  # a worker came back: the clock starts again
    clock[0] += sweep.WATCH_INTERVAL_S
    watch()
    client.workers = {}
    for _ in range(15):
        clock[0] += sweep.WATCH_INTERVAL_S
        watch()
    clock[0] += sweep.WATCH_INTERVAL_S
    with pytest.raises(sweep.NoWorkersError, match=r"scheduler tcp://x:1: no Dask worker for "
                       r"32 s with 7 point\(s\) left.*--resume"):  # fmt: skip
        watch()
