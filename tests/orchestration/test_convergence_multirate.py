"""The multi-rate master (the controller every k-th plant step) and the convergence study
that holds the controller's sample period fixed (issue 16 item 3)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from camt.orchestration.cli import main
from camt.orchestration.cosim import master
from camt.orchestration.running.runner import make_slaves
from camt.orchestration.scenario.language import load

pytestmark = pytest.mark.integration

# a grade and a demand that change along the run: inputs held over each plant step
RAMP = """\
name: ramp
controller: {parameters: {t_D: 0.05}}
simulation: {step: 1.0e-4, stop_time: 0.3, coupling: COUPLING}
initial: {gear: 1, vehicle_speed: 10.0}
driver:
  torque_demand: {table: [[0.0, 150.0], [0.3, 250.0]]}
  shifts: [{at: 0.05, gear: 2}]
road:
  grade: {table: [[0.0, 0.0], [0.3, 0.06]]}
"""


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
def test_multirate_with_k_1_is_the_single_rate_loop_bit_for_bit(tmp_path, coupling):
    path = tmp_path / "s.yaml"
    path.write_text(RAMP.replace("COUPLING", coupling).replace("0.3, coupling", "0.12, coupling"))
    s = load(path)
    single = master.run(s, *make_slaves(s, "monolithic"))
    multi = master._run_multirate(s, *make_slaves(s, "monolithic"), None, None)
    assert single.error is None and multi.error is None
    assert np.array_equal(single.trace, multi.trace)


def test_controller_every_k_holds_the_command_between_its_samples(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(
        RAMP.replace("COUPLING", "gauss-seidel").replace("0.3, coupling", "0.1, coupling")
    )
    s = load(path)
    fine = dataclasses.replace(s, step=s.step / 4, n_steps=4 * s.n_steps, controller_every=4)
    r = master.run(fine, *make_slaves(fine, "monolithic"))
    assert r.error is None and len(r.trace) == fine.n_steps + 1
    np.testing.assert_array_equal(r.trace[:, 0], np.arange(fine.n_steps + 1) * fine.step)
    voltage = r.trace[:, master.SIGNALS.index("motor_voltage")]
    # rows 4m+1 .. 4m+4 carry the command computed at the sample 4m (held over H = 4h)
    blocks = voltage[1:].reshape(-1, 4)
    assert np.all(blocks[:, :3] == blocks[:, :1]) and np.any(np.diff(blocks[:, 3]) != 0)


#: The order study on the kinematic engagement model and the controller without issue 15's
#: policies: the force model's engagement is a chain of decisions (the dog opened below a dog
#: torque estimate that differences ω1 over the controller's period, where the teeth meet:
#: window, chamfer or flat tip) that switch between the levels, and an error estimate of
#: order 1 needs a trajectory that only converges (measured with them: 0.64 instead of 1.22).
KINEMATIC = """\
plant: {parameters: {engagement_model: 0}}
controller: {parameters: {t_D: 0.05, anti_jerk_gain: 0.0, disengage_torque: 0.0,
                          block_detect_time: 0.0, engage_slip: 0.0}}
"""


def test_study_explains_its_setup_and_shows_order_1_for_held_inputs(tmp_path, capsys):
    path = tmp_path / "s.yaml"
    ramp = RAMP.replace("COUPLING", "gauss-seidel")
    path.write_text(ramp.replace("controller: {parameters: {t_D: 0.05}}\n", KINEMATIC))
    out = tmp_path / "conv"
    assert main(["convergence", str(path), "--levels", "3", "--fine", "8", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "controller sample period held at H = 0.1 ms" in printed
    assert "an error of order 1 reads as" in printed
    result = json.loads((out / "convergence.json").read_text())
    assert result["controller_every"] == [1, 2, 4]
    expected = result["expected_orders"]["1"]
    for name in ("vehicle_speed", "motor_speed", "vehicle_jerk"):
        np.testing.assert_allclose(result["orders"][name], expected, atol=0.1)
    assert (out / "convergence.png").stat().st_size > 5000
