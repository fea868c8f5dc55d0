"""The porting oracle: the current code reproduces the golden traces of every shipped scenario.

The golden files (``tests/golden/data``, recorded by ``make golden`` from the commit stored
in each file: 46c2e2d, the last pure-Python implementation) hold every signal of the
monolithic backend at a decimated rate plus full-rate windows around each stage change. Each
scenario is rerun here and every stored row compared, signal by signal, relative to that
signal's scale over the run (its largest magnitude): a port of the physics or the controller
that changes a trace by more than RTOL of a signal's range fails, and names the signal, the
time and both values.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from orchestration.runner import simulate
from orchestration.scenario import load

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
GOLDEN = sorted((HERE / "data").glob("*.npz"))
#: Largest deviation allowed, relative to each signal's largest magnitude over the run.
RTOL = 1e-12


def test_every_shipped_scenario_has_a_golden_file():
    shipped = {p.stem for p in (ROOT / "scenarios").glob("*.yaml")}
    assert shipped == {p.stem for p in GOLDEN}, "run `make golden` to record the missing ones"


@pytest.mark.parametrize("golden", GOLDEN, ids=[p.stem for p in GOLDEN])
def test_scenario_reproduces_its_golden_trace(golden):
    g = np.load(golden)
    signals = [str(s) for s in g["signals"]]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = simulate(load(ROOT / "scenarios" / f"{golden.stem}.yaml"), "monolithic")
    assert result.error is None, result.error
    trace = result.trace
    assert len(trace) == int(g["n_rows"])
    assert list(_signals()) == signals
    now, then = trace[g["rows"]], g["values"]
    scale = np.max(np.abs(then), axis=0)
    scale[scale == 0.0] = 1.0
    deviation = np.abs(now - then) / scale
    worst = np.unravel_index(np.argmax(deviation), deviation.shape)
    row, column = worst
    assert deviation[worst] <= RTOL, (
        f"{golden.stem}: {signals[column]} at t = {then[row, 0]!r} s is {now[worst]!r}, "
        f"golden {then[worst]!r} (deviation {deviation[worst]:.3g} of the signal's scale "
        f"{scale[column]:.6g}; golden from commit {g['commit']})"
    )


def _signals():
    from orchestration import master

    return master.SIGNALS
