"""camt sweep (issue 9): sweep files, sampling, points on a 2-worker Dask LocalCluster equal
to the same points run one by one, failed points recorded, resume, the report."""

from __future__ import annotations

import csv
import math
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from _tiny_scenario import TINY_BASE as BASE  # 1→2 at 0.05 s, 6000 steps
from scipy.stats import qmc

from camt.orchestration.cli import main
from camt.orchestration.scenario.language import ScenarioError
from camt.orchestration.studies.sweep import (
    apply,
    load_sweep,
    point_id,
    run_point,
    run_points_locally,
    run_sweep,
    unit_sample,
)
from camt.orchestration.studies.sweep_report import pareto_front, ranks, spearman
from camt.orchestration.studies.sweep_results import read_results

# 4 points: two release durations × two supply voltages; at V_dc = 225 V the plant rejects
# the controller's voltage mid-run as the back-EMF grows (the controller still limits to
# 360 V)
SWEEP = """\
name: tiny_sweep
base: base.yaml
parameters:
  controller.t_release: [0.03, 0.06]
  plant.V_dc: [360.0, 225.0]
metrics: [duration, peak_jerk, peak_jerk_lp10]
constraints:
  - {metric: peak_jerk, max: 1000.0}
"""


def _write(folder: Path, sweep: str = SWEEP) -> Path:
    (folder / "base.yaml").write_text(BASE)
    path = folder / "sweep.yaml"
    path.write_text(sweep)
    return path


def _rows(out: Path) -> list[dict]:
    return read_results(out / "results.csv")[1]


def test_dask_sweep_equals_points_one_by_one_records_failures_and_resumes(tmp_path):
    sweep = load_sweep(_write(tmp_path))
    assert len(sweep.points) == 4
    out = tmp_path / "out"
    outcome = run_sweep(sweep, out, backend="monolithic", workers=2)
    assert (outcome.ran, outcome.failed, outcome.workers) == (4, 2, 2)
    rows = {r["id"]: r for r in _rows(out)}
    assert len(rows) == 4
    for ref in run_points_locally(sweep, "monolithic"):
        row = rows[ref["id"]]
        assert row["status"] == ref["status"]
        if ref["status"] == "ok":
            for m in sweep.metrics:  # the same numbers as one by one, to the last bit
                assert float(row[m]) == ref[m]
            assert row["feasible"] == "true"
        else:
            assert "exceeds the supply" in row["error"] and "V_dc = 225" in row["error"]
            assert row["status"] == "failed" and row["feasible"] == ""
    for name in ("pareto.png", "pareto.csv", "sensitivity.csv", "summary.md", "sweep.json"):
        assert (out / name).is_file(), name
    with open(out / "pareto.csv") as f:
        front = list(csv.DictReader(f))
    assert 1 <= len(front) <= 2 and all(r["status"] == "ok" for r in front)

    # without --resume an existing results.csv is refused
    with pytest.raises(ScenarioError, match="--resume"):
        run_sweep(sweep, out, backend="monolithic", workers=2)

    # a killed run: two points finished, the third row cut short while being written
    lines = (out / "results.csv").read_text().splitlines(keepends=True)
    (out / "results.csv").write_text("".join(lines[:3]) + lines[3][:20])
    kept = {r["id"] for r in _rows(out)}
    assert len(kept) == 2
    again = run_sweep(sweep, out, backend="monolithic", workers=2, resume=True)
    assert (again.skipped, again.ran) == (2, 2)
    after = _rows(out)
    assert sorted(r["id"] for r in after) == sorted(rows)  # each point once, nothing lost
    # everything done: nothing is run (no cluster started)
    done = run_sweep(sweep, out, backend="monolithic", resume=True)
    assert (done.skipped, done.ran) == (4, 0)


@pytest.mark.integration
def test_fmu_backend_on_dask_workers(tmp_path):
    """The FMUs are delivered to the workers and extracted once each; the rows equal the
    monolithic backend's (the FMUs wrap the same objects)."""
    sweep = load_sweep(_write(tmp_path, SWEEP.replace("[360.0, 225.0]", "[360.0]")))
    out = tmp_path / "fmu"
    outcome = run_sweep(sweep, out, backend="fmu", workers=2)
    assert (outcome.ran, outcome.failed) == (2, 0)
    ref = {r["id"]: r for r in run_points_locally(sweep, "monolithic")}
    for row in _rows(out):
        for m in sweep.metrics:
            assert float(row[m]) == pytest.approx(ref[row["id"]][m], rel=1e-12)


