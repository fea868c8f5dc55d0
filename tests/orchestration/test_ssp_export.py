"""`camt export-ssp`: an SSP 1.0 archive valid against the XSD, which a native host runs."""

from __future__ import annotations

import csv
import os
import shutil
import stat
import subprocess
import zipfile
from pathlib import Path

import pytest

from orchestration.cli import main
from orchestration.ssp import validate

pytestmark = pytest.mark.integration

SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "upshift_1_2.yaml"


@pytest.fixture(scope="module")
def archive(tmp_path_factory):
    out = tmp_path_factory.mktemp("ssp") / "system.ssp"
    assert main(["export-ssp", str(SCENARIO), "-o", str(out)]) == 0
    return out


def test_archive_is_valid_and_complete(archive):
    assert validate(archive) == []
    with zipfile.ZipFile(archive) as z:
        names = set(z.namelist())
        assert {"SystemStructure.ssd", "resources/CamtPlant.fmu", "resources/ShiftController.fmu",
                "resources/plant.ssv", "resources/controller.ssv"} <= names  # fmt: skip
        ssd = z.read("SystemStructure.ssd").decode()
        plant_ssv = z.read("resources/plant.ssv").decode()
    assert 'startElement="controller" startConnector="motor_voltage"' in ssd
    assert 'endElement="controller" endConnector="engaged_gear"' in ssd
    assert '<ssc:Real unit="rad/s"' in ssd and 'ssc:Unit name="V"' in ssd
    assert 'name="initial_motor_torque"' in plant_ssv and 'value="200.0"' in plant_ssv


def test_a_corrupted_archive_fails_validation(archive, tmp_path):
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(archive) as src, zipfile.ZipFile(bad, "w") as dst:
        for name in src.namelist():
            data = src.read(name)
            if name == "SystemStructure.ssd":
                data = data.replace(b'kind="input"', b'kind="sideways"', 1)
            dst.writestr(name, data)
    assert any("sideways" in p for p in validate(bad))


def test_the_ecos_cli_runs_the_exported_system(archive, tmp_path):
    """A native host runs the archive's native FMUs with nothing Python-specific in its
    environment (no `camt fmu-env`: no libpython preloaded, no PYTHONHOME/PYTHONPATH)."""
    ecospy = pytest.importorskip("ecospy", reason="ecospy is a dev dependency (make test)")
    exe = tmp_path / "ecos"
    shutil.copy2(Path(ecospy.__file__).parent / "binaries" / "ecos", exe)
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR)
    hidden = ("LD_PRELOAD", "PYTHONHOME", "PYTHONPATH", "VIRTUAL_ENV", "LD_LIBRARY_PATH")
    env = {k: v for k, v in os.environ.items() if k not in hidden}
    env["PATH"] = "/usr/bin:/bin"
    proc = subprocess.run(
        [str(exe), "simulate", "--path", str(archive), "--stepSize", "1e-4", "--stopTime", "0.05",
         "--noParallel"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    (trace,) = tmp_path.glob("*.csv")
    with open(trace) as f:
        rows = list(csv.DictReader(f))
    key = next(k for k in rows[0] if k.strip() == "plant::vehicle_speed[REAL]")
    speeds = [float(r[key]) for r in rows]
    assert len(rows) >= 499 and all(9.0 < v < 11.0 for v in speeds)
