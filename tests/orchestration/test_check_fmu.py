"""`camt check-fmu`: does an FMU fit the plant's or the controller's contract?"""

from __future__ import annotations

import pytest

from camt.orchestration.cli import main
from camt.orchestration.interop.conformance import check_fmu
from camt.orchestration.running.runner import ensure_default_fmus
from camt.orchestration.scenario.language import DEFAULT_FMUS, load

pytestmark = pytest.mark.integration


@pytest.fixture(scope="module", autouse=True)
def built(tmp_path_factory):
    path = tmp_path_factory.mktemp("s") / "s.yaml"
    path.write_text("name: s\nsimulation: {step: 1.0e-4, stop_time: 0.001}\n")
    ensure_default_fmus(load(path), quiet=True)


@pytest.mark.parametrize("role", ["plant", "controller"])
def test_the_projects_fmus_fit_their_role(role, capsys):
    report = check_fmu(DEFAULT_FMUS[role], role)
    assert report.ok and report.findings == []
    assert report.facts["fmiVersion"] == "2.0"
    assert main(["check-fmu", str(DEFAULT_FMUS[role]), "--role", role]) == 0
    assert "=> fits (0 errors, 0 warnings)" in capsys.readouterr().out


def test_a_controller_in_the_plants_place_does_not_fit(capsys):
    report = check_fmu(DEFAULT_FMUS["controller"], "plant")
    assert not report.ok
    missing = {f.port for f in report.findings if "missing" in f.message}
    assert {"vehicle_speed", "vehicle_jerk"} <= missing
    # an optional output it lacks is a note, not an error (issue 19)
    (dog,) = [f for f in report.findings if f.port == "dog_torque"]
    assert dog.severity == "note"
    assert dog.message == (
        "absent: the optional output Real 'dog_torque' [N.m] is recorded as absent "
        "(a NaN column, run.json absent_signals)"
    )
    causality = {f.port for f in report.findings if "causality" in f.message}
    assert {"engaged_gear", "sleeve_position", "motor_voltage"} <= causality
    wrong = [f for f in report.findings if f.port == "motor_voltage"]
    assert wrong and "causality 'output', the contract needs 'input'" in wrong[0].message
    assert any(f.port == "torque_demand" and f.severity == "warning" for f in report.findings)
    assert main(["check-fmu", str(DEFAULT_FMUS["controller"]), "--role", "plant"]) == 1


def test_port_map_renames_and_its_errors_name_both_names(tmp_path, capsys):
    pm = tmp_path / "map.yaml"
    pm.write_text("motor_speed: rotor_speed\n")  # the FMU has no 'rotor_speed'
    assert (
        main(["check-fmu", str(DEFAULT_FMUS["plant"]), "--role", "plant", "--port-map", str(pm)])
        == 1
    )
    out = capsys.readouterr().out
    assert "[motor_speed -> rotor_speed]" in out and "missing" in out
    pm.write_text("- not a mapping\n")
    assert (
        main(["check-fmu", str(DEFAULT_FMUS["plant"]), "--role", "plant", "--port-map", str(pm)])
        == 2
    )


@pytest.mark.parametrize(
    ("make", "reason"),
    [
        (lambda d: d / "missing.fmu", "cannot read the file: No such file or directory"),
        (lambda d: d, "not a regular file"),
        (lambda d: (d / "x.fmu").write_bytes(b"not a zip") and d / "x.fmu",
         "not a zip archive (an FMU is a zip file)"),
    ],
)  # fmt: skip
def test_a_missing_or_unreadable_file_is_bad_input(tmp_path, capsys, make, reason):
    """Exit code 2, the documented code for bad input (issue 16), with the file and why."""
    path = make(tmp_path)
    assert main(["check-fmu", str(path), "--role", "plant"]) == 2
    captured = capsys.readouterr()
    assert captured.err == f"camt check-fmu: {path}: not a readable FMU: {reason}\n"
    assert captured.out == ""


