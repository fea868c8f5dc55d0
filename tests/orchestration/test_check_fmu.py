"""`camt check-fmu`: does an FMU fit the plant's or the controller's contract?"""

from __future__ import annotations

import pytest

from orchestration.cli import main
from orchestration.conformance import check_fmu
from orchestration.runner import ensure_default_fmus
from orchestration.scenario import DEFAULT_FMUS, load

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
    assert {"vehicle_speed", "vehicle_jerk", "dog_torque"} <= missing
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


def test_not_an_fmu(tmp_path):
    bad = tmp_path / "x.fmu"
    bad.write_bytes(b"not a zip")
    report = check_fmu(bad, "plant")
    assert not report.ok and "not a readable FMU" in report.findings[0].message
    assert not check_fmu(tmp_path / "missing.fmu", "plant").ok
