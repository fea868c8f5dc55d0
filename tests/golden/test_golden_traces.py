"""The porting oracle: the current code reproduces the golden traces of every shipped scenario.

The golden files (``tests/golden/data``, recorded by ``make golden`` from the commit stored
in each file: 46c2e2d, the last pure-Python implementation) hold every signal of the
monolithic backend at a decimated rate plus full-rate windows around each stage change. Each
scenario is rerun here and every stored row compared, signal by signal, relative to that
signal's scale over the run (its largest magnitude, shared within a group of one physical
quantity: ``make_golden.SCALE_GROUPS``).

The bound is RTOL = 1e-12, or the reference's own round-off band where that is larger: twice
the largest deviation that the pure-Python reference shows from itself when its step's sums
are merely taken in another order (``floor`` in the files; up to 3.0e-12, on vehicle_jerk in
paper_fig7_td400). The closed speed loop of stage 3 and the analytic jerk amplify round-off
of the state; a port cannot be asked to agree with the reference better than the reference
agrees with itself. A port of the physics or the controller that changes a trace by more
fails, and names the signal, the time and both values.

The reference had only the kinematic engagement model (PHYSICS.md §3) and none of issue 15's
controller policies. Since the force model (§7) and the policies are the defaults, each
scenario is rerun here with the reference's choices set explicitly (``KINEMATIC_PLANT``,
``REFERENCE_CONTROLLER``): the traces stay what they are, a porting oracle of that model.
"""

from __future__ import annotations

import dataclasses
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from camt.orchestration.running.runner import simulate
from camt.orchestration.scenario.language import load

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from make_golden import scales  # noqa: E402

ROOT = HERE.parents[1]
GOLDEN = sorted((HERE / "data").glob("*.npz"))
#: Plant outputs added after the recording (the force engagement model's, issue 15).
FORCE_MODEL_SIGNALS = {"sleeve_actuator_force", "engagement_state", "dog_angle", "energy_impact"}
#: The bound where the reference reproduces itself to better than it.
RTOL = 1e-12
#: The plant of the reference: the kinematic engagement model (timed servos, PHYSICS.md §3).
KINEMATIC_PLANT = {"engagement_model": 0}
#: The controller of the reference: none of the policies that came with the force model
#: (anti-jerk damping, the stage-2 hold on the dog torque estimate, blocked-engagement
#: pulses, the engagement slip; issue 15) —
#: the overspeed limit stays at its default, as it was when the traces were checked with
#: it switched on (it does not bite in these scenarios, or they would not agree).
REFERENCE_CONTROLLER = {"anti_jerk_gain": 0.0, "disengage_torque": 0.0, "block_detect_time": 0.0,
                        "engage_slip": 0.0}  # fmt: skip


def reference_scenario(path: Path):
    """The scenario at `path` with the reference's engagement model and controller."""
    s = load(path)
    plant = dataclasses.replace(s.plant, parameters={**s.plant.parameters, **KINEMATIC_PLANT})
    ctl = dataclasses.replace(
        s.controller, parameters={**s.controller.parameters, **REFERENCE_CONTROLLER}
    )
    return dataclasses.replace(s, plant=plant, controller=ctl)


def round_off_band() -> float:
    """Twice the largest round-off floor recorded in the golden files (0 if none was)."""
    return 2.0 * max(float(np.max(np.load(p)["floor"])) for p in GOLDEN)


def test_every_shipped_scenario_has_a_golden_file():
    from make_golden import scenarios

    shipped = {p.stem for p in scenarios()}  # none selects the force model explicitly
    assert shipped == {p.stem for p in GOLDEN}, "run `make golden` to record the missing ones"
    assert len(shipped) < len(list((ROOT / "scenarios").glob("*.yaml")))  # force ones exist


def test_the_round_off_band_is_small():
    # the band is evidence, not a knob: a golden file whose floor grew would show here
    assert round_off_band() < 1e-11


@pytest.mark.parametrize("golden", GOLDEN, ids=[p.stem for p in GOLDEN])
def test_scenario_reproduces_its_golden_trace(golden):
    g = np.load(golden)
    signals = [str(s) for s in g["signals"]]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = simulate(
            reference_scenario(ROOT / "scenarios" / f"{golden.stem}.yaml"), "monolithic"
        )
    assert result.error is None, result.error
    trace = result.trace
    assert len(trace) == int(g["n_rows"])
    # the signals added since the recording are the force engagement model's outputs
    # (PHYSICS.md §7; the kinematic model of these scenarios gives them as constants)
    current = list(_signals())
    assert set(current) - set(signals) <= FORCE_MODEL_SIGNALS
    assert [name for name in current if name in signals] == signals
    columns = [current.index(name) for name in signals]
    now, then = trace[g["rows"]][:, columns], g["values"]
    scale = scales(then, signals)
    deviation = np.abs(now - then) / scale
    bound = max(RTOL, round_off_band())
    worst = np.unravel_index(np.argmax(deviation), deviation.shape)
    row, column = worst
    assert deviation[worst] <= bound, (
        f"{golden.stem}: {signals[column]} at t = {then[row, 0]!r} s is {now[worst]!r}, "
        f"golden {then[worst]!r} (deviation {deviation[worst]:.3g} of the signal's scale "
        f"{scale[column]:.6g}, bound {bound:.2g}; golden from commit {g['commit']})"
    )
    # integer signals (stage, gears, requests) and the event sequence they mark: exact
    for name in ("shift_stage", "engaged_gear", "gear_select", "gear_request"):
        j = signals.index(name)
        assert np.array_equal(now[:, j], then[:, j]), f"{golden.stem}: {name} differs"


def _signals():
    from camt.orchestration.cosim import master

    return master.SIGNALS
