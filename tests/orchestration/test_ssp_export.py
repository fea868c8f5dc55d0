"""`camt export-ssp`: an SSP 1.0 archive valid against the XSD, with the scenario's driver as a
component (the runs in other tools: tests/interop/test_ssp_hosts.py)."""

from __future__ import annotations

import zipfile
from pathlib import Path

import pytest

from camt.orchestration.cli import main
from camt.orchestration.interop.ssp import validate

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
                "resources/CamtDriver.fmu", "resources/plant.ssv",
                "resources/controller.ssv"} <= names  # fmt: skip
        ssd = z.read("SystemStructure.ssd").decode()
        plant_ssv = z.read("resources/plant.ssv").decode()
        controller_ssv = z.read("resources/controller.ssv").decode()
        header = zipfile.ZipFile(z.open("resources/CamtDriver.fmu")).read(
            "sources/camt_driver_fmu.h"
        )
    assert 'startElement="controller" startConnector="motor_voltage"' in ssd
    assert 'endElement="controller" endConnector="engaged_gear"' in ssd
    assert 'startElement="driver" startConnector="gear_request"' in ssd
    assert 'endElement="plant" endConnector="road_grade"' in ssd
    assert '<ssc:Real unit="rad/s"' in ssd and 'ssc:Unit name="V"' in ssd
    assert 'name="initial_motor_torque"' in plant_ssv and 'value="200.0"' in plant_ssv
    # one name for every component's set: Ecos applies parameter sets by name
    assert "ssv:ParameterSet" in plant_ssv and 'name="scenario"' in plant_ssv
    assert 'name="scenario"' in controller_ssv
    # the scenario's timed request (1→2 at 0.1 s) is in the driver's generated tables
    assert b"camt_driver_timed_at[] = {0.1}" in header
    assert b"camt_driver_timed_gear[] = {2}" in header


def test_a_corrupted_archive_fails_validation(archive, tmp_path):
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(archive) as src, zipfile.ZipFile(bad, "w") as dst:
        for name in src.namelist():
            data = src.read(name)
            if name == "SystemStructure.ssd":
                data = data.replace(b'kind="input"', b'kind="sideways"', 1)
            dst.writestr(name, data)
    assert any("sideways" in p for p in validate(bad))
