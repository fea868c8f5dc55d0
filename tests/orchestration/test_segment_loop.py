"""The master's C segment loop (orchestration/cosim/native/segment_loop.c) is its Python loop.

The steps between two stops run in one foreign call, for the monolithic backend's in-process
cores and for the native FMUs; every test here runs the same scenario twice, once with the C
loop and once with the Python loop only (``master._segment_loop`` patched to None), and
requires the two to be bit for bit the same: the trace (every row, NaN where nothing was
recorded), the plant's and the controller's event logs, and on a failure the error, its step
and the rows kept.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from camt.orchestration.cosim import master
from camt.orchestration.cosim.native import segment_loop
from camt.orchestration.cosim.slaves import SlaveError
from camt.orchestration.running import runner
from camt.orchestration.scenario.language import load

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"

pytestmark = pytest.mark.skipif(segment_loop.library() is None, reason="no C compiler")


def _run(scenario, python_only: bool, monkeypatch, progress=None, backend="monolithic"):
    with monkeypatch.context() as m:
        if python_only:
            m.setattr(master, "_segment_loop", lambda *a: None)
        else:  # the C loop must be what runs
            real = master._segment_loop
            made = []
            m.setattr(master, "_segment_loop", lambda *a: made.append(real(*a)) or made[-1])
        plant, controller = runner.make_slaves(scenario, backend)
        result = master.run(scenario, plant, controller, progress=progress)
        if not python_only:
            assert made and made[0] is not None, "the C loop did not apply"
    return result


def _same(a, b) -> None:
    assert a.trace.shape == b.trace.shape
    assert np.array_equal(a.trace, b.trace, equal_nan=True)
    assert a.steps_done == b.steps_done
    assert a.plant_events == b.plant_events
    assert a.controller_events == b.controller_events


@pytest.mark.parametrize(
    "coupling, order",
    [("gauss-seidel", ("plant", "controller")), ("gauss-seidel", ("controller", "plant")),
     ("jacobi", ("plant", "controller"))],
)  # fmt: skip
def test_upshift_and_downshift_bit_for_bit(coupling, order, monkeypatch):
    """A 1→2 upshift and the paper's 2→1 downshift: events in the plant (cone lock, mesh,
    dog release/grab) and the controller (every stage change) stop the C loop mid-step."""
    for name in ("upshift_1_2.yaml", "paper_fig6_td20.yaml"):
        scenario = dataclasses.replace(load(SCENARIOS / name), coupling=coupling, order=order)
        c, py = _run(scenario, False, monkeypatch), _run(scenario, True, monkeypatch)
        assert c.error is None and py.error is None
        assert c.plant_events and c.controller_events
        _same(c, py)


def test_a_failure_inside_the_c_loop_is_the_python_loops(monkeypatch):
    """The plant's clock moved behind the master's back between two segments: the next
    plant step fails inside the C loop with the same SlaveError, at the same step, with the
    same rows kept as in the Python loop."""
    scenario = load(SCENARIOS / "upshift_1_2.yaml")
    results = []
    for python_only in (False, True):
        slaves = {}

        def progress(done, total, slaves=slaves):
            if done == 4000:  # between two segments: shift the plant core's time by 1 s
                slaves["plant"]._plant._core.state.time += 1.0

        plant, controller = runner.make_slaves(scenario, "monolithic")
        slaves["plant"] = plant
        with monkeypatch.context() as m:
            if python_only:
                m.setattr(master, "_segment_loop", lambda *a: None)
            results.append(master.run(scenario, plant, controller, progress=progress))
    c, py = results
    assert isinstance(c.error, SlaveError) and isinstance(py.error, SlaveError)
    assert str(c.error) == str(py.error)
    assert "plant (python): step at t = 0.4" in str(c.error)
    assert c.steps_done == py.steps_done == 4000
    _same(c, py)


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
def test_native_fmus_bit_for_bit(coupling, monkeypatch):
    """The project's native FMUs through the exchange helper: a 1→2 upshift."""
    scenario = dataclasses.replace(load(SCENARIOS / "upshift_1_2.yaml"), coupling=coupling)
    runner.ensure_default_fmus(scenario, quiet=True)
    c = _run(scenario, False, monkeypatch, backend="fmu")
    py = _run(scenario, True, monkeypatch, backend="fmu")
    assert c.error is None and py.error is None
    _same(c, py)


def test_an_fmu_failure_inside_the_c_loop_is_the_python_loops(monkeypatch):
    """The plant FMU refuses a step (the controller's gear_select in the master's signal
    vector made 9 between two segments): the same SlaveError at the same step, with the
    same rows kept, as the Python loop."""
    scenario = load(SCENARIOS / "upshift_1_2.yaml")
    runner.ensure_default_fmus(scenario, quiet=True)
    results = []
    for python_only in (False, True):
        plant, controller = runner.make_slaves(scenario, "fmu")

        def progress(done, total, controller=controller):
            if done == 4000:  # controller.outputs is its part of the master's signal vector
                controller.outputs[master.CTL_OUT.index("gear_select")] = 9

        with monkeypatch.context() as m:
            if python_only:
                m.setattr(master, "_segment_loop", lambda *a: None)
            results.append(master.run(scenario, plant, controller, progress=progress))
    c, py = results
    assert isinstance(c.error, SlaveError) and isinstance(py.error, SlaveError)
    assert str(c.error) == str(py.error)
    assert "gear" in str(c.error) and c.steps_done == 4000
    _same(c, py)
