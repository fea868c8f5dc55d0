"""`events: align` (issue 17, item 3): the FMI 3 plant returns early at the events its core
locates inside a step, with event mode; the master adds those points.

Oracles: the plant core's own event list (the monolithic backend runs the same C core
in-process and reports each located event with its time and kind), the grid run's trace
(an early return only splits a step: the communication grid's values stay within the
road-load re-linearization of the extra points), and FMI 3's state machine.
"""

from __future__ import annotations

import ctypes
import dataclasses
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from camt.orchestration.cli import main
from camt.orchestration.cosim import master
from camt.orchestration.running.runner import make_slaves, read_trace
from camt.orchestration.scenario.language import ScenarioError, load

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
H = 1.0e-4
#: how far past its event an early return ends (plant_to_event.h: 1e-9·h plus ulps)
OVERSHOOT = 1e-9 * H + 64 * np.spacing(2.0)


@pytest.fixture(scope="module")
def fmi3(project_fmi3_fmu_dir) -> Path:
    out = project_fmi3_fmu_dir  # built once per session (conftest.py)
    return out


def _scenario(folder: Path, fmi3: Path, name: str = "align", events: str = "align",
              coupling: str = "gauss-seidel", plant: str | None = None) -> Path:  # fmt: skip
    # the kinematic engagement model (engagement_model 0): these tests name its events (unmesh,
    # neutral, lock, mesh at their sleeve levels); the force model, the default since issue 15,
    # locates other ones (contact, indexing, impact, stick) and is not covered here yet
    plant = plant or f"{{fmu: {fmi3 / 'CamtPlant-fmi3.fmu'}, parameters: {{engagement_model: 0}}}}"
    path = folder / f"{name}.yaml"
    path.write_text(
        f"name: {name}\n"
        f"plant: {plant}\n"
        f"controller: {{fmu: {fmi3 / 'ShiftController-fmi3.fmu'}, parameters: {{t_D: 0.2}}}}\n"
        f"simulation: {{step: {H}, stop_time: 1.5, coupling: {coupling}, events: {events}}}\n"
        "initial: {gear: 1, vehicle_speed: 10.0}\n"
        "driver: {torque_demand: 200.0, shifts: [{at: 0.1, gear: 2}]}\n"
        "record: {interval: 1.0e-4}\n"
    )
    return path


def _run(scenario) -> master.RunResult:
    plant, controller = make_slaves(scenario, "fmu")
    result = master.run(scenario, plant, controller)
    assert result.error is None, result.error
    return result