def test_timeout_and_errors_are_rows_not_exceptions(tmp_path):
    sweep = load_sweep(_write(tmp_path))
    row = run_point(sweep.base, sweep.points[0], "monolithic", 1e-9, 0, sweep.metrics)
    assert row["status"] == "timeout" and "timeout after" in row["error"]
    row = run_point(sweep.base, sweep.points[0], "monolithic", 60.0, 3, sweep.metrics)
    assert row["status"] == "failed" and "shift 3" in row["error"]


def test_sobol_fills_the_cube_more_evenly_than_lhs(tmp_path):
    """A scrambled Sobol' sample of 2^m points: reproducible from its seed, in [0, 1)^d, and of
    lower discrepancy than a Latin hypercube of the same size (its reason to exist); a sweep
    file with `method: sobol` gets those points on its ranges."""
    u = unit_sample("sobol", 64, 3, 5)
    assert ((u >= 0) & (u < 1)).all() and (unit_sample("sobol", 64, 3, 5) == u).all()
    for j in range(3):  # balanced: every 1/64 slice of each axis holds one point (a (0,m,s)-net)
        assert sorted(np.floor(u[:, j] * 64).astype(int)) == list(range(64))
    sobol = np.median([qmc.discrepancy(unit_sample("sobol", 64, 3, s)) for s in range(20)])
    lhs = np.median([qmc.discrepancy(unit_sample("lhs", 64, 3, s)) for s in range(20)])
    assert sobol < 0.5 * lhs, (sobol, lhs)
    text = SWEEP.split("parameters:")[0].replace("name: tiny_sweep", "name: sobol")
    text += "sample: {method: sobol, n: 8, seed: 3}\nparameters:\n"
    text += "  controller.t_release: {range: [0.02, 0.3]}\n"
    sweep = load_sweep(_write(tmp_path, text))
    t = sorted(p["controller.t_release"] for p in sweep.points)
    expected = sorted(0.02 + 0.28 * unit_sample("sobol", 8, 1, 3)[:, 0])
    assert np.allclose(t, expected, rtol=0, atol=1e-15) and sweep.method == "sobol"


def test_lhs_is_reproducible_and_stratified(tmp_path):
    text = SWEEP.split("parameters:")[0].replace("name: tiny_sweep", "name: lhs")
    text += textwrap.dedent("""\
        sample: {method: lhs, n: 10, seed: 7}
        parameters:
          controller.t_release: {range: [0.02, 0.3]}
          plant.M: {range: [1200.0, 2400.0], log: true}
          gears: {values: [[1, 2], [2, 3]]}
        """)
    a = load_sweep(_write(tmp_path, text))
    b = load_sweep(tmp_path / "sweep.yaml")
    assert a.points == b.points and len(a.points) == 10
    assert [point_id(p) for p in a.points] == [point_id(p) for p in b.points]
    c = load_sweep(_write(tmp_path, text.replace("seed: 7", "seed: 8")))
    assert a.points != c.points
    t = np.array([p["controller.t_release"] for p in a.points])
    strata = np.floor((t - 0.02) / 0.28 * 10).astype(int)
    assert sorted(strata) == list(range(10))  # one point in each tenth of the range
    assert sum(p["gears"] == (1, 2) for p in a.points) == 5
    u = unit_sample("lhs", 50, 3, 1)
    assert ((u >= 0) & (u < 1)).all()
    for j in range(3):
        assert sorted(np.floor(u[:, j] * 50).astype(int)) == list(range(50))
    assert (unit_sample("lhs", 50, 3, 1) == u).all() and not (
        unit_sample("lhs", 50, 3, 2) == u
    ).all()
    s = apply(a.base, a.points[0])
    assert s.initial_gear == a.points[0]["gears"][0]
    assert s.shifts[0].gear == a.points[0]["gears"][1]
    assert s.plant.parameters["M"] == a.points[0]["plant.M"]


