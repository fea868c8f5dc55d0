"""Sweeps at native speed (issue 18): what a point saves — FMU libraries kept loaded from
point to point, the metrics computed in the warm child, the child started ahead — changes
no result. The reference is the plain path: each point's FMUs loaded afresh
(slaves.KEEP_LOADED off), run in this process, its trace back whole, its figures from it."""

from __future__ import annotations

import functools
import math
import operator

import numpy as np
import pytest
from _tiny_scenario import TINY_BASE as BASE  # 1→2 at 0.05 s, 6000 steps

from camt.orchestration.cosim import master, slaves
from camt.orchestration.running.runner import make_slaves
from camt.orchestration.safety import isolation
from camt.orchestration.studies.sweep import (
    apply,
    load_sweep,
    point_figures,
    point_id,
    read_results,
    run_point,
    run_sweep,
)

# at V_dc = 225 V the plant rejects the controller's voltage mid-run as the back-EMF grows
# (at 47.7 ms; a failed point: its error must come through unchanged too)
SWEEP = """\
name: fast_points
base: base.yaml
parameters:
  controller.t_release: [0.03, 0.06]
  plant.V_dc: [360.0, 225.0]
metrics: [duration, peak_jerk, peak_jerk_lp10, torque_hole_impulse, stage_speed_sync]
"""
#: the columns a run computes (the rest: where and how long it ran)
COMPUTED = ("status", "error", "duration", "peak_jerk", "peak_jerk_lp10", "torque_hole_impulse",
            "stage_speed_sync", "completed", "fault", "voltage_limit_hit", "current_limit_hit",
            "from_gear", "to_gear")  # fmt: skip


def _plain(sweep, values) -> dict:
    """A point the plain way (FMU libraries loaded afresh, the trace in this process)."""
    scenario = apply(sweep.base, values)
    plant, controller = make_slaves(scenario, "fmu")
    result = master.run(scenario, plant, controller)
    if result.error is not None:
        return {"status": "failed", "error": f"{type(result.error).__name__}: {result.error}"}
    return {"status": "ok", "error": "", **point_figures(scenario, result, sweep.shift,
                                                         sweep.metrics)}  # fmt: skip


def _same(row: dict, ref: dict, from_csv: bool) -> None:
    for key in COMPUTED:
        got, want = row.get(key), ref.get(key)
        if key == "error" and want:  # the one-line form of the same message
            assert want.splitlines()[0].strip() in got, (got, want)
            continue
        if from_csv and isinstance(want, bool):
            want = "true" if want else "false"
        elif from_csv and isinstance(want, float):
            got = float(got)
        elif from_csv:  # the CSV's text: "" for a figure a failed point does not have
            want = "" if want is None else str(want)
        if isinstance(want, float) and math.isnan(want):
            assert math.isnan(got)
        else:
            assert got == want, (key, got, want)  # to the last bit


@pytest.mark.integration
def test_fast_points_change_no_result(tmp_path, monkeypatch):
    (tmp_path / "base.yaml").write_text(BASE)
    (tmp_path / "sweep.yaml").write_text(SWEEP)
    sweep = load_sweep(tmp_path / "sweep.yaml")
    monkeypatch.setattr(slaves, "KEEP_LOADED", False)
    reference = {point_id(v): _plain(sweep, v) for v in sweep.points}
    assert sorted(r["status"] for r in reference.values()) == ["failed", "failed", "ok", "ok"]
    assert not slaves._IDLE  # nothing kept: each point loaded its libraries afresh

    # in this process, libraries kept (twice over the points: the second pass reuses them)
    for _ in range(2):
        for values in sweep.points:
            _same(run_point(sweep.base, values, "fmu", 60.0, 0, sweep.metrics, isolation="none"),
                  reference[point_id(values)], from_csv=False)  # fmt: skip
    assert slaves.KEEP_LOADED and slaves._IDLE  # they were kept
    # in a warm child (the figures computed there) and in a fresh one
    isolation.close_warm_children()
    try:
        for kind in ("warm", "cold"):
            for values in sweep.points:
                row = run_point(sweep.base, values, "fmu", 60.0, 0, sweep.metrics, isolation=kind)
                _same(row, reference[point_id(values)], from_csv=False)
    finally:
        isolation.close_warm_children()
    # a whole sweep on two Dask workers, into results.csv
    for kind in ("warm", "none"):
        out = tmp_path / kind
        run_sweep(sweep, out, backend="fmu", workers=2, isolation=kind, quiet=True)
        rows = read_results(out / "results.csv")[1]
        assert sorted(r["id"] for r in rows) == sorted(reference)
        for r in rows:
            _same(r, reference[r["id"]], from_csv=True)


@pytest.mark.integration
def test_a_summary_that_fails_in_the_child_is_the_points_error(tmp_path):
    """The figures computed in the warm child raise: the run succeeded, so the child lives
    on, and the exception comes back as the value (what run_point's row reports)."""
    (tmp_path / "base.yaml").write_text(BASE)
    (tmp_path / "sweep.yaml").write_text(SWEEP)
    scenario = apply(load_sweep(tmp_path / "sweep.yaml").base, {})
    isolation.close_warm_children()
    try:
        # a summary the child can import (a test module is not on its path): 5 / result
        result, value = isolation.summarize_isolated(scenario, operator.truediv)
        assert result.error is None and len(result.trace) == 0  # no rows crossed
        assert isinstance(value, TypeError) and "unsupported operand" in str(value)
        pid = isolation._WARM.child.proc.pid
        later = functools.partial(point_figures, shift=0, metrics=("duration",))
        result, value = isolation.summarize_isolated(scenario, later)
        assert isolation._WARM.child.proc.pid == pid  # the same child ran both
        assert value["from_gear"] == 1 and value["to_gear"] == 2 and value["duration"] > 0
        # without a summary the rows cross whole, as before
        plain = isolation.simulate_isolated(scenario)
        assert plain.trace.shape == (scenario.n_steps + 1, len(master.SIGNALS))
        assert not np.isnan(plain.trace[:, 0]).any()
    finally:
        isolation.close_warm_children()