def test_the_cli_checks_the_outputs_in_initialization_mode(capsys):
    """check-fmu instantiates the FMU (in a child process) and reads its outputs after
    initialization at the default initial point (gear 1, 10 m/s, 150 N.m)."""
    assert main(["check-fmu", str(DEFAULT_FMUS["controller"]), "--role", "controller"]) == 0
    out = capsys.readouterr().out
    assert "  after initialization: motor_voltage = 217.5, gear_select = 1\n" in out
    assert main(["check-fmu", str(DEFAULT_FMUS["plant"]), "--role", "plant"]) == 0
    out = capsys.readouterr().out
    assert (
        "  after initialization: engaged_gear = 1, vehicle_speed = 10, motor_speed = 420\n" in out
    )


def test_a_port_map_key_that_is_no_contract_port_names_the_closest(tmp_path, capsys):
    pm = tmp_path / "map.yaml"
    pm.write_text("motor_sped: motor_speed\n")
    args = ["check-fmu", str(DEFAULT_FMUS["plant"]), "--role", "plant", "--port-map", str(pm)]
    assert main(args) == 1
    assert (
        "  ERROR [motor_sped]: port map key 'motor_sped' is not a plant contract port; did you "
        "mean 'motor_speed'?\n"
    ) in capsys.readouterr().out
    pm.unlink()
    assert main(args) == 2
    assert capsys.readouterr().err == f"camt check-fmu: --port-map: no such port map file: {pm}\n"


def test_a_scenario_port_map_may_be_a_file_next_to_it(tmp_path):
    from camt.orchestration.running.runner import check_ports
    from camt.orchestration.scenario.language import ScenarioError

    (tmp_path / "maps").mkdir()
    (tmp_path / "maps" / "plant.yaml").write_text("motor_speed: motor_speed\n")
    scenario = _scenario(tmp_path, "plant: {port_map: maps/plant.yaml}\n")
    assert scenario.plant.port_map == {"motor_speed": "motor_speed"}
    check_ports(scenario)
    with pytest.raises(ScenarioError) as info:
        _scenario(tmp_path, "plant: {port_map: maps/none.yaml}\n")
    assert info.value.where == f"{tmp_path / 's.yaml'}: plant.port_map"
    assert info.value.message == f"no such port map file: {tmp_path / 'maps' / 'none.yaml'}"
    (tmp_path / "maps" / "plant.yaml").write_text("- motor_speed\n")
    with pytest.raises(ScenarioError) as info:
        _scenario(tmp_path, "plant: {port_map: maps/plant.yaml}\n")
    assert info.value.message == "expected a mapping of contract name: FMU name"
    (tmp_path / "maps" / "plant.yaml").write_text("motor_speedd: motor_speed\n")
    with pytest.raises(ScenarioError) as info:
        check_ports(_scenario(tmp_path, "plant: {port_map: maps/plant.yaml}\n"))
    assert info.value.where.endswith("plant.port_map.motor_speedd")
    assert info.value.message == (
        "CamtPlant.fmu: port map key 'motor_speedd' is not a plant contract port; did you mean "
        "'motor_speed'?"
    )


def test_not_an_fmu(tmp_path):
    bad = tmp_path / "x.fmu"
    bad.write_bytes(b"not a zip")
    report = check_fmu(bad, "plant")
    assert not report.ok and "not a readable FMU" in report.findings[0].message
    assert not check_fmu(tmp_path / "missing.fmu", "plant").ok


def _scenario(tmp_path, extra: str):
    path = tmp_path / "s.yaml"
    path.write_text("name: s\nsimulation: {step: 1.0e-4, stop_time: 0.001}\n" + extra)
    return load(path)