BAD = [
    ("parameters:\n  controller.t_relase: [0.1]\n", "parameters.controller.t_relase", "t_release"),
    ("parameters:\n  motor.R: [0.1]\n", "parameters.motor.R", "unknown parameter address"),
    ("parameters:\n  controller.t_D: 0.1\n", "parameters.controller.t_D", "fixed value"),
    (
        "parameters:\n  controller.t_D: {range: [0.1, 0.2]}\n",
        "parameters.controller.t_D.n",
        "required",
    ),
    ("parameters:\n  controller.t_D: {range: [0.2, 0.1], n: 3}\n", "range", "low < high"),
    ("parameters:\n  controller.t_D: [1e-3]\n", "values[0]", "1.0e-3"),
    ("parameters:\n  controller.t_D: [0.1]\nmetrics: [jerk]\n", "metrics[0]", "peak_jerk"),
    ("parameters:\n  gears: {values: [[1, 1]]}\n", "gears.values[0]", "two different gears"),
    ("parameters:\n  road.grade: [0.9]\n", "road.grade.values[0]", "0.5 rad"),
    (
        "sample: {method: lhs, n: 4}\nparameters:\n  controller.t_D: {range: [0.1, 0.2]}\n",
        "sample.seed",
        "required",
    ),
    (
        "sample: {method: halton}\nparameters:\n  controller.t_D: [0.1]\n",
        "sample.method",
        "grid, lhs, sobol",
    ),
    (
        "sample: {method: sobol, n: 12, seed: 1}\n"
        "parameters:\n  controller.t_D: {range: [0.1, 0.2]}\n",
        "sample.n",
        "n = 8 or 16",
    ),
    (
        "parameters:\n  controller.t_D: [0.1]\nconstraints: [{metric: peak_jerk}]\n",
        "constraints[0]",
        "'min', 'max'",
    ),
    ("parameters:\n  controller.t_D: [0.1]\ntimeout: 0.0\n", "timeout", "> 0"),
    ("parameters:\n  controller.t_D: [0.1]\ncolour: red\n", "colour", "unknown key"),
    ("parameters: {}\n", "parameters", "at least one"),
    (
        "parameters:\n  controller.t_D: {range: [0.1, 0.2], n: 1000}\n"
        "  controller.t_release: {range: [0.1, 0.2], n: 1000}\n",
        "parameters",
        "more than 100000",
    ),
    (
        "sample: {method: lhs, n: 10000000, seed: 1}\n"
        "parameters:\n  controller.t_D: {range: [0.1, 0.2]}\n",
        "sample.n",
        "out of range",
    ),
    ("description: 1e-3\nparameters:\n  controller.t_D: [0.1]\n", "description", "1.0e-3"),
]


@pytest.mark.parametrize("name", ["../../escape", "a/b", "..", ""])
def test_sweep_name_is_one_plain_name(tmp_path, name):
    path = _write(
        tmp_path, f"name: '{name}'\nbase: base.yaml\nparameters: {{controller.t_D: [0.1]}}\n"
    )
    with pytest.raises(ScenarioError) as err:
        load_sweep(path)
    assert "name" in err.value.where and "out/NAME" in err.value.message


@pytest.mark.parametrize(("body", "where", "message"), BAD)
def test_sweep_file_errors_name_the_key(tmp_path, body, where, message):
    path = _write(tmp_path, "name: bad\nbase: base.yaml\n" + body)
    with pytest.raises(ScenarioError) as err:
        load_sweep(path)
    assert str(path) in err.value.where and where in err.value.where
    assert message in err.value.message


def test_missing_base_and_cli_exit_code(tmp_path, capsys):
    path = tmp_path / "s.yaml"
    path.write_text("name: s\nbase: nope.yaml\nparameters: {controller.t_D: [0.1]}\n")
    with pytest.raises(ScenarioError, match="no such scenario file"):
        load_sweep(path)
    assert main(["sweep", str(path), "--backend", "monolithic"]) == 2
    assert "camt sweep:" in capsys.readouterr().err


def test_pareto_front_and_rank_correlation():
    x = np.array([1.0, 2.0, 3.0, 1.5, 2.5, 1.0])
    y = np.array([5.0, 3.0, 1.0, 6.0, 3.5, 6.0])
    assert list(pareto_front(x, y)) == [0, 1, 2]
    assert list(ranks(np.array([3.0, 1.0, 3.0, 2.0]))) == [3.5, 1.0, 3.5, 2.0]
    t = np.linspace(0.02, 0.4, 20)
    assert spearman(t, 1.0 / t**2) == pytest.approx(-1.0)  # monotone, far from linear
    assert spearman(t, np.ones_like(t)) != spearman(t, np.ones_like(t))  # constant: nan
    assert math.isnan(spearman(t[:2], t[:2]))


def test_shipped_example_sweep_loads():
    path = Path(__file__).resolve().parents[2] / "scenarios" / "sweeps"
    files = sorted(path.glob("*sweep*.yaml"))
    assert files
    for f in files:
        s = load_sweep(f)
        assert s.points and s.base.path.is_file()


def test_the_report_module_does_not_import_the_sweep_runner():
    """sweep imports sweep_report to write its report; sweep_report reads results through
    sweep_results and names Sweep only for type checking: no import circle (issue 16)."""
    code = ("import sys, camt.orchestration.studies.sweep_report; "
            "print('camt.orchestration.studies.sweep' in sys.modules)")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
