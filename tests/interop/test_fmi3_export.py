"""The container FMU (`camt export-fmu`) and the SSP archive (`camt export-ssp`) with the
FMI 3 builds of the plant and the controller (issue 17, item 4).

* fmpy's container binary loads FMI 3 components (its configuration names each one's
  fmiMajorVersion); the container itself stays an FMI 2.0 co-simulation FMU, its variables
  the components' as FMI 2 types (Float64 → Real, Int32 → Integer). Run by fmpy, it gives
  this project's Jacobi trace of the same FMUs.
* SSP 1.0 references the FMI 3 FMUs unchanged; its connectors and parameter values are FMI 2
  types (SSP 1.0 has no Float64): the archive validates against the XSD and Ecos runs it
  with the trace of the FMI 2 archive.
"""

from __future__ import annotations

import dataclasses
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from camt.orchestration.cosim import master
from camt.orchestration.interop.container import export_system_fmu
from camt.orchestration.interop.ssp import PARAMETER_SET, export, validate
from camt.orchestration.running.runner import make_slaves
from camt.orchestration.scenario.language import load

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
SIGNALS = ("vehicle_speed", "vehicle_jerk", "motor_speed", "motor_current", "sleeve_position",
           "engaged_gear", "motor_voltage", "sleeve_force", "shift_stage")  # fmt: skip
INTEGERS = {"engaged_gear", "shift_stage"}


@pytest.fixture(scope="module")
def scenarios(project_fmu_dir, project_fmi3_fmu_dir) -> dict[int, object]:
    """The 1→2 upshift, Jacobi with the initialization exchange, per FMI version of both."""
    out = project_fmi3_fmu_dir  # built once per session (conftest.py)
    base = dataclasses.replace(load(ROOT / "scenarios" / "upshift_1_2.yaml"), coupling="jacobi",
                               initialization="exchange")  # fmt: skip
    found = {}
    for version, folder, suffix in ((2, project_fmu_dir, ""), (3, out, "-fmi3")):
        found[version] = dataclasses.replace(
            base,
            plant=dataclasses.replace(base.plant, fmu=folder / f"CamtPlant{suffix}.fmu",
                                      default_fmu=False),
            controller=dataclasses.replace(base.controller,
                                           fmu=folder / f"ShiftController{suffix}.fmu",
                                           default_fmu=False),
        )  # fmt: skip
    return found


@pytest.fixture(scope="module")
def ours(scenarios) -> np.ndarray:
    plant, controller = make_slaves(scenarios[3], "fmu")
    result = master.run(scenarios[3], plant, controller)
    assert result.error is None
    assert result.trace[-1, master.SIGNALS.index("engaged_gear")] == 2
    return result.trace


def test_the_container_of_fmi3_components_runs_the_scenario(scenarios, ours, tmp_path):
    from fmpy import read_model_description, simulate_fmu

    s = scenarios[3]
    fmu = export_system_fmu(s, tmp_path / "System3.fmu")
    md = read_model_description(str(fmu))
    assert md.fmiVersion == "2.0"
    assert {v.type for v in md.modelVariables} <= {"Real", "Integer", "Boolean"}
    with zipfile.ZipFile(fmu) as z:
        config = json.loads(z.read("resources/container.json"))
    majors = {c["name"]: c["fmiMajorVersion"] for c in config["components"]}
    assert majors == {"plant": "3", "controller": "3", "driver": "2"}
    theirs = simulate_fmu(str(fmu), stop_time=s.stop_time, step_size=s.step,
                          output_interval=s.step, output=list(SIGNALS))  # fmt: skip
    assert len(theirs) == len(ours)
    for name in SIGNALS:
        column = ours[:, master.SIGNALS.index(name)]
        scale = max(float(np.max(np.abs(column))), 1e-300)
        assert np.max(np.abs(theirs[name] - column)) <= 1e-12 * scale, name


def _ecos(archive: Path, scenario) -> dict[str, np.ndarray]:
    from ecospy import EcosSimulation

    n = scenario.n_steps
    out = {name: np.empty(n) for name in SIGNALS}
    role = {n: "plant" for n in SIGNALS[:6]} | {n: "controller" for n in SIGNALS[6:]}
    with EcosSimulation(step_size=scenario.step, ssp_path=str(archive)) as sim:
        sim.init(parameter_set=PARAMETER_SET)
        for k in range(n):
            sim.step(1)
            for name in SIGNALS:
                get = sim.get_integer if name in INTEGERS else sim.get_real
                out[name][k] = get(f"{role[name]}::{name}")
    return out


def test_the_ssp_archive_of_fmi3_fmus_validates_and_ecos_runs_it(scenarios, tmp_path):
    pytest.importorskip("ecospy")
    archives = {v: export(s, tmp_path / f"system{v}.ssp") for v, s in scenarios.items()}
    assert validate(archives[3]) == []
    with zipfile.ZipFile(archives[3]) as z:
        names = z.namelist()
        ssv = z.read("resources/plant.ssv").decode()
    assert "resources/CamtPlant-fmi3.fmu" in names and "resources/ShiftController-fmi3.fmu" in names
    assert "Float64" not in ssv and "<ssv:Real" in ssv  # SSP 1.0 types
    theirs, reference = _ecos(archives[3], scenarios[3]), _ecos(archives[2], scenarios[2])
    assert reference["engaged_gear"][-1] == 2
    for name in SIGNALS:
        scale = max(float(np.max(np.abs(reference[name]))), 1e-300)
        assert np.max(np.abs(theirs[name] - reference[name])) <= 1e-12 * scale, name