@pytest.fixture(scope="module")
def runs(fmi3, tmp_path_factory) -> dict:
    """Per coupling: the align run, the grid run, the core's events (monolithic, grid)."""
    folder = tmp_path_factory.mktemp("align_runs")
    out = {}
    for coupling in ("gauss-seidel", "jacobi"):
        scenario = load(_scenario(folder, fmi3, f"align_{coupling}", coupling=coupling))
        grid = dataclasses.replace(scenario, events="grid")
        plant, controller = make_slaves(grid, "monolithic")
        core = master.run(grid, plant, controller)
        assert core.error is None
        out[coupling] = (_run(scenario), _run(grid), core.plant_events)
    return out


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
def test_each_event_inside_a_step_is_an_early_return_at_its_time(coupling, runs):
    align, _, core_events = runs[coupling]
    inside = [e for e in core_events if abs(e.time / H - round(e.time / H)) > 1e-6]
    # the shift's events: release/grab of the dog, unmesh, neutral, lock, mesh
    assert {e.kind for e in inside} >= {"unmesh", "neutral", "lock", "mesh"}
    times = align.event_rows[:, 0]
    assert len(times) == len(inside)
    for e, t in zip(inside, times, strict=True):
        # just past the event (its discrete change done), never before it
        assert 0.0 < t - e.time <= OVERSHOOT + 2e-12, (e, t)
    # an event at a communication point (the cone contact at a step start) is no early return
    assert any(abs(e.time / H - round(e.time / H)) <= 1e-6 for e in core_events)


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
def test_the_row_at_an_event_shows_the_state_after_it(coupling, runs):
    align, _, core_events = runs[coupling]
    rows = {round(r[0], 9): r for r in align.event_rows}
    gear = master.SIGNALS.index("engaged_gear")
    x = master.SIGNALS.index("sleeve_position")
    inside = [e for e in core_events if abs(e.time / H - round(e.time / H)) > 1e-6]
    kinds = {e.kind: rows[round(r, 9)] for e, r in zip(inside, align.event_rows[:, 0],
                                                     strict=True)}  # fmt: skip
    assert kinds["unmesh"][gear] == 0 and kinds["mesh"][gear] == 2
    # at the sleeve levels of the events (the engagement geometry: 6 mm mesh, 0.1 mm neutral)
    assert kinds["mesh"][x] == pytest.approx(6e-3, abs=1e-9)
    assert kinds["unmesh"][x] == pytest.approx(6e-3, abs=1e-9)
    assert kinds["neutral"][x] == pytest.approx(1e-4, abs=1e-9)


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
def test_the_communication_grid_keeps_the_grid_runs_values(coupling, runs):
    """Splitting a step at an event re-linearizes the road load there and nothing else: the
    grid rows agree with the grid run far below the co-simulation's own error (~1e-9 of
    the scale against the fine reference, camt.orchestration.studies.event_alignment)."""
    align, grid, _ = runs[coupling]
    assert align.trace.shape == grid.trace.shape
    np.testing.assert_array_equal(align.trace[:, 0], grid.trace[:, 0])
    for k, name in enumerate(master.SIGNALS):
        scale = max(1.0, float(np.nanmax(np.abs(grid.trace[:, k]))))
        assert np.nanmax(np.abs(align.trace[:, k] - grid.trace[:, k])) <= 1e-10 * scale, name
    # the discrete signals (gears, stages) are the same at every point
    for name in ("engaged_gear", "gear_select", "shift_stage", "engagement_state"):
        k = master.SIGNALS.index(name)
        np.testing.assert_array_equal(align.trace[:, k], grid.trace[:, k])


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
def test_before_the_first_event_the_align_run_is_the_grid_run_bit_for_bit(coupling, runs):
    """The same computation until the first early return: the align loop hands the plant h
    itself for a whole step (not (k+1)·h − k·h, an ulp off: that alone departed by 7e-15 in
    sleeve_position before the first event)."""
    align, grid, _ = runs[coupling]
    first = int(np.searchsorted(grid.trace[:, 0], align.event_rows[0, 0]))
    np.testing.assert_array_equal(align.trace[:first], grid.trace[:first])


def test_camt_run_writes_the_event_rows_into_the_trace(fmi3, tmp_path, capsys):
    scenario = _scenario(tmp_path, fmi3)
    assert main(["run", str(scenario), "--out", str(tmp_path / "out"), "--quiet"]) == 0, (
        capsys.readouterr().err
    )
    manifest = json.loads((tmp_path / "out" / "run.json").read_text())
    points = manifest["event_points"]
    assert manifest["events"] == "align" and points >= 4  # at least unmesh, neutral, lock, mesh
    t = read_trace(tmp_path / "out" / "traces.csv")["time"]
    assert len(t) == 15001 + points and np.all(np.diff(t) > 0)  # in time order
    off_grid = t[np.abs(t / H - np.round(t / H)) > 1e-6]
    assert len(off_grid) == points


def test_events_is_validated_and_names_its_key(fmi3, project_fmu_dir, tmp_path):
    with pytest.raises(ScenarioError, match=r"simulation\.events: 'aligned' is not one of grid, "
                       r"align"):  # fmt: skip
        load(_scenario(tmp_path, fmi3, "bad", events="aligned"))
    default = tmp_path / "default.yaml"
    default.write_text("name: d\nsimulation: {step: 1.0e-4, stop_time: 0.1, events: align}\n")
    with pytest.raises(ScenarioError, match=r"simulation\.events.*the default plant is FMI 2\.0"):
        load(default)
    fmi2 = f"{{fmu: {project_fmu_dir / 'CamtPlant.fmu'}}}"
    with pytest.raises(ScenarioError, match=r"CamtPlant\.fmu cannot \(FMI 2\.0\)"):
        load(_scenario(tmp_path, fmi3, "fmi2", plant=fmi2))
    # grid is the default: no key, fixed communication points
    assert load(_scenario(tmp_path, fmi3, "grid", events="grid")).events == "grid"


