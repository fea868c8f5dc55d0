"""The Python controller template builds with pythonfmu, fits the contract and shifts."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from orchestration.cli import main
from orchestration.conformance import check_fmu
from orchestration.runner import read_trace

pytestmark = pytest.mark.integration

TEMPLATE = Path(__file__).resolve().parents[2] / "templates" / "python_controller"


@pytest.fixture(scope="module")
def template_fmu(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("template")
    script = TEMPLATE / "my_shift_controller.py"
    # the documented command
    proc = subprocess.run(
        [sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d", str(out)],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    return out / "MyShiftController.fmu"


def test_the_template_fits_the_controller_contract_without_a_port_map(template_fmu):
    report = check_fmu(template_fmu, "controller")
    assert report.ok, report.text()


def test_the_template_shifts_the_projects_plant(template_fmu, tmp_path, capsys):
    scenario = tmp_path / "template.yaml"
    scenario.write_text(
        "name: template\n"
        f"controller: {{fmu: {template_fmu}, parameters: {{ramp_time: 0.1}}}}\n"
        "simulation: {step: 1.0e-4, stop_time: 1.5, coupling: jacobi}\n"
        "initial: {gear: 1, vehicle_speed: 10.0}\n"
        "driver: {torque_demand: 150.0, shifts: [{at: 0.1, gear: 2}]}\n"
    )
    out = tmp_path / "out"
    assert main(["run", str(scenario), "--out", str(out), "--quiet"]) == 0, capsys.readouterr().err
    t = read_trace(out / "traces.csv")
    assert t["engaged_gear"][0] == 1 and t["engaged_gear"][-1] == 2
    assert max(abs(t["motor_voltage"])) <= 360.0
    metrics = json.loads((out / "metrics.json").read_text())
    assert [(s["from_gear"], s["to_gear"]) for s in metrics["shifts"]] == [(1, 2)]
