"""With only the project's native FMUs loaded, `camt` exits through the interpreter's normal
teardown; the exit without teardown (camt.orchestration.cosim.slaves.exit_process) is kept for
processes
that loaded a Python-written FMU."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
TEMPLATE = ROOT / "templates" / "python_controller" / "my_shift_controller.py"

# atexit handlers run in the normal teardown only (os._exit skips them)
_CHILD = """
import atexit, sys
atexit.register(lambda: print("normal teardown", flush=True))
from camt.orchestration.cosim.slaves import exit_process, python_fmus_were_loaded
from camt.orchestration.cli import main
code = main(sys.argv[1:])
print("python FMU loaded:", python_fmus_were_loaded(), flush=True)
exit_process(code)
"""


def _camt(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", _CHILD, *args], capture_output=True,
                          text=True, cwd=ROOT, timeout=600)  # fmt: skip


def test_native_fmus_only_exit_through_the_normal_teardown(tmp_path):
    proc = _camt("run", "scenarios/upshift_1_2.yaml", "--out", str(tmp_path), "--quiet",
                 "--no-isolate")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "python FMU loaded: False" in proc.stdout
    assert "normal teardown" in proc.stdout


def test_a_python_fmu_in_process_skips_the_teardown(tmp_path):
    build = subprocess.run(
        [sys.executable, "-m", "pythonfmu", "build", "-f", str(TEMPLATE), "-d", str(tmp_path)],
        capture_output=True,
        text=True,
    )
    assert build.returncode == 0, build.stderr
    scenario = tmp_path / "template.yaml"
    scenario.write_text(
        "name: template\n"
        f"controller: {{fmu: {tmp_path / 'MyShiftController.fmu'}}}\n"
        "simulation: {step: 1.0e-4, stop_time: 0.05}\n"
        "initial: {gear: 1, vehicle_speed: 10.0}\n"
        "driver: {torque_demand: 150.0}\n"
    )
    proc = _camt("run", str(scenario), "--out", str(tmp_path / "out"), "--quiet", "--no-isolate")
    assert proc.returncode == 0, proc.stderr
    assert "python FMU loaded: True" in proc.stdout
    assert "normal teardown" not in proc.stdout
