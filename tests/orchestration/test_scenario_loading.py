"""Scenario validation: every bad input is one clear error naming file, key path, expectation."""

from __future__ import annotations

import textwrap

import pytest

from orchestration.cli import main
from orchestration.scenario import ScenarioError, load

GOOD = """\
name: t
simulation: {step: 1.0e-4, stop_time: 0.01}
driver:
  torque_demand: 100.0
  shifts: [{at: 0.005, gear: 2}]
"""


def _write(tmp_path, text, name="s.yaml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def test_good_scenario_loads(tmp_path):
    s = load(_write(tmp_path, GOOD))
    assert s.n_steps == 100 and s.coupling == "gauss-seidel" and s.shifts[0].gear == 2


@pytest.mark.parametrize(
    ("text", "where", "message"),
    [
        (GOOD + "colour: red\n", "colour", "unknown key"),
        (GOOD.replace("step:", "stepp:"), "simulation.step", "did you mean 'step'"),
        (GOOD + "name: again\n", "", "duplicate key 'name'"),
        (GOOD.replace("1.0e-4", "1e-4"), "simulation.step", "write it with a decimal point, e.g. 1.0e-4"),
        (GOOD.replace("1.0e-4", ".inf"), "simulation.step", "finite"),
        (GOOD.replace("1.0e-4", ".nan"), "simulation.step", "finite"),
        (GOOD.replace("1.0e-4", "-1.0e-4"), "simulation.step", "> 0"),
        (GOOD.replace("1.0e-4", "0.0"), "simulation.step", "> 0"),
        (GOOD.replace("0.01}", "0.01005}"), "simulation.stop_time", "not a multiple of step"),
        (GOOD.replace("stop_time: 0.01", "stop_time: ten"), "simulation.stop_time", "expected a number"),
        (GOOD.replace("torque_demand: 100.0", "torque_demand: [1, 2]"), "driver.torque_demand",
         "expected a number"),
        (GOOD.replace("gear: 2}", "gear: 7}"), "driver.shifts[0].gear", "out of range"),
        (GOOD.replace("{at: 0.005, gear: 2}", "{at: 0.005, when: {signal: x, above: 1.0}, gear: 2}"),
         "driver.shifts[0]", "either 'at' or 'when'"),
        (GOOD + "road: {grade: {table: [[0.0, 0.0], [0.0, 0.1]]}}\n", "road.grade.table",
         "strictly increase"),
        (GOOD + "road: {grade: 0.9}\n", "road.grade", "<= 0.5"),
        (GOOD + "simulation2: {}\n", "simulation2", "unknown key"),
        (GOOD.replace("name: t\n", ""), "name", "required key is missing"),
        (GOOD + "plant: {fmu: nowhere.fmu}\n", "plant.fmu", "no such file"),
        (GOOD + "record: {interval: 1.5e-4}\n", "record.interval", "not a multiple of step"),
        (GOOD.replace("simulation: {", "simulation: {coupling: gs, "), "simulation.coupling",
         "not one of jacobi, gauss-seidel"),
        (GOOD + "controller: {parameters: {t_D: -0.2}}\n", "controller.parameters.t_D", "> 0"),
        ("name: [\n", "", "not valid YAML"),
        ("- just\n- a list\n", "(top)", "expected a mapping"),
    ],
)  # fmt: skip
def test_bad_scenarios_name_file_key_and_expectation(tmp_path, text, where, message):
    path = _write(tmp_path, text)
    with pytest.raises(ScenarioError) as info:
        load(path)
    text_ = str(info.value)
    assert str(path) in text_
    assert where in info.value.where
    assert message in text_


def test_parameters_and_signals_are_checked_before_running(tmp_path, capsys):
    path = _write(tmp_path, GOOD + "plant: {parameters: {Mass: 1500.0}}\n", "p.yaml")
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert "plant.parameters.Mass" in err and "has no parameter 'Mass'" in err
    path = _write(tmp_path, GOOD + "record: {signals: [vehicle_sped]}\n", "r.yaml")
    assert main(["validate", str(path)]) == 2
    assert "did you mean 'vehicle_speed'" in capsys.readouterr().err


def test_wrong_role_fmu_names_the_missing_port(tmp_path, capsys):
    from orchestration.scenario import DEFAULT_FMUS

    path = _write(tmp_path, GOOD + f"plant: {{fmu: {DEFAULT_FMUS['controller']}}}\n")
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert "plant.fmu" in err
    assert (
        "ShiftController.fmu: motor_voltage: causality 'output', the contract needs 'input'" in err
    )


def test_cli_exit_codes(tmp_path, capsys):
    assert main(["validate", str(_write(tmp_path, GOOD))]) == 0
    assert main(["validate", str(tmp_path / "missing.yaml")]) == 2
    assert "cannot read the file" in capsys.readouterr().err
    assert main(["run", str(_write(tmp_path, GOOD + "oops: 1\n", "bad.yaml")), "--quiet"]) == 2
