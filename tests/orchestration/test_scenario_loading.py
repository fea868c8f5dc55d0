"""Scenario validation: every bad input is one clear error naming file, key path, expectation."""

from __future__ import annotations

import textwrap

import pytest

from camt.orchestration.cli import main
from camt.orchestration.scenario.language import ScenarioError, load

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
        (GOOD.replace("1.0e-4", "1e-4"), "simulation.step", "1e-4 is a string in YAML 1.1 (PyYAML) but the number 1.0e-4 in YAML 1.2: write 1.0e-4 for the number, or '1e-4' (quoted) for the string"),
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
        ("", "", "empty: a scenario is a mapping"),
        # YAML 1.1 / 1.2 traps: refused with what to write
        (GOOD.replace("1.0e-4", "'1e-4'"), "simulation.step", "got the string '1e-4' (write it unquoted: 1.0e-4)"),
        (GOOD.replace("1.0e-4", "1.0e4"), "simulation.step", "write 1.0e+4 for the number"),
        (GOOD.replace("name: t", "name: no"), "name", "no is the boolean false in YAML 1.1 but a string in YAML 1.2: write false for the boolean, or 'no' (quoted) for the string"),
        (GOOD.replace("0.01}", "1:30}"), "simulation.stop_time", "1:30 is the number 90 in YAML 1.1 but a string in YAML 1.2"),
        (GOOD.replace("gear: 2", "gear: 010"), "driver.shifts[0].gear", "010 is 8 in YAML 1.1 (octal) but 10 in YAML 1.2"),
        (GOOD.replace("100.0", "1_000"), "driver.torque_demand", "write 1000 for the number"),
        (GOOD.replace("name: t", "name: 2024-01-01"), "name", "is a date in YAML 1.1"),
        # YAML that a scenario may not contain
        (GOOD.replace("stop_time: 0.01", "stop_time: 0.01, stop_time: 0.02"), "simulation", "duplicate key 'stop_time' (first at line 2)"),
        ("? [a, b]\n: 1\n", "", "a key must be a scalar, not a sequence"),
        ("base: &b {step: 1.0e-4}\nsimulation: {<<: *b, stop_time: 0.01}\nname: t\n", "simulation", "merge keys (<<) are not supported"),
        ("name: !!python/object/apply:os.system ['true']\n", ":1:7", "could not determine a constructor for the tag 'tag:yaml.org,2002:python/object/apply:os.system'"),
        ("name: !!int abc\n", "name", "cannot read 'abc' as tag:yaml.org,2002:int"),
        ("name: !!timestamp x\n", "name", "cannot read 'x' as tag:yaml.org,2002:timestamp"),
        ("name: " + "[" * 100 + "]" * 100 + "\n", ":1:70", "nested deeper than 64 levels"),
        ("a: &a [*a]\nname: t\n", ":1:4", "an alias inside the value it refers to (a recursive structure)"),
        ("a: &a [x,x,x,x,x,x,x,x,x,x]\nb: &b [*a,*a,*a,*a,*a,*a,*a,*a,*a,*a]\nc: &c [*b,*b,*b,*b,*b,*b,*b,*b,*b,*b]\n"
         "d: &d [*c,*c,*c,*c,*c,*c,*c,*c,*c,*c]\ne: &e [*d,*d,*d,*d,*d,*d,*d,*d,*d,*d]\nf: &f [*e,*e,*e,*e,*e,*e,*e,*e,*e,*e]\nname: *f\n",
         ":6:4", "aliases expand this to more than 500000 values"),
        # values beyond what the run can take
        (GOOD.replace("1.0e-4", "5.0e-324"), "simulation.stop_time", "stop_time / step = inf steps, more than 1e+07"),
        (GOOD.replace("0.01}", "1.0e+4}"), "simulation.stop_time", "1e+08 steps, more than 1e+07 (the master keeps every communication point in memory)"),
        (GOOD.replace("100.0", "1" + "0" * 400), "driver.torque_demand", "is too large for a number"),
        (GOOD + "record: {interval: 1.0e+300}\n", "record.interval", "expected a number <= 0.01"),
        (GOOD + "plant: {parameters: {M: 99999999999}}\n", "plant.parameters.M", "99999999999 is out of the 32-bit range"),
        (GOOD + "controller: {parameters: {t_D: true}}\n", "controller.parameters.t_D", "expected a number, got bool True"),
        (GOOD.replace("name: t", "name: ../../etc/x"), "name", "contains '/': the name is the output folder out/NAME"),
        (GOOD + 'plant: {fmu: "a\\0b"}\n', "plant.fmu", "not a usable path: embedded null byte"),
        (GOOD + "plant: {sha256: abc}\n", "plant.sha256", "expected the FMU's SHA-256 as 64 hex digits"),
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
    from camt.orchestration.scenario.language import DEFAULT_FMUS

    path = _write(tmp_path, GOOD + f"plant: {{fmu: {DEFAULT_FMUS['controller']}}}\n")
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert "plant.fmu" in err
    assert (
        "ShiftController.fmu: motor_voltage: causality 'output', the contract needs 'input'" in err
    )


def test_cli_exit_codes(tmp_path, capsys):
    # GOOD loads, but its default 0.2 s stages do not fit its 10 ms run: implausible (exit 2)
    assert main(["validate", str(_write(tmp_path, GOOD))]) == 2
    assert "longer than the run" in capsys.readouterr().err
    assert main(["validate", str(_write(tmp_path, GOOD)), "--force"]) == 0
    plausible = GOOD + "controller: {parameters: {t_D: 0.004}}\n"
    assert main(["validate", str(_write(tmp_path, plausible, "ok.yaml"))]) == 0
    assert main(["validate", str(tmp_path / "missing.yaml")]) == 2
    assert "cannot read the file" in capsys.readouterr().err
    assert main(["run", str(_write(tmp_path, GOOD + "oops: 1\n", "bad.yaml")), "--quiet"]) == 2


def test_not_utf8_and_oversized_files_are_refused(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_bytes(GOOD.encode().replace(b"name: t", b"name: t\xe9"))
    with pytest.raises(ScenarioError, match=r"s.yaml:1: not UTF-8 text \(byte 0xe9 at offset 7\)"):
        load(path)
    path.write_text(GOOD + "description: " + "x" * (1 << 20) + "\n")
    with pytest.raises(ScenarioError, match="larger than 1048576 bytes"):
        load(path)


def test_aliases_within_limits_and_the_checksum_key_load(tmp_path):
    text = GOOD.replace(
        "simulation: {step: 1.0e-4, stop_time: 0.01}",
        "simulation: &sim {step: 1.0e-4, stop_time: 0.01}",
    )
    text += "description: 'no'\ncontroller: {sha256: " + "AB" * 32 + "}\n"
    s = load(_write(tmp_path, text))
    assert s.description == "no" and s.controller.sha256 == "ab" * 32 and s.plant.sha256 is None
