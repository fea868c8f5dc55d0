"""Container FMUs of the system reproduce this project's Jacobi co-simulation of the FMUs over
a whole 1→2 upshift and 2→1 downshift with tabulated torque demand and grade
(scenarios/up_down.yaml):

* `camt export-fmu` (fmpy's container FMU) with the scenario's driver inside runs the
  scenario with no input file; without the driver (`driver=False`) the driver's three
  signals are inputs, given here as fmpy's input table;
* fmu-manipulation-toolbox's container of plant + controller (`fmucontainer -container
  links.csv:STEP`, its documented CSV rules: FMU, LINK, INPUT, OUTPUT, START).

Each container steps every component from t_k and then copies the connections (Jacobi), and
before the components leave initialization it copies the connections once, plant outputs
first: the plant's initial outputs reach the controller, whose bumpless holding command
reaches the plant — this project's `initialization: exchange`. The containers' time is a
running sum of h (ours is t0 + k·h): the controller and driver FMUs put it back on their
grid, so the traces agree to round-off (measured: bit-identical with the driver; fmpy's
interpolation of an input table rounds on its own).
"""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from camt.orchestration.cosim import master
from camt.orchestration.interop.container import export_system_fmu
from camt.orchestration.interop.ssp import CONNECTIONS
from camt.orchestration.running.runner import (
    ensure_default_fmus,
    make_slaves,
    plant_parameter_values,
)
from camt.orchestration.scenario.language import load

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "scenarios" / "upshift_1_2.yaml"
UP_DOWN = Path(__file__).resolve().parent / "scenarios" / "up_down.yaml"
TOLERANCE = 1e-9  # relative to each signal's largest magnitude; measured ≤ 5e-16
COMPARED = ("vehicle_speed", "vehicle_acceleration", "vehicle_jerk", "motor_speed",
            "motor_current", "sleeve_position", "engaged_gear", "motor_voltage", "shift_stage",
            "sleeve_force")  # fmt: skip


@pytest.fixture(scope="module")
def scenario():
    s = dataclasses.replace(load(UP_DOWN), coupling="jacobi", initialization="exchange")
    ensure_default_fmus(s, quiet=True)
    return s


@pytest.fixture(scope="module")
def ours(scenario):
    """This project's Jacobi trace of the FMUs; checks that both shifts ran to the end."""
    plant, controller = make_slaves(scenario, "fmu")
    result = master.run(scenario, plant, controller)
    assert result.error is None
    trace = result.trace
    gear = trace[:, master.SIGNALS.index("engaged_gear")]
    stage = trace[:, master.SIGNALS.index("shift_stage")]
    assert gear[12000] == 2 and gear[-1] == 1  # in 2nd before the downshift, in 1st at the end
    assert np.all(stage[11000:13000] == 0) and np.all(stage[-1000:] == 0)  # driving again
    assert set(np.unique(stage)) == {0, 1, 2, 3, 4, 5}
    return trace


def _compare(theirs, ours, names, where: str) -> None:
    """theirs[name] against ours (row k = t_k) for each name, ≤ TOLERANCE of its scale. The
    trace's row k + 1 holds a driver input set at t_k: theirs is shifted to match."""
    assert len(theirs) == len(ours), where
    for name in names:
        column = ours[:, master.SIGNALS.index(name)]
        got = theirs[name]
        if name in master.EXTERNAL:
            column, got = column[1:], got[:-1]
        scale = max(np.max(np.abs(column)), 1e-300)
        deviation = np.max(np.abs(got - column)) / scale
        assert deviation <= TOLERANCE, (where, name, deviation)


@pytest.fixture(scope="module")
def system_fmu(scenario, tmp_path_factory) -> Path:
    """The variant with the driver's three signals as inputs of the FMU."""
    out = tmp_path_factory.mktemp("container") / "System.fmu"
    return export_system_fmu(scenario, out, driver=False)


def test_system_fmu_is_valid_and_has_the_system_ports(system_fmu):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(system_fmu)) == []
    md = read_model_description(str(system_fmu))
    by_causality = {}
    for v in md.modelVariables:
        by_causality.setdefault(v.causality, []).append(v.name)
    assert by_causality["input"] == list(master.EXTERNAL)
    assert by_causality["output"] == [*master.PLANT_OUT, *master.CTL_OUT]
    # every parameter of both components is a parameter of the system
    from camt.controller.ports import PARAMETER_PORTS as CONTROLLER_PARAMETERS
    from camt.plant.ports import PARAMETER_PORTS as PLANT_PARAMETERS

    assert by_causality["parameter"] == [
        *(f"plant.{p.name}" for p in PLANT_PARAMETERS),
        *(f"controller.{p.name}" for p in CONTROLLER_PARAMETERS),
    ]
    starts = {v.name: v.start for v in md.modelVariables}
    assert float(starts["plant.initial_vehicle_speed"]) == 10.0  # the scenario's value