def test_the_report_gives_the_checksum_and_can_require_one(capsys):
    from camt.orchestration.safety.fmu_archive import sha256

    path = DEFAULT_FMUS["plant"]
    actual = sha256(path)
    report = check_fmu(path, "plant")
    assert report.sha256 == report.facts["sha256"] == actual
    assert check_fmu(path, "plant", sha256=actual.upper()).ok
    wrong = check_fmu(path, "plant", sha256="0" * 64)
    assert not wrong.ok and wrong.model_description is None
    assert f"SHA-256 {actual}, expected {'0' * 64}" in wrong.first_error().message
    assert main(["check-fmu", str(path), "--role", "plant"]) == 0
    assert f"sha256: {actual}" in capsys.readouterr().out
    assert main(["check-fmu", str(path), "--role", "plant", "--sha256", actual]) == 0
    assert main(["check-fmu", str(path), "--role", "plant", "--sha256", "0" * 64]) == 1
    assert "not the FMU that was asked for" in capsys.readouterr().out
    assert main(["check-fmu", str(path), "--role", "plant", "--sha256", "abc"]) == 2
    assert "expected 64 hex digits" in capsys.readouterr().err


def test_a_scenario_can_require_the_fmus_checksum(tmp_path):
    from camt.orchestration.running.runner import check_ports
    from camt.orchestration.safety.fmu_archive import sha256
    from camt.orchestration.scenario.language import ScenarioError

    path = DEFAULT_FMUS["plant"]
    check_ports(_scenario(tmp_path, f"plant: {{fmu: {path}, sha256: {sha256(path)}}}\n"))
    with pytest.raises(ScenarioError) as info:
        check_ports(_scenario(tmp_path, f"plant: {{fmu: {path}, sha256: {'ab' * 32}}}\n"))
    assert info.value.where.endswith("plant.sha256")
    assert str(path) in info.value.message
    assert f"SHA-256 is {sha256(path)}, the scenario requires {'ab' * 32}" in info.value.message


@pytest.mark.parametrize(
    ("extra", "where", "message"),
    [
        ("plant: {parameters: {M: true}}\n", "plant.parameters.M",
         "'M': a Real parameter takes a number, not True"),
        ("controller: {parameters: {auto_shift: 1}}\n", "controller.parameters.auto_shift",
         "'auto_shift': a Boolean parameter takes true or false, not 1"),
        ("initial: {gear: 2}\ncontroller: {parameters: {auto_shift: true}}\n", None, None),
    ],
)  # fmt: skip
def test_parameter_values_must_fit_the_fmu_variable_type(tmp_path, extra, where, message):
    """FmuSlave converts with float(), int(), bool(): a wrong kind is refused, not converted."""
    from camt.orchestration.running.runner import check_ports
    from camt.orchestration.scenario.language import ScenarioError

    scenario = _scenario(tmp_path, extra)
    if where is None:
        check_ports(scenario)
        return
    with pytest.raises(ScenarioError) as info:
        check_ports(scenario)
    assert info.value.where.endswith(where) and message in info.value.message


def test_unsafe_or_incomplete_archives_are_errors_of_the_report(tmp_path, capsys):
    import zipfile

    with zipfile.ZipFile(DEFAULT_FMUS["plant"]) as zf:
        md = zf.read("modelDescription.xml")
    evil = tmp_path / "evil.fmu"
    with zipfile.ZipFile(evil, "w") as zf:
        zf.writestr("modelDescription.xml", md)
        zf.writestr("../../escape.so", b"x")
    report = check_fmu(evil, "plant")
    error = report.first_error()
    assert error.port == "../../escape.so" and "'..' in the path" in error.message
    assert main(["check-fmu", str(evil), "--role", "plant"]) == 1
    assert (
        "ERROR [../../escape.so]: not a readable FMU: '..' in the path" in capsys.readouterr().out
    )

    no_binary = tmp_path / "no_binary.fmu"
    with zipfile.ZipFile(no_binary, "w") as zf:
        zf.writestr("modelDescription.xml", md)
    report = check_fmu(no_binary, "plant")
    assert "no binaries/linux64/CamtPlant.so: the FMU has no binary for this platform" in (
        report.first_error().message
    )
