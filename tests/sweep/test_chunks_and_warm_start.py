"""How a sweep hands its points to Dask (issue 18): chunks that shrink towards the end of
the sweep; a warm child that says when it is ready (a worker's plugin waits for it) and
records its rows in an anonymous memory file (memfd), not in a file of the temporary
folder."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from camt.orchestration.scenario.language import load
from camt.orchestration.studies.sweep import MAX_CHUNK, chunk_size, chunk_sizes, run_point

BASE = """\
name: tiny
controller: {parameters: {t_D: 0.05}}
simulation: {step: 1.0e-4, stop_time: 0.6}
initial: {gear: 1, vehicle_speed: 10.0}
driver: {torque_demand: 200.0, shifts: [{at: 0.05, gear: 2}]}
"""
METRICS = ("duration", "peak_jerk")


@pytest.mark.parametrize("n_points", [0, 1, 3, 4, 17, 48, 96, 1000])
@pytest.mark.parametrize("n_workers", [1, 2, 5])
def test_isolated_chunks_cover_every_point_and_shrink_to_single_points(n_points, n_workers):
    sizes = chunk_sizes(n_points, n_workers, "warm")
    assert sum(sizes) == n_points
    assert all(1 <= s <= MAX_CHUNK for s in sizes)
    assert sizes == sorted(sizes, reverse=True)  # the largest first, the smallest last
    left = n_points
    for s in sizes:  # none is more than 1/(2 n_workers) of what was left, but 1
        assert s == 1 or s <= left / (2 * n_workers)
        left -= s
    if n_points >= 2 * n_workers:  # the last tasks are single points
        assert sizes[-n_workers:] == [1] * n_workers
    assert chunk_size(n_points, n_workers, "warm") == (sizes[0] if sizes else 1)


def test_in_process_points_go_one_per_task():
    assert chunk_sizes(96, 2, "none") == [1] * 96
    assert chunk_sizes(4, 2, "warm") == [1] * 4  # test_cluster reads camt-point-ID keys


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