def test_the_monolithic_backend_cannot_align(fmi3, tmp_path):
    scenario = load(_scenario(tmp_path, fmi3))
    plant, controller = make_slaves(scenario, "monolithic")
    with pytest.raises(ValueError, match="events: align needs a plant slave that may return"):
        master.run(scenario, plant, controller)


# ---------------------------------------------------------------------- the FMU, raw
def _raw(fmi3: Path, tmp: Path, **flags):
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Slave

    path = fmi3 / "CamtPlant-fmi3.fmu"
    md = read_model_description(str(path))
    folder = extract(str(path), unzipdir=str(tmp / "raw"))
    log = []
    slave = FMU3Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier="CamtPlant",
                      instanceName="p")  # fmt: skip
    slave.instantiate(loggingOn=True, logMessage=lambda env, status, cat, msg: log.append(
        msg.decode()), **flags)  # fmt: skip
    return md, slave, log


def test_the_event_mode_state_machine(fmi3, tmp_path):
    _, slave, log = _raw(fmi3, tmp_path, eventModeUsed=True, earlyReturnAllowed=True)
    f, c = slave._functions, slave.component
    slave.enterInitializationMode(startTime=0.0, stopTime=1.0)
    slave.exitInitializationMode()  # eventModeUsed: the start is an event
    flags = [ctypes.c_bool() for _ in range(3)] + [ctypes.c_double()]
    refs = [ctypes.byref(x) for x in flags]
    assert f["fmi3DoStep"](c, 0.0, H, True, *refs) == 3
    assert log[-1] == ("fmi3DoStep refused in state eventMode: allowed only in state stepMode, "
                       "after fmi3ExitInitializationMode")  # fmt: skip
    slave.fmi3Reset(c)
    slave.enterInitializationMode(startTime=0.0, stopTime=1.0)
    slave.exitInitializationMode()
    needs, terminate, _, _, defined, _ = slave.updateDiscreteStates()
    assert (needs, terminate, defined) == (False, False, False)
    # an FMU state saved in eventMode comes back in eventMode
    state = slave.getFMUState()
    slave.enterStepMode()
    assert f["fmi3UpdateDiscreteStates"](c, *[ctypes.byref(ctypes.c_bool()) for _ in range(5)],
                                         ctypes.byref(ctypes.c_double())) == 3  # fmt: skip
    assert log[-1] == "fmi3UpdateDiscreteStates refused in state stepMode: allowed only in " \
                      "state eventMode"  # fmt: skip
    slave.setFMUState(state)
    slave.enterStepMode()
    event, terminate, early, last = slave.doStep(0.0, H)
    assert (event, terminate, early, last) == (False, False, False, H)  # nothing happens here
    slave.enterEventMode()
    slave.enterStepMode()
    slave.terminate()
    slave.freeInstance()


def test_the_fmu_declares_what_it_does(fmi3):
    import xml.etree.ElementTree as ET

    with zipfile.ZipFile(fmi3 / "CamtPlant-fmi3.fmu") as z:
        cs = ET.fromstring(z.read("modelDescription.xml")).find("CoSimulation")
    assert cs.get("mightReturnEarlyFromDoStep") == cs.get("hasEventMode") == "true"
    assert cs.get("canHandleVariableCommunicationStepSize") == "true"  # the shortened steps


def test_the_measurement_reports_what_the_readme_says(fmi3, tmp_path):
    """camt.orchestration.studies.event_alignment (the README's command) on the 1→2 upshift: every
    event
    inside a step is found on the grid no closer than the next communication point allows
    (an error up to h) and by align within 2e-12 s of the fine reference."""
    from camt.orchestration.studies.event_alignment import report, study

    r = study(load(_scenario(tmp_path, fmi3, events="grid")), repeat=1, fine=4)
    inside = [e for e in r["events"] if not e["on_grid"]]
    assert len(inside) == r["early_returns"] >= 4  # at least unmesh, neutral, lock, mesh
    for e in inside:
        assert 0.0 < e["grid"] - e["reference"] <= H
        assert abs(e["align"] - e["reference"]) < 2e-12
    moved, _ = r["metrics"][1]
    assert moved < 1e-9  # the per-shift metrics barely move
    assert f"early returns of the align run: {len(inside)}" in report(r)
