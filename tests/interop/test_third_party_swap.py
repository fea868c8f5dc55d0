"""A real swap: a third party's controller FMU (own port names, no units, pythonfmu defaults)
plugged in by a scenario's port map, against this project's plant FMU."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from orchestration.cli import main
from orchestration.conformance import check_fmu
from orchestration.runner import read_trace

pytestmark = pytest.mark.integration

HERE = Path(__file__).resolve().parent
PORT_MAP = {
    "motor_speed": "w_motor", "motor_current": "i_motor", "wheel_speed": "w_wheel",
    "output_speed": "w_out", "engaged_gear": "gear_engaged", "sleeve_position": "x_sleeve",
    "torque_demand": "T_demand", "gear_request": "gear_req", "motor_voltage": "u_motor",
    "gear_select": "gear_cmd", "sleeve_force": "F_sleeve", "shift_stage": "stage",
    "torque_reference": "T_ref", "speed_reference": "w_ref",
}  # fmt: skip


@pytest.fixture(scope="module")
def third_party_fmu(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("third_party")
    script = str(HERE / "third_party" / "open_loop_shift.py")
    build = f"FmuBuilder.build_FMU({script!r}, dest={str(out)!r})"
    code = f"from pythonfmu.builder import FmuBuilder; {build}"
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, cwd=out)
    return out / "OpenLoopShift.fmu"


def test_it_fits_through_the_port_map_only(third_party_fmu):
    assert not check_fmu(third_party_fmu, "controller").ok  # its own names: nothing matches
    report = check_fmu(third_party_fmu, "controller", PORT_MAP)
    assert report.ok, report.text()
    warnings = [f.message for f in report.findings if f.severity == "warning"]
    assert any("no unit declared" in w for w in warnings)  # pythonfmu writes no units
    assert any("no dependencies declared" in w for w in warnings)  # nor dependencies


def test_a_scenario_runs_it_against_the_projects_plant(third_party_fmu, tmp_path, capsys):
    scenario = tmp_path / "swap.yaml"
    mapping = ", ".join(f"{k}: {v}" for k, v in PORT_MAP.items())
    scenario.write_text(
        "name: swap\n"
        f"controller: {{fmu: {third_party_fmu}, parameters: {{ramp: 0.1}},\n"
        f"             port_map: {{{mapping}}}}}\n"
        "simulation: {step: 1.0e-4, stop_time: 1.5, coupling: jacobi}\n"
        "initial: {gear: 1, vehicle_speed: 10.0}\n"
        "driver: {torque_demand: 150.0, shifts: [{at: 0.1, gear: 2}]}\n"
    )
    out = tmp_path / "out"
    assert main(["run", str(scenario), "--out", str(out), "--quiet"]) == 0, capsys.readouterr().err
    t = read_trace(out / "traces.csv")
    assert t["engaged_gear"][0] == 1 and t["engaged_gear"][-1] == 2  # the shift happened
    assert np.max(np.abs(t["motor_voltage"])) <= 360.0
    assert set(np.unique(t["shift_stage"]).astype(int)) >= {1, 2, 3, 4, 5}
    metrics = json.loads((out / "metrics.json").read_text())
    assert [(s["from_gear"], s["to_gear"]) for s in metrics["shifts"]] == [(1, 2)]
    manifest = json.loads((out / "run.json").read_text())
    assert manifest["fmus"]["controller"]["path"].endswith("OpenLoopShift.fmu")


@pytest.fixture(scope="module")
def rigid_plant_fmu(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("rigid")
    script = str(HERE / "third_party" / "rigid_plant.py")
    build = f"FmuBuilder.build_FMU({script!r}, dest={str(out)!r})"
    subprocess.run([sys.executable, "-c", f"from pythonfmu.builder import FmuBuilder; {build}"],
                   check=True, capture_output=True, cwd=out)  # fmt: skip
    return out / "RigidPlant.fmu"


def test_the_projects_controller_shifts_a_third_party_plant(rigid_plant_fmu, tmp_path, capsys):
    report = check_fmu(rigid_plant_fmu, "plant")
    assert report.ok, report.text()
    scenario = tmp_path / "rigid.yaml"
    scenario.write_text(
        "name: rigid\n"
        f"plant: {{fmu: {rigid_plant_fmu}}}\n"
        "controller: {parameters: {t_D: 0.1}}\n"
        "simulation: {step: 1.0e-4, stop_time: 1.2}\n"
        "initial: {gear: 1, vehicle_speed: 10.0}\n"
        "driver: {torque_demand: 150.0, shifts: [{at: 0.1, gear: 2}]}\n"
    )
    out = tmp_path / "out"
    assert main(["run", str(scenario), "--out", str(out), "--quiet"]) == 0, capsys.readouterr().err
    t = read_trace(out / "traces.csv")
    assert t["engaged_gear"][0] == 1 and t["engaged_gear"][-1] == 2
    metrics = json.loads((out / "metrics.json").read_text())
    (shift,) = metrics["shifts"]
    assert (shift["from_gear"], shift["to_gear"], shift["completed"], shift["fault"]) == (
        1,
        2,
        True,
        False,
    )
