"""Shift metrics (issue 16 item 1, PHYSICS.md §8) against the trace they are computed from,
and the rows and exit codes of shifts that do not complete (issue 16 item 2, issue 19
item 4)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from camt.orchestration.cli import main
from camt.orchestration.cosim.master import SIGNALS
from camt.orchestration.cosim.master import run as master_run
from camt.orchestration.metrics.comfort import wd_analog_response, weighted_acceleration
from camt.orchestration.metrics.shift import SETTLE_FRACTION, SETTLE_MIN, lowpass_10hz
from camt.orchestration.running.runner import read_trace
from camt.plant.energy import FLOWS

pytestmark = pytest.mark.integration

# a fast release and reinstatement: the driveline rings after the shift (PHYSICS.md §8). On
# the kinematic engagement model and without issue 15's controller policies: the anti-jerk
# (on by default) damps the very ringing this scenario is for, and the force model's cone
# slips for several steps at the engagement slip, where this one acts for less than a step
RINGING = """\
name: ringing
plant: {parameters: {engagement_model: 0}}
controller: {parameters: {t_release: 0.02, t_speed: 0.1, t_reinstate: 0.02, anti_jerk_gain: 0.0,
                          disengage_torque: 0.0, block_detect_time: 0.0, engage_slip: 0.0}}
simulation: {step: 1.0e-4, stop_time: 1.2}
initial: {gear: 1, vehicle_speed: 10.0}
driver:
  torque_demand: 200.0
  shifts: [{at: 0.05, gear: 2}]
record: {interval: 1.0e-4}
"""


def _scenario(tmp_path, text, name="s.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def _strict_json(path):
    def refuse(constant):
        raise ValueError(f"not JSON: {constant}")

    return json.loads(path.read_text(), parse_constant=refuse)


def _run(tmp_path, text, *extra, name="s.yaml"):
    out = tmp_path / name.replace(".yaml", "")
    code = main(["run", str(_scenario(tmp_path, text, name)), "--out", str(out), *extra])
    return code, out


def test_wd_weighting_matches_iso_2631_table():
    # ISO 2631-1:1997 Table 3, W_d (x1000): 0.5 Hz 853, 1 Hz 1011, 2 Hz 890, 4 Hz 512,
    # 16 Hz 125, 31.5 Hz 63.2
    table = {0.5: 0.853, 1.0: 1.011, 2.0: 0.890, 4.0: 0.512, 16.0: 0.125, 31.5: 0.0632}
    got = wd_analog_response(np.array(list(table)))
    np.testing.assert_allclose(got, list(table.values()), rtol=6e-3)


def test_window_covers_the_ringing_and_metrics_match_the_trace(tmp_path, capsys):
    code, out = _run(tmp_path, RINGING)
    assert code == 0
    printed = capsys.readouterr().out
    assert "VDV" in printed and "settle" in printed
    t = read_trace(out / "traces.csv")
    (s,) = _strict_json(out / "metrics.json")["shifts"]
    assert s["outcome"] == "completed" and s["settled"] is True
    assert s["window_end"] >= s["t_end"] + SETTLE_MIN - 1e-9
    window = (t["time"] >= s["t_start"] - 1e-12) & (t["time"] <= s["window_end"] + 1e-12)
    jerk = np.abs(t["vehicle_jerk"])
    assert s["peak_jerk"] == np.max(jerk[window])
    # the ringing after reinstatement is inside: the old window (to t_end) missed the peak
    shift_only = (t["time"] >= s["t_start"]) & (t["time"] <= s["t_end"])
    assert s["t_peak_jerk"] > s["t_end"] and np.max(jerk[shift_only]) < s["peak_jerk"]
    lp = np.abs(lowpass_10hz(t["time"], t["vehicle_jerk"]))
    assert s["peak_jerk_lp10"] == pytest.approx(np.max(lp[window]), rel=1e-12)
    settled = t["time"] >= s["window_end"]
    assert np.all(lp[settled] < SETTLE_FRACTION * s["peak_jerk_lp10"])
    assert s["exceeds_jerk_bar"] is (s["peak_jerk_lp10"] > 10.0)
    acc = t["vehicle_acceleration"][window]
    assert (s["min_acceleration"], s["max_acceleration"]) == (acc.min(), acc.max())
    # comfort: rms, VDV and the 1 s running rms by plain sums over the weighted trace
    a_w = weighted_acceleration(t["time"], t["vehicle_acceleration"])
    dt = 1e-4
    seg = a_w[window]
    span = s["window_end"] - s["t_start"]
    assert s["a_w_rms"] == pytest.approx(math.sqrt(np.sum(seg[:-1] ** 2) * dt / span), rel=2e-3)
    assert s["vdv"] == pytest.approx((np.sum(seg[:-1] ** 4) * dt) ** 0.25, rel=2e-3)
    running = np.sqrt(np.convolve(a_w**2, np.ones(10_000), "full")[: len(a_w)] * dt)
    assert s["mtvv"] == pytest.approx(np.max(running[window]), rel=2e-3)
    assert 0 < s["a_w_rms"] < s["mtvv"] * math.sqrt(1.0 / span)
    assert s["torque_hole_impulse"] > 0 and 0 < s["torque_hole_duration"] < s["duration"]
    # the sleeve reaches the cone after the speed phase: slip at contact below the tolerance
    assert s["t_cone_contact"] > s["t_start"] + 0.02 + 0.1
    assert 0 <= s["engagement_slip"] < 2.0
    units = _strict_json(out / "metrics.json")["units"]
    assert units["vdv"] == "m/s1.75" and units["peak_jerk"] == "m/s3"


def test_regenerative_shift_has_a_positive_torque_hole(tmp_path):
    text = RINGING.replace("torque_demand: 200.0", "torque_demand: -100.0").replace(
        "vehicle_speed: 10.0", "vehicle_speed: 12.0"
    )
    code, out = _run(tmp_path, text, "--backend", "monolithic", "--quiet")
    assert code == 0
    (s,) = _strict_json(out / "metrics.json")["shifts"]
    assert s["completed"] and s["torque_hole_impulse"] > 0 and s["torque_hole_duration"] > 0


def test_current_limit_flag_comes_from_the_controllers_clamp(tmp_path):
    """A 2->1 downshift with a 40 ms speed phase asks for more than KT*I_max: the speed loop
    saturates; the measured current stays a hair below I_max (the old flag missed it)."""
    text = """\
