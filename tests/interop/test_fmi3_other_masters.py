"""FMI 3.0 FMUs under the other masters (issue 17, item 4).

Ecos (ecospy) loads the FMI 3 builds and runs the 1→2 upshift with them, alone and mixed
with the FMI 2 builds, giving the FMI 2 pair's Ecos traces and this project's Jacobi traces;
libcosim (libcosimpy 0.0.6) does not load FMI 3.0 (it crashes on one), so
external_masters.run_libcosim refuses an FMI 3 FMU by name before libcosim sees it.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from camt.orchestration.cosim import master
from camt.orchestration.interop import external_masters
from camt.orchestration.running.runner import make_slaves
from camt.orchestration.scenario.language import Component, load

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
TOLERANCE = 1e-9  # as tests/interop/test_other_masters.py (relative to the signal's scale)


@pytest.fixture(scope="module")
def fmus(project_fmu_dir, project_fmi3_fmu_dir) -> dict:
    out = project_fmi3_fmu_dir  # built once per session (conftest.py)
    return {("plant", 2): project_fmu_dir / "CamtPlant.fmu",
            ("controller", 2): project_fmu_dir / "ShiftController.fmu",
            ("plant", 3): out / "CamtPlant-fmi3.fmu",
            ("controller", 3): out / "ShiftController-fmi3.fmu"}  # fmt: skip


def _with(scenario, fmus, plant: int, controller: int):
    def component(c: Component, path: Path) -> Component:
        return dataclasses.replace(c, fmu=path, default_fmu=False)

    return dataclasses.replace(
        scenario,
        plant=component(scenario.plant, fmus["plant", plant]),
        controller=component(scenario.controller, fmus["controller", controller]),
    )


@pytest.fixture(scope="module")
def upshift(fmus):
    s = load(ROOT / "scenarios" / "upshift_1_2.yaml")
    return dataclasses.replace(s, coupling="jacobi", initialization="exchange")


def _ours(scenario) -> dict:
    plant, controller = make_slaves(scenario, "fmu")
    result = master.run(scenario, plant, controller)
    assert result.error is None
    return {n: result.trace[1:, master.SIGNALS.index(n)] for n in external_masters.SIGNALS}


@pytest.mark.parametrize("versions", [(3, 3), (3, 2), (2, 3)],
                         ids=["fmi3+fmi3", "fmi3 plant+fmi2 controller",
                              "fmi2 plant+fmi3 controller"])  # fmt: skip
def test_ecos_runs_the_fmi3_fmus_with_the_fmi2_traces(versions, upshift, fmus):
    pytest.importorskip("ecospy")
    theirs = external_masters.run_ecos(_with(upshift, fmus, *versions))
    reference = external_masters.run_ecos(_with(upshift, fmus, 2, 2))
    ours = _ours(_with(upshift, fmus, 2, 2))
    assert ours["engaged_gear"][-1] == 2 and set(np.unique(ours["shift_stage"])) == set(range(6))
    for name in external_masters.SIGNALS:
        scale = max(float(np.max(np.abs(ours[name]))), 1e-300)
        assert np.max(np.abs(theirs[name] - reference[name])) <= 1e-12 * scale, name
        assert np.max(np.abs(theirs[name] - ours[name])) <= TOLERANCE * scale, name


@pytest.mark.parametrize("versions", [(3, 2), (2, 3)], ids=["fmi3 plant", "fmi3 controller"])
def test_libcosim_is_not_given_an_fmi3_fmu(versions, upshift, fmus):
    pytest.importorskip("libcosimpy")
    role = "plant" if versions[0] == 3 else "controller"
    message = (rf"libcosim: the {role} FMU \S+-fmi3\.fmu is FMI 3\.0; libcosim \(libcosimpy "
               r"0\.0\.6\) loads FMI 1\.0 and 2\.0 FMUs only")  # fmt: skip
    with pytest.raises(ValueError, match=message):
        external_masters.run_libcosim(_with(upshift, fmus, *versions))