def _fmpy_inputs(scenario) -> np.ndarray:
    """The scenario's driver inputs as fmpy's input table: rows at every breakpoint of the
    tables and at every shift request. fmpy interpolates the real inputs linearly (the
    scenario's tables are piecewise linear) and takes a discrete input from the last row at
    or before t (a request at t is seen from the step at t on, as by this project's driver)."""
    shifts = sorted((s.at, s.gear) for s in scenario.shifts)
    times = sorted({0.0, *scenario.torque_demand.x, *scenario.grade.x, *(at for at, _ in shifts)})
    rows = []
    for t in times:
        request = ([0] + [gear for at, gear in shifts if at <= t])[-1]
        rows.append((t, scenario.torque_demand(t), request, scenario.grade(t)))
    dtype = [("time", float), ("torque_demand", float), ("gear_request", np.int32),
             ("road_grade", float)]  # fmt: skip
    return np.array(rows, dtype=dtype)


def _simulate(fmu: Path, scenario, names, **kwargs):
    from fmpy import simulate_fmu

    return simulate_fmu(str(fmu), stop_time=scenario.stop_time, step_size=scenario.step,
                        output_interval=scenario.step, output=list(names), **kwargs)  # fmt: skip


def test_system_fmu_under_fmpy_matches_the_cosimulation(scenario, ours, system_fmu):
    theirs = _simulate(system_fmu, scenario, COMPARED, input=_fmpy_inputs(scenario))
    np.testing.assert_allclose(theirs["time"], ours[:, 0], rtol=0, atol=1e-12)
    _compare(theirs, ours, COMPARED, "fmpy container, inputs")


def test_system_fmu_with_the_driver_runs_the_scenario_with_no_input(scenario, ours, tmp_path):
    from fmpy import read_model_description

    fmu = export_system_fmu(scenario, tmp_path / "System.fmu")
    md = read_model_description(str(fmu))
    assert not [v.name for v in md.modelVariables if v.causality == "input"]
    names = (*COMPARED, *master.EXTERNAL)
    _compare(_simulate(fmu, scenario, names), ours, names, "fmpy container, driver inside")


def test_fmutool_container_of_plant_and_controller_matches_the_cosimulation(
    scenario, ours, tmp_path
):
    """fmu-manipulation-toolbox's container (parallel mode: Jacobi) of the two FMUs, built by
    its `fmucontainer` command from CSV rules; the scenario's parameters as START rules."""
    pytest.importorskip("fmu_manipulation_toolbox")
    fmus = {"plant": scenario.plant.fmu.name, "controller": scenario.controller.fmu.name}
    for role in fmus:
        shutil.copy(getattr(scenario, role).fmu, tmp_path / fmus[role])
    rules = ["rule;from_fmu;from_port;to_fmu;to_port"]
    rules += [f"FMU;{name};;;" for name in fmus.values()]
    rules += [f"LINK;{fmus[a]};{out};{fmus[b]};{inp}" for a, out, b, inp in CONNECTIONS]
    rules += [f"INPUT;;{n};{fmus['controller']};{n}" for n in ("torque_demand", "gear_request")]
    rules += [f"INPUT;;road_grade;{fmus['plant']};road_grade"]
    rules += [f"OUTPUT;{fmus['plant']};{n};;{n}" for n in COMPARED if n in master.PLANT_OUT]
    rules += [f"OUTPUT;{fmus['controller']};{n};;{n}" for n in COMPARED if n in master.CTL_OUT]
    values = {
        "plant": plant_parameter_values(scenario),
        "controller": scenario.controller.parameters,
    }
    for role, chosen in values.items():
        for key, value in chosen.items():
            literal = str(int(value)) if isinstance(value, bool | int) else repr(float(value))
            rules.append(f"START;{fmus[role]};{key};{literal};")
    (tmp_path / "system.csv").write_text("\n".join(rules) + "\n")
    tool = Path(sys.executable).parent / "fmucontainer"
    proc = subprocess.run(
        [str(tool), "-container", f"system.csv:{scenario.step!r}", "-fmu-directory", str(tmp_path)],
        cwd=tmp_path, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    theirs = _simulate(tmp_path / "system.fmu", scenario, COMPARED, input=_fmpy_inputs(scenario))
    _compare(theirs, ours, COMPARED, "fmu-manipulation-toolbox container")


def test_export_fmu_command(tmp_path, capsys):
    from camt.orchestration.cli import main

    out = tmp_path / "System.fmu"
    assert main(["export-fmu", str(SCENARIO), "-o", str(out)]) == 0
    assert out.exists() and "valid by fmpy's validation" in capsys.readouterr().out
    bad = tmp_path / "bad.yaml"
    bad.write_text(SCENARIO.read_text().replace("step: 1.0e-4", "step: -1.0e-4"))
    assert main(["export-fmu", str(bad), "-o", str(tmp_path / "bad.fmu")]) == 2
    assert "simulation.step" in capsys.readouterr().err
    assert not (tmp_path / "bad.fmu").exists()
