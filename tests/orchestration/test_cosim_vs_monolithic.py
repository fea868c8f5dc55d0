"""CI's promise: for every scenario in scenarios/, the co-simulation of the packed FMUs and the
monolithic reference (the same src/ objects, no FMI) agree to 1e-9 relative on every recorded
signal, under both coupling schemes."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from camt.orchestration.cosim import master
from camt.orchestration.running.compare import compare
from camt.orchestration.running.runner import ensure_default_fmus, make_slaves
from camt.orchestration.scenario.language import load

pytestmark = pytest.mark.integration

SCENARIOS = sorted((Path(__file__).resolve().parents[2] / "scenarios").glob("*.yaml"))
RTOL = 1e-9


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_cosimulation_matches_the_monolithic_reference(path, coupling):
    scenario = dataclasses.replace(load(path), coupling=coupling)
    ensure_default_fmus(scenario, quiet=True)
    runs = {}
    for backend in ("fmu", "monolithic"):
        plant, controller = make_slaves(scenario, backend)
        result = master.run(scenario, plant, controller)
        assert result.error is None, result.error
        assert result.steps_done == scenario.n_steps
        runs[backend] = {n: result.trace[:, k] for k, n in enumerate(master.SIGNALS)}
    stages = set(np.unique(runs["fmu"]["shift_stage"]).astype(int))
    assert {1, 2, 3, 4, 5} <= stages  # the scenario shifts: a trivial run proves nothing
    deviations = compare(runs["fmu"], runs["monolithic"], rtol=RTOL, atol=0.0)
    worst = max(deviations, key=lambda d: d.max_rel)
    assert all(d.ok for d in deviations), f"{worst.signal}: {worst.max_rel:.3e} at t = {worst.time}"


def test_the_two_couplings_really_differ():
    """Negative control: Jacobi's extra step of delay shows in the traces (the comparison
    above would not notice a backend that ignored the coupling setting)."""
    scenario = load(SCENARIOS[0])
    traces = []
    for coupling in ("gauss-seidel", "jacobi"):
        s = dataclasses.replace(scenario, coupling=coupling, n_steps=2000, stop_time=0.2)
        plant, controller = make_slaves(s, "monolithic")
        traces.append(master.run(s, plant, controller).trace)
    k = master.SIGNALS.index("motor_current")
    assert np.max(np.abs(traces[0][:, k] - traces[1][:, k])) > 1e-6
