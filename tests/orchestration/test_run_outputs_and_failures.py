"""`camt run` end to end: the files it writes, metrics, expectations, and a failing FMU."""

from __future__ import annotations

import json

import numpy as np
import pytest

from camt.orchestration.cli import main
from camt.orchestration.running.runner import read_trace

pytestmark = pytest.mark.integration

SHORT = """\
name: short
controller: {parameters: {t_D: 0.05}}
simulation: {step: 1.0e-4, stop_time: 0.6}
initial: {gear: 1, vehicle_speed: 10.0}
driver:
  torque_demand: 150.0
  shifts: [{at: 0.05, gear: 2}]
expect:
  - {metric: duration, shift: 0, max: 0.6}
"""


def _scenario(tmp_path, text):
    path = tmp_path / "s.yaml"
    path.write_text(text)
    return path


def test_run_writes_traces_metrics_plot_and_manifest(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", str(_scenario(tmp_path, SHORT)), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "1->2" in printed and "us/step" in printed
    trace = read_trace(out / "traces.csv")
    assert next(iter(trace)) == "time" and len(trace["time"]) == 601
    np.testing.assert_allclose(np.diff(trace["time"]), 1e-3, rtol=1e-9)  # 10·step default
    metrics = json.loads((out / "metrics.json").read_text())
    (shift,) = metrics["shifts"]
    assert (shift["from_gear"], shift["to_gear"], shift["completed"]) == (1, 2, True)
    assert set(shift["stages"]) == {"release", "disengage", "speed_sync", "engage", "reinstate"}
    assert shift["stages"]["release"] == pytest.approx(0.05, abs=2e-4)
    assert shift["duration"] == pytest.approx(sum(shift["stages"].values()), abs=5e-4)
    assert shift["peak_jerk_lp10"] < shift["peak_jerk"]
    assert shift["torque_hole_impulse"] > 0 and shift["sync_friction_energy"] >= 0
    assert (out / "speeds_accel_jerk.png").stat().st_size > 10_000
    manifest = json.loads((out / "run.json").read_text())
    assert manifest["steps_done"] == 6000 and manifest["error"] is None
    assert len(manifest["fmus"]["plant"]["sha256"]) == 64 and manifest["fmus"]["plant"]["guid"]


def test_missed_expectation_exits_1(tmp_path, capsys):
    text = SHORT.replace("max: 0.6", "max: 0.1")
    assert (
        main(["run", str(_scenario(tmp_path, text)), "--out", str(tmp_path / "o"), "--quiet"]) == 1
    )
    assert "expectation not met: shift 0: duration" in capsys.readouterr().err


def test_a_failing_fmu_stops_the_run_names_it_and_keeps_the_trace(tmp_path, capsys):
    """The controller believes in a 400 V supply; the plant has 360 V and refuses the step
    once the back-EMF pushes the command past it (at ~1.3 s): Discard from the plant FMU."""
    text = """\
name: overvolt
controller: {parameters: {V_dc: 400.0, max_motor_speed: 790.0}}
simulation: {step: 1.0e-4, stop_time: 3.0}
initial: {gear: 1, vehicle_speed: 10.0}
driver: {torque_demand: 200.0}
"""
    out = tmp_path / "o"
    assert main(["run", str(_scenario(tmp_path, text)), "--out", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "plant: doStep at t = " in err and "Discard" in err
    assert "exceeds the supply" in err  # the FMU's own log message is passed on
    trace = read_trace(out / "traces.csv")
    t_fail = trace["time"][-1]
    assert 0.5 < t_fail < 3.0
    assert np.all(np.isfinite(trace["vehicle_speed"]))
    manifest = json.loads((out / "run.json").read_text())
    assert manifest["steps_done"] < manifest["steps"] and "exceeds the supply" in manifest["error"]

    def refuse(constant):
        raise ValueError(f"not JSON: {constant}")

    # a failed run's metrics are strict JSON too (null, never NaN; issue 19 item 4)
    json.loads((out / "metrics.json").read_text(), parse_constant=refuse)


def test_compare_reports_and_exits(tmp_path, capsys):
    out = tmp_path / "a"
    assert main(["run", str(_scenario(tmp_path, SHORT)), "--out", str(out), "--quiet"]) == 0
    a = out / "traces.csv"
    assert main(["compare", str(a), str(a)]) == 0
    text = a.read_text().splitlines()
    header, rows = text[0], text[1:]
    names = header.split(",")
    k = names.index("vehicle_speed")
    row = rows[300].split(",")
    row[k] = repr(float(row[k]) * (1 + 1e-6))
    rows[300] = ",".join(row)
    b = tmp_path / "b.csv"
    b.write_text("\n".join([header, *rows]) + "\n")
    capsys.readouterr()
    assert main(["compare", str(a), str(b)]) == 1
    printed = capsys.readouterr()
    assert "vehicle_speed" in printed.err
    line = next(ln for ln in printed.out.splitlines() if ln.startswith("vehicle_speed"))
    assert "NO" in line and "0.3000" in line  # row 300 at 1 ms: t = 0.3 s


def test_threshold_request_and_grade_over_distance(tmp_path):
    """A shift requested when vehicle_speed crosses 11 m/s, on a grade table over distance."""
    text = """\
name: threshold
controller: {parameters: {t_D: 0.05}}
simulation: {step: 1.0e-4, stop_time: 0.8}
initial: {gear: 1, vehicle_speed: 10.0}
driver:
  torque_demand: 200.0
  shifts: [{when: {signal: vehicle_speed, above: 11.0}, gear: 2}]
road:
  grade: {over: distance, table: [[0.0, 0.0], [2.0, 0.0], [3.0, 0.05]]}
record: {interval: 1.0e-4}
"""
    out = tmp_path / "o"
    assert main(["run", str(_scenario(tmp_path, text)), "--out", str(out), "--quiet"]) == 0
    t = read_trace(out / "traces.csv")
    first_request = np.flatnonzero(t["gear_request"] == 2)[0]
    assert t["vehicle_speed"][first_request] > 11.0 > t["vehicle_speed"][first_request - 2]
    x, grade = t["vehicle_position"], t["road_grade"]
    beyond = x > 3.0 + 0.05  # grade is evaluated at the start of each step: one step behind
    assert np.all(grade[beyond] == 0.05) and np.all(grade[x < 2.0] == 0.0)
    metrics = json.loads((out / "metrics.json").read_text())
    assert [s["to_gear"] for s in metrics["shifts"]] == [2]


def test_convergence_study_runs_and_reports_orders(tmp_path, capsys):
    path = _scenario(tmp_path, SHORT)
    out = tmp_path / "conv"
    assert main(["convergence", str(path), "--stop", "0.2", "--levels", "2", "--fine", "4",
                 "--out", str(out)]) == 0  # fmt: skip
    printed = capsys.readouterr().out
    assert "order" in printed and "vehicle_speed" in printed
    result = json.loads((out / "convergence.json").read_text())
    assert len(result["steps"]) == 2 and all(len(e) == 2 for e in result["errors"].values())
    assert all(np.isfinite(e).all() for e in result["errors"].values())
    assert (out / "convergence.png").stat().st_size > 5000
