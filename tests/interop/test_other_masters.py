"""The same FMUs under Ecos (ecospy) and libcosim (libcosimpy): the traces of this project's
Jacobi master with its default initialization (`exchange`) agree with theirs to round-off.

Both masters read the FMUs' outputs in initialization mode and pass them on along the
connections before the FMUs leave initialization; the FMUs compute those outputs from the
values set so far (fmus/slave_support.py), so the controller starts from the plant's
initial outputs with its holding command, as with `exchange`. Without the exchange
(`initialization: none`) the first step differs (0 V for 0.1 ms)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from orchestration import external_masters, master
from orchestration.runner import ensure_default_fmus, make_slaves
from orchestration.scenario import load

pytestmark = pytest.mark.integration

SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "upshift_1_2.yaml"
TOLERANCE = 1e-9  # relative to each signal's largest magnitude; measured ≤ 8e-13


@pytest.fixture(scope="module")
def scenario():
    s = load(SCENARIO)
    # long enough for the release, dog release and free fly of the 1→2 shift requested at 0.1 s
    s = dataclasses.replace(
        s, coupling="jacobi", initialization="exchange", stop_time=0.4, n_steps=4000
    )
    ensure_default_fmus(s, quiet=True)
    return s


def _ours(scenario):
    plant, controller = make_slaves(scenario, "fmu")
    result = master.run(scenario, plant, controller)
    assert result.error is None
    return {n: result.trace[1:, master.SIGNALS.index(n)] for n in external_masters.SIGNALS}


@pytest.fixture(scope="module")
def ours(scenario):
    return _ours(scenario)


@pytest.mark.parametrize("runner", ["run_ecos", "run_libcosim"])
def test_other_master_matches_our_jacobi(scenario, ours, runner):
    pytest.importorskip("ecospy" if runner == "run_ecos" else "libcosimpy")
    theirs = getattr(external_masters, runner)(scenario)
    for name in external_masters.SIGNALS:
        scale = max(np.max(np.abs(ours[name])), 1e-300)
        deviation = np.max(np.abs(theirs[name] - ours[name])) / scale
        assert deviation < TOLERANCE, (runner, name, deviation)
    # the run really shifted: the release and the sleeve's travel are in the traces
    assert np.min(ours["sleeve_position"]) < 8e-3  # pulled out of gear 1 (full travel 9 mm)
    assert np.max(np.abs(ours["vehicle_jerk"])) > 20.0


def test_without_the_exchange_the_first_step_differs(scenario, ours):
    none = _ours(dataclasses.replace(scenario, initialization="none"))
    first = abs(none["motor_current"][0] - ours["motor_current"][0])
    assert first > 50.0  # 0 V for the first 0.1 ms without the exchange: a current dip of ~88 A
    v = np.max(np.abs(none["vehicle_speed"] - ours["vehicle_speed"]))
    assert v < 1e-3  # m/s: the dip is recovered within a few milliseconds
