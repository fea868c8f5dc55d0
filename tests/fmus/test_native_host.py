"""The FMUs in a non-Python FMI host: the standalone `ecos` CLI (from the ecospy package).

The FMUs are native (C core, libc + libm): the CLI runs them with none of the environment
`camt fmu-env` prints for pythonfmu FMUs (no libpython preloaded, no PYTHONHOME/PYTHONPATH)."""

from __future__ import annotations

import csv
import math
import os
import shutil
import stat
import subprocess
from pathlib import Path

import pytest

from camt.plant import Plant, PlantInputs, PlantParameters, consistent_initial_state

pytestmark = pytest.mark.integration


@pytest.fixture(scope="module")
def ecos(tmp_path_factory) -> Path:
    ecospy = pytest.importorskip("ecospy", reason="ecospy is a dev dependency (make test)")
    source = Path(ecospy.__file__).parent / "binaries" / "ecos"
    # the wheel ships the CLI without its execute bit: run a copy
    exe = tmp_path_factory.mktemp("ecos") / "ecos"
    shutil.copy2(source, exe)
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR)
    return exe


def _plain_env() -> dict[str, str]:
    """The environment without anything a Python FMU would need (`camt fmu-env`'s variables
    and the venv's)."""
    hidden = ("LD_PRELOAD", "PYTHONHOME", "PYTHONPATH", "VIRTUAL_ENV", "LD_LIBRARY_PATH")
    env = {k: v for k, v in os.environ.items() if k not in hidden}
    env["PATH"] = "/usr/bin:/bin"
    return env


def _simulate(ecos: Path, fmu: Path, workdir: Path, stop: float, env) -> list[dict]:
    proc = subprocess.run(
        [str(ecos), "simulate", "--path", str(fmu), "--stepSize", "1e-4",
         "--stopTime", repr(stop), "--noParallel"],
        cwd=workdir, env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    files = list(workdir.glob("*.csv"))
    assert len(files) == 1, proc.stdout[-2000:]
    with open(files[0]) as f:
        rows = list(csv.DictReader(f))
    assert rows
    return rows


def _column(rows, name):
    """Values of variable `name` (ecos names columns ` instance::name[REAL]`)."""
    key = next(k for k in rows[0] if k.strip().split("::")[-1].split("[")[0] == name)
    return [float(r[key]) for r in rows]


def test_plant_fmu_runs_in_the_ecos_cli(ecos, plant_fmu, tmp_path):
    rows = _simulate(ecos, plant_fmu, tmp_path, 0.05, _plain_env())
    speed = _column(rows, "vehicle_speed")
    assert all(math.isfinite(v) for v in speed)
    # the same run in Python: default parameters and start values (gear 1 at 10 m/s, 0 V),
    # as far as the time of the CSV's last row
    p = PlantParameters()
    plant = Plant(p, consistent_initial_state(p, 1, 10.0, 0.0))
    steps = round(_column(rows, "time")[-1] / 1e-4)
    assert steps > 400
    for k in range(steps):
        y = plant.step(k * 1e-4, 1e-4, PlantInputs(0.0, 0, 0.0, 0.0))
    assert speed[-1] == pytest.approx(y.vehicle_speed, rel=1e-6)
    assert _column(rows, "motor_current")[-1] == pytest.approx(y.motor_current, rel=1e-6)


def test_controller_fmu_runs_in_the_ecos_cli(ecos, fmu_dir, tmp_path):
    rows = _simulate(ecos, fmu_dir / "ShiftController.fmu", tmp_path, 0.01, _plain_env())
    voltage = _column(rows, "motor_voltage")
    assert all(math.isfinite(v) and abs(v) <= 360.0 for v in voltage)


def test_the_fmus_need_no_execution_tool(plant_fmu, fmu_dir):
    """What pythonfmu FMUs could not be (needsExecutionTool="true", libpython required)."""
    import zipfile

    for fmu in (plant_fmu, fmu_dir / "ShiftController.fmu"):
        with zipfile.ZipFile(fmu) as z:
            md = z.read("modelDescription.xml").decode()
        assert 'needsExecutionTool="false"' in md
