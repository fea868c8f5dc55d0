"""The same FMUs under Ecos (ecospy) and libcosim (libcosimpy): the traces of this project's
Jacobi master with its default initialization (`exchange`) agree with theirs to round-off
over complete shifts, up and down (request, release, disengage, speed synchronization,
engage, reinstatement, back to driving).

Both masters read the FMUs' outputs in initialization mode and pass them on along the
connections before the FMUs leave initialization; the FMUs compute those outputs from the
values set so far, so the controller starts from the plant's initial outputs with its
holding command, as with `exchange`. Without the exchange (`initialization: none`) the
first step differs (0 V for 0.1 ms).

Each master does its own time arithmetic (Ecos: a running sum of h; libcosim: integer
nanoseconds); the controller FMU puts t back on its sample grid, so a stage boundary that
falls on a whole number of steps is decided the same way under each of them
(orchestration/interop/external_masters.py). Before it did, Ecos began the engage stage of the 1→2
upshift one step late (1e-2 relative from 0.69 s on) — a comparison that stopped at 0.4 s,
before the engage stage, did not see it."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from camt.orchestration.cosim import master
from camt.orchestration.interop import external_masters
from camt.orchestration.running.runner import ensure_default_fmus, make_slaves
from camt.orchestration.scenario.language import load

pytestmark = pytest.mark.integration

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
TOLERANCE = 1e-9  # relative to each signal's largest magnitude; measured ≤ 8e-13
#: a 2→1 downshift at 10 m/s with 100 N·m demand: the same stages the other way
DOWNSHIFT = """\
name: downshift_2_1
description: 2→1 downshift at 100 N·m demand, all stage durations 0.2 s (t_D)
controller:
  parameters:
    t_D: 0.2
simulation: {step: 1.0e-4, stop_time: 1.5, coupling: jacobi}
initial: {gear: 2, vehicle_speed: 10.0}
driver:
  torque_demand: 100.0
  shifts:
    - {at: 0.1, gear: 1}
