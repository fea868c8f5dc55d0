"""The Python controller template builds with the documented command (pythonfmu through the
project's modelDescription completion, camt.fmus.python_fmu), fits the contract with nothing to
report — `camt check-fmu` and `fmpy validate` alike — and shifts the project's plant."""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from camt.fmus.python_fmu import DeclarationError, build
from camt.orchestration.cli import main
from camt.orchestration.interop.conformance import check_fmu
from camt.orchestration.interop.init_probe import initial_point
from camt.orchestration.running.runner import read_trace

pytestmark = pytest.mark.integration

TEMPLATE = Path(__file__).resolve().parents[2] / "templates" / "python_controller"


@pytest.fixture(scope="module")
def template_fmu(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("template")
    script = TEMPLATE / "my_shift_controller.py"
    # the documented command (templates/python_controller/README.md)
    proc = subprocess.run(
        [sys.executable, "-m", "camt.fmus.python_fmu", str(script), "-d", str(out)],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == f"built {out / 'MyShiftController.fmu'}\n"
    return out / "MyShiftController.fmu"


def test_check_fmu_and_fmpy_validate_report_nothing(template_fmu, capsys):
    from fmpy.validation import validate_fmu

    report = check_fmu(template_fmu, "controller", probe=initial_point())
    assert report.ok and report.findings == [], report.text()
    assert validate_fmu(str(template_fmu)) == []
    assert main(["check-fmu", str(template_fmu), "--role", "controller"]) == 0
    assert "=> fits (0 errors, 0 warnings)\n" in capsys.readouterr().out


def test_the_modelDescription_comes_from_the_templates_port_declaration(template_fmu):
    """Units, dependencies and InitialUnknowns that pythonfmu 0.7.0 cannot write."""
    with zipfile.ZipFile(template_fmu) as z:
        xml = z.read("modelDescription.xml").decode()
    assert '<Unit name="rad/s"' in xml and 'unit="V"' in xml
    assert "<InitialUnknowns>" in xml and 'dependencies=""' in xml
    assert 'generationTool="PythonFMU 0.7.0"' in xml  # pythonfmu's own build, not patched


_SLAVE = """
from collections import namedtuple
from pythonfmu import Fmi2Causality, Fmi2Slave, Real

Port = namedtuple("Port", "name causality type unit description depends_on")
PORTS = {ports}


class Tiny(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = self.y = 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, t, h):
        return True
"""


@pytest.mark.parametrize(
    ("ports", "message"),
    [
        ('(Port("u", "input", "Real", "V", "", ()), Port("z", "output", "Real", "V", "", ()))',
         "PORTS and the registered variables differ: modelDescription and ports differ: missing "
         "['z'], extra ['y']"),
        ('(Port("u", "input", "Real", "V", "", ()), Port("y", "output", "Real", "V", "", ("w",)))',
         "'y' depends on w, which PORTS does not declare as inputs"),
        ('(Port("u", "in", "Real", "V", "", ()),)',
         "PORTS[0] ('u'): causality 'in', expected one of input, output, parameter"),
    ],
)  # fmt: skip
def test_a_declaration_that_cannot_describe_the_fmu_is_refused(tmp_path, ports, message):
    script = tmp_path / "tiny.py"
    script.write_text(_SLAVE.format(ports=ports))
    with pytest.raises(DeclarationError) as info:
        build(script, tmp_path / "out")
    assert str(info.value) == f"{script}: {message}"
    assert not (tmp_path / "out" / "Tiny.fmu").exists()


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
    manifest = json.loads((out / "run.json").read_text())
    assert manifest["absent_signals"] == []
    # the project's plant has the energy account: it is checked, and it closes
    assert manifest["energy_balance"]["checked"] and manifest["energy_balance"]["ok"]