name: limited
controller: {parameters: {t_release: 0.05, t_speed: 0.04, t_reinstate: 0.05}}
simulation: {step: 1.0e-4, stop_time: 0.8}
initial: {gear: 2, vehicle_speed: 12.0}
driver:
  torque_demand: 100.0
  shifts: [{at: 0.05, gear: 1}]
record: {interval: 1.0e-4}
"""
    code, out = _run(tmp_path, text, "--backend", "monolithic", "--quiet")
    assert code == 0
    (s,) = _strict_json(out / "metrics.json")["shifts"]
    t = read_trace(out / "traces.csv")
    window = (t["time"] >= s["t_start"]) & (t["time"] <= s["window_end"])
    assert np.max(np.abs(t["torque_reference"][window])) == 0.5 * 600.0  # KT·I_max exactly
    assert s["current_limit_hit"] is True
    assert np.max(np.abs(t["motor_current"][window])) < 600.0


def test_controller_fault_names_its_reason_and_leaves_strict_json(tmp_path, capsys):
    """Stage 2 times out (disengage_timeout far below the ~0.2 s the sleeve needs): the
    ShiftController.fmu faults; its reason is the controller's own event."""
    text = RINGING.replace("engage_slip: 0.0}", "engage_slip: 0.0, disengage_timeout: 0.01}")
    assert text != RINGING
    code, out = _run(tmp_path, text)
    assert code == 1
    captured = capsys.readouterr()
    assert "FAULT: disengage" in captured.out and "timeout" in captured.out.lower()
    assert "shift 0 (1->2) did not complete: fault: disengage" in captured.err
    m = _strict_json(out / "metrics.json")
    (s,) = m["shifts"]
    assert (s["to_gear"], s["outcome"], s["completed"]) == (2, "fault", False)
    assert s["duration"] is None and "did not complete" in s["unavailable"]["duration"]
    assert m["summary"]["not_completed"][0]["to_gear"] == 2
    assert any("did not complete" in f for f in m["expectations_failed"])
    # the same fault, intended: exit 0, and still reported
    allowed = text + "expect:\n  - {shift: 0, outcome: fault}\n"
    code, out = _run(tmp_path, allowed, "--quiet", name="allowed.yaml")
    assert code == 0
    assert "did not complete (expected): fault: disengage" in capsys.readouterr().err


