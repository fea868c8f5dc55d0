"""fmu-manipulation-toolbox as a second checker: `fmutool -input X.fmu -check` finds nothing
in any FMU the project builds — the plant and the controller (`make fmus`; their FMI 3 builds,
`python -m camt.fmus.build_fmi3`), a scenario's driver (orchestration/interop/driver_fmu.py) and the
one-file system FMU (`camt export-fmu`)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from camt.orchestration.interop import driver_fmu
from camt.orchestration.interop.container import export_system_fmu
from camt.orchestration.running.runner import ensure_default_fmus
from camt.orchestration.scenario.language import load

pytestmark = pytest.mark.integration

UP_DOWN = Path(__file__).resolve().parent / "scenarios" / "up_down.yaml"


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    pytest.importorskip("fmu_manipulation_toolbox")
    scenario = load(UP_DOWN)
    ensure_default_fmus(scenario, quiet=True)
    out = tmp_path_factory.mktemp("fmus")
    fmi3 = subprocess.run([sys.executable, "-m", "camt.fmus.build_fmi3", "--out", str(out)],
                          capture_output=True, text=True, timeout=300)  # fmt: skip
    assert fmi3.returncode == 0, fmi3.stdout + fmi3.stderr
    return {
        "plant": scenario.plant.fmu,
        "controller": scenario.controller.fmu,
        "plant-fmi3": out / "CamtPlant-fmi3.fmu",
        "controller-fmi3": out / "ShiftController-fmi3.fmu",
        "driver": driver_fmu.build(scenario, out),
        "system": export_system_fmu(scenario, out / "System.fmu"),
    }


@pytest.mark.parametrize(
    "which", ["plant", "controller", "plant-fmi3", "controller-fmi3", "driver", "system"]
)
def test_fmutool_check_finds_nothing(fmus, which):
    tool = Path(sys.executable).parent / "fmutool"
    proc = subprocess.run([str(tool), "-input", str(fmus[which]), "-check"],
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    text = proc.stdout + proc.stderr
    assert proc.returncode == 0, text[-2000:]
    version = "3" if which.endswith("fmi3") else "2"
    assert f"This FMU seems to be compliant with FMI-{version}.0." in text, text[-2000:]
    assert f"No semantic error against the FMI-{version} standard." in text, text[-2000:]
    assert "ERROR" not in text and "WARNING" not in text, text[-2000:]
