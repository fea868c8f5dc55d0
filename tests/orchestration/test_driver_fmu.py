"""CamtDriver.fmu follows camt.orchestration.scenario.driver.Driver on the same doubles: after
fmi2DoStep(t_k, h) its outputs are the driver's values at t_k+1 from the plant signals set
before the step, in initialization mode its values at t0. Checked on a scenario with every
kind of input: torque-demand table, timed requests (two at the same time: the later one in
the sorted list wins), a threshold trigger and a grade table over distance."""

from __future__ import annotations

import numpy as np
import pytest

from camt.orchestration.cosim.master import PLANT_OUT
from camt.orchestration.interop import driver_fmu
from camt.orchestration.scenario.driver import Driver
from camt.orchestration.scenario.language import load

pytestmark = pytest.mark.integration

SCENARIO = """\
name: driver_kinds
description: every kind of driver input
simulation: {step: 1.0e-3, stop_time: 1.0}
initial: {gear: 1, vehicle_speed: 10.0}
driver:
  torque_demand: {table: [[0.0, 150.0], [0.2, 200.0], [0.5, -50.0]]}
  shifts:
    - {when: {signal: vehicle_speed, above: 10.05}, gear: 3}
    - {at: 0.1, gear: 2}
    - {at: 0.1, gear: 1}
    - {at: 0.7, gear: 1}
road:
  grade: {table: [[0.0, 0.0], [3.0, 0.0], [6.0, 0.03]], over: distance}
"""


def test_driver_fmu_follows_the_python_driver(tmp_path):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    path = tmp_path / "driver.yaml"
    path.write_text(SCENARIO)
    s = load(path)
    fmu = driver_fmu.build(s, tmp_path)
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    assert [v.name for v in md.modelVariables if v.causality == "input"] == [
        "vehicle_speed", "vehicle_position"]  # fmt: skip
    unzipped = extract(str(fmu), str(tmp_path / "x"))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, instanceName="driver",
                      modelIdentifier=md.coSimulation.modelIdentifier)  # fmt: skip
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    h, n = s.step, s.n_steps
    # plant signals: a speed that crosses 10.05 m/s at ~0.042 s, a position that crosses the
    # grade table's breakpoints
    t = np.arange(n + 1) * h
    speed, position = 10.0 + 1.2 * t, 10.0 * t + 0.6 * t**2
    plant = np.zeros(len(PLANT_OUT))
    index = {name: PLANT_OUT.index(name) for name in ("vehicle_speed", "vehicle_position")}

    def set_plant(k):
        plant[index["vehicle_speed"]], plant[index["vehicle_position"]] = speed[k], position[k]
        slave.setReal([vr["vehicle_speed"], vr["vehicle_position"]], [speed[k], position[k]])

    def outputs():
        (demand, grade), (request,) = (
            slave.getReal([vr["torque_demand"], vr["road_grade"]]),
            slave.getInteger([vr["gear_request"]]),
        )
        return demand, request, grade

    python = Driver(s, PLANT_OUT)
    set_plant(0)
    expected = [(python.torque_demand(0.0), python.gear_request(0.0, plant),
                 python.grade(0.0, plant))]  # fmt: skip
    got = [outputs()]
    slave.exitInitializationMode()
    for k in range(n):
        set_plant(k)  # the plant at t_k: what a Jacobi master hands over before the step
        slave.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
        t1 = 0.0 + (k + 1) * h
        expected.append((python.torque_demand(t1), python.gear_request(t1, plant),
                         python.grade(t1, plant)))  # fmt: skip
        got.append(outputs())
    slave.terminate()
    slave.freeInstance()
    assert got == expected  # exactly: the same rules on the same doubles
    requests = [r for _, r, _ in got]
    # 3 from the step after the speed crossed 10.05 m/s (the plant at t_k reaches the
    # driver's outputs at t_k+1), 2 from 0.1 s (of the two requests at 0.1 s the one sorted
    # last, (0.1, 2)), 1 from 0.7 s
    crossed = int(np.flatnonzero(speed > 10.05)[0])
    assert 0 < crossed < 99 and requests[crossed] == 0 and requests[crossed + 1] == 3
    assert requests[99] == 3
    assert requests[100] == 2 and requests[699] == 2 and requests[700] == 1
    assert max(g for *_, g in got) > 0.0  # the grade table over distance was used