"""


def _scenario(name: str, tmp_path_factory):
    if name == "upshift_1_2":
        path = SCENARIOS / "upshift_1_2.yaml"
    else:
        path = tmp_path_factory.mktemp("scenario") / "downshift_2_1.yaml"
        path.write_text(DOWNSHIFT)
    s = dataclasses.replace(load(path), coupling="jacobi", initialization="exchange")
    ensure_default_fmus(s, quiet=True)
    return s


def _ours(scenario):
    plant, controller = make_slaves(scenario, "fmu")
    result = master.run(scenario, plant, controller)
    assert result.error is None
    return {n: result.trace[1:, master.SIGNALS.index(n)] for n in external_masters.SIGNALS}


@pytest.fixture(scope="module", params=["upshift_1_2", "downshift_2_1"])
def case(request, tmp_path_factory):
    s = _scenario(request.param, tmp_path_factory)
    ours = _ours(s)
    # the whole shift is in the run: it went back to driving in the target gear well before
    # the end, through every stage (1 release … 5 reinstatement)
    target = s.shifts[0].gear
    stage = ours["shift_stage"]
    assert set(np.unique(stage)) == {0, 1, 2, 3, 4, 5}, np.unique(stage)
    assert ours["engaged_gear"][-1] == target
    assert np.all(stage[-1000:] == 0)  # the last 0.1 s: driving
    return s, ours


@pytest.mark.parametrize("runner", ["run_ecos", "run_libcosim"])
def test_other_master_matches_our_jacobi_over_the_whole_shift(case, runner):
    pytest.importorskip("ecospy" if runner == "run_ecos" else "libcosimpy")
    scenario, ours = case
    theirs = getattr(external_masters, runner)(scenario)
    for name in external_masters.SIGNALS:
        scale = max(np.max(np.abs(ours[name])), 1e-300)
        difference = np.abs(theirs[name] - ours[name])
        first = np.flatnonzero(difference > TOLERANCE * scale)
        where = f"first at t = {(first[0] + 1) * scenario.step:.4f} s" if first.size else ""
        assert not first.size, (runner, scenario.name, name, difference.max() / scale, where)


def test_without_the_exchange_the_first_step_differs(tmp_path_factory):
    s = dataclasses.replace(_scenario("upshift_1_2", tmp_path_factory), stop_time=0.05, n_steps=500)
    exchange = _ours(s)
    none = _ours(dataclasses.replace(s, initialization="none"))
    first = abs(none["motor_current"][0] - exchange["motor_current"][0])
    assert first > 50.0  # 0 V for the first 0.1 ms without the exchange: a current dip of ~88 A
    v = np.max(np.abs(none["vehicle_speed"] - exchange["vehicle_speed"]))
    assert v < 1e-3  # m/s: the dip is recovered within a few milliseconds


def test_the_controller_fmu_is_indifferent_to_the_hosts_time_arithmetic(tmp_path_factory):
    """The Ecos finding in small: ShiftController.fmu alone, replaying the inputs of our
    Jacobi run of the 1→2 upshift, stepped once at t = k·h (this project's master) and once
    at a running sum of h (Ecos's fixed-step algorithm), gives our trace's commands exactly
    both times — through the engage stage, which began one step late under a running sum
    before the FMU put t back on its sample grid."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    # to just past the engage stage's start (t = 0.6854 s), where a running sum went wrong
    s = dataclasses.replace(_scenario("upshift_1_2", tmp_path_factory), stop_time=0.75,
                            n_steps=7500)  # fmt: skip
    plant, controller = make_slaves(s, "fmu")
    result = master.run(s, plant, controller)
    assert result.error is None
    trace = result.trace
    path = s.controller.fmu
    md = read_model_description(str(path))
    vr = {v.name: (v.valueReference, v.type) for v in md.modelVariables}
    unzipped = extract(str(path), str(tmp_path_factory.mktemp("controller")))
    inputs = master.CTL_IN
    column = {n: master.SIGNALS.index(n) for n in (*inputs, *master.CTL_OUT)}

    def replay(time_of) -> np.ndarray:
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, instanceName="controller",
                        modelIdentifier=md.coSimulation.modelIdentifier)  # fmt: skip
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        for key, value in s.controller.parameters.items():
            ref, kind = vr[key]
            (fmu.setInteger if kind == "Integer" else fmu.setReal)([ref], [value])
        reals = [n for n in inputs if vr[n][1] == "Real"]
        ints = [n for n in inputs if vr[n][1] == "Integer"]
        real_out = [n for n in master.CTL_OUT if vr[n][1] == "Real"]
        int_out = [n for n in master.CTL_OUT if vr[n][1] == "Integer"]
        where = [master.CTL_OUT.index(n) for n in (*real_out, *int_out)]

        def set_inputs(k: int) -> None:
            # the plant's outputs at t_k (row k) and the driver's at t_k (row k + 1)
            value = {n: trace[k + (n in master.EXTERNAL), column[n]] for n in inputs}
            fmu.setReal([vr[n][0] for n in reals], [value[n] for n in reals])
            fmu.setInteger([vr[n][0] for n in ints], [int(value[n]) for n in ints])

        fmu.enterInitializationMode()
        set_inputs(0)  # the initialization exchange: the plant's initial outputs
        fmu.exitInitializationMode()
        out = np.empty((s.n_steps, len(master.CTL_OUT)))
        t = 0.0
        for k in range(s.n_steps):
            set_inputs(k)
            t = time_of(k, t)
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=s.step)
            out[k, where] = [*fmu.getReal([vr[n][0] for n in real_out]),
                             *fmu.getInteger([vr[n][0] for n in int_out])]  # fmt: skip
        fmu.terminate()
        fmu.freeInstance()
        return out

    ours = trace[1:, [column[n] for n in master.CTL_OUT]]
    counted = replay(lambda k, t: k * s.step)
    summed = replay(lambda k, t: t + s.step if k else 0.0)  # t_k = t_(k-1) + h, as Ecos
    times = np.cumsum(np.r_[0.0, np.full(s.n_steps - 1, s.step)])
    assert np.any(times != np.arange(s.n_steps) * s.step)  # the two clocks do differ
    stage = master.CTL_OUT.index("shift_stage")
    assert 4 in ours[:, stage]  # the replay goes through the engage stage
    np.testing.assert_array_equal(counted, ours)
    np.testing.assert_array_equal(summed, ours)