def test_refused_and_never_triggered_requests_are_rows_and_exit_1(tmp_path, capsys):
    text = """\
name: requests
controller: {parameters: {t_D: 0.05, max_motor_speed: 300.0}}
simulation: {step: 1.0e-4, stop_time: 0.3}
initial: {gear: 2, vehicle_speed: 10.0}
driver:
  torque_demand: 100.0
  shifts:
    - {at: 0.05, gear: 1}
    - {when: {signal: vehicle_speed, above: 10.6}, gear: 3}
"""
    code, out = _run(tmp_path, text, "--backend", "monolithic", "--quiet")
    assert code == 1
    m = _strict_json(out / "metrics.json")
    outcomes = [(s["from_gear"], s["to_gear"], s["outcome"]) for s in m["shifts"]]
    assert outcomes == [(2, 1, "refused"), (2, 3, "not_triggered")]
    refused, never = m["shifts"]
    assert "rejected" in refused["reason"] and "max_motor_speed" in refused["reason"]
    assert "vehicle_speed never went above 10.6" in never["reason"]
    err = capsys.readouterr().err
    assert "refused" in err and "not_triggered" in err


@pytest.mark.parametrize(
    ("change", "where", "message"),
    [
        (("t_D: 0.05", "t_D: 300"), "controller.parameters.t_release",
         "durations are in seconds; for 300 ms write 0.3"),
        (("step: 1.0e-4", "step: 1.0e-2"), "simulation.step", "write step <= 0.00015"),
        (("gear: 2}]\n", "gear: 2}]\nroad: {grade: 0.45}\n"), "road.grade",
         "48 % grade, beyond ±45 %"),
        (("t_D: 0.05", "t_D: 0.0005"), "controller.parameters.t_release",
         "the stage profile needs at least 10"),
        (("at: 0.05", "at: 0.6"), "driver.shifts[0]", "write at < 0.6"),
        (("{at: 0.05, gear: 2}", "{when: {signal: vehicle_speed, above: 60.0}, gear: 2}"),
         "driver.shifts[0].when", "cannot go above 60 m/s"),
    ],
)  # fmt: skip
def test_implausible_values_exit_2_with_what_to_write(tmp_path, capsys, change, where, message):
    base = """\
name: p
controller: {parameters: {t_D: 0.05}}
simulation: {step: 1.0e-4, stop_time: 0.6}
initial: {gear: 1, vehicle_speed: 10.0}
driver:
  torque_demand: 150.0
  shifts: [{at: 0.05, gear: 2}]
"""
    text = base.replace(*change)
    assert text != base
    path = _scenario(tmp_path, text)
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert where in err and message in err and "--force" in err
    assert main(["run", str(path), "--out", str(tmp_path / "o"), "--quiet"]) == 2


def test_force_runs_and_records_the_problem(tmp_path, capsys):
    text = RINGING.replace("stop_time: 1.2", "stop_time: 0.3").replace("0.1,", "0.4,")
    code, out = _run(tmp_path, text, "--force", "--quiet", "--backend", "monolithic")
    assert code == 1  # the shift cannot finish in the run: a timed_out row
    assert "warning (--force)" in capsys.readouterr().err
    manifest = json.loads((out / "run.json").read_text())
    assert len(manifest["forced"]) == 1 and "t_speed = 0.4 s" in manifest["forced"][0]
    (s,) = _strict_json(out / "metrics.json")["shifts"]
    assert s["outcome"] == "timed_out" and s["to_gear"] == 2


def test_grade_percent_is_atan_of_rise_over_run(tmp_path):
    from camt.orchestration.scenario.language import load

    text = RINGING.replace("record:", "road: {grade_percent: 5.0}\nrecord:")
    assert load(_scenario(tmp_path, text)).grade == math.atan(0.05)
    table = RINGING.replace(
        "record:", "road: {grade_percent: {table: [[0.0, 0.0], [1.0, 10.0]]}}\nrecord:"
    )
    assert load(_scenario(tmp_path, table, "t.yaml")).grade.y == (0.0, math.atan(0.1))


def test_friction_work_is_the_plants_exact_account(tmp_path):
    """The cone's friction work of a shift is the difference of the plant's cumulative
    account over the window (replayed from the recorded inputs, bit-identical), not a sampled
    integral: the cone acts for less than a step here, and the samples see none of it."""
    from camt.orchestration.metrics.replay import replay_plant
    from camt.orchestration.running.runner import make_slaves
    from camt.orchestration.scenario.language import load

    path = _scenario(tmp_path, RINGING)
    s = load(path)
    plant, controller = make_slaves(s, "monolithic")
    result = master_run(s, plant, controller)
    accounts = replay_plant(s, result.trace)
    assert accounts is not None  # the replay reproduced every plant output exactly
    energy = plant._plant.energy
    assert accounts["energy_cone_slip"][-1] == energy.flows[FLOWS.index("cone_slip")]
    assert accounts["energy_lock"][-1] == energy.lock
    code, out = _run(tmp_path, RINGING, "--backend", "monolithic", "--quiet", name="r.yaml")
    assert code == 0
    (m,) = _strict_json(out / "metrics.json")["shifts"]
    t = result.trace[:, 0]
    i0, i1 = np.searchsorted(t, [m["t_start"] - 1e-12, m["window_end"] - 1e-12])
    slip = accounts["energy_cone_slip"]
    assert m["sync_friction_energy"] == slip[i1] - slip[i0] > 0
    c = {n: result.trace[i0 : i1 + 1, k] for k, n in enumerate(SIGNALS)}
    sampled = np.trapezoid(np.abs(c["cone_torque"] * c["sync_slip_speed"]), c["time"])
    assert sampled == 0.0  # what the old sampled integral reported
    assert m["peak_slip_power"] == pytest.approx(np.max(np.diff(slip[i0 : i1 + 1])) / 1e-4)
    assert m["approximate"] == {} and m["lock_energy"] is not None


def test_a_metric_whose_signal_is_absent_is_null_with_the_reason(tmp_path):
    """A third party's FMUs may lack optional outputs (NaN columns, issue 19 item 1): the
    figures that need them are null with the reason, the others are computed."""
    from camt.orchestration.metrics.shift import shift_metrics
    from camt.orchestration.running.runner import make_slaves
    from camt.orchestration.scenario.language import load
    from camt.plant import PlantParameters

    s = load(_scenario(tmp_path, RINGING))
    result = master_run(s, *make_slaves(s, "monolithic"))
    columns = {n: result.trace[:, k].copy() for k, n in enumerate(SIGNALS)}
    for name in ("torque_reference", "cone_torque", "sync_slip_speed", "energy_input"):
        columns[name][:] = np.nan
    (row,) = shift_metrics(columns, PlantParameters())["shifts"]
    assert row["completed"] and row["peak_jerk"] > 0 and row["voltage_limit_hit"] is False
    for name in ("current_limit_hit", "sync_friction_energy", "engagement_slip"):
        assert row[name] is None
    assert "torque_reference" in row["unavailable"]["current_limit_hit"]
    assert "cone_torque, sync_slip_speed" in row["unavailable"]["sync_friction_energy"]
    assert "absent" in row["unavailable"]["engagement_slip"]
