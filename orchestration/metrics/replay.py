"""What a run's components knew but did not output, recovered by replaying them.

Through FMI the project's FMUs show only their outputs. The controller's events (stage
changes with their reasons, request decisions; controller.ShiftController.events) and the
plant's energy account by kind (the cone's friction work and the lock losses,
camt.plant.energy; its outputs have only the totals) are recovered by running the same C cores
in-process again on the very inputs the master gave the FMUs, read back from the full-rate
trace (camt.orchestration.cosim.master). Under Gauss–Seidel with the plant first, the plant's step k
gets the controller outputs of row k and the grade of row k + 1, the controller's step k
the plant outputs and the torque demand and gear request of row k + 1; under Jacobi the
controller gets the plant outputs of row k; with the controller first the plant gets the
controller outputs of row k + 1. A replay is accepted only if it reproduces every recorded
output of its component exactly (bit for bit); otherwise, and for a third party's
component (whose core is not this one), there is nothing and the metrics say so.
"""

from __future__ import annotations

import numpy as np

from camt.orchestration.cosim import master
from camt.orchestration.scenario.language import Scenario

#: the controller's and the plant's outputs in the trace
_CTL_COLUMNS = np.arange(master._CTL_SLICE.start, master._CTL_SLICE.stop)
_PLANT_COLUMNS = np.arange(master._PLANT_SLICE.start, master._PLANT_SLICE.stop)


def controller_events(scenario: Scenario, result: master.RunResult) -> list | None:
    """The events of the run's controller: the in-process log when there is one, else the
    replay of the project's controller on the recorded inputs; None when not known."""
    if result.controller_events:
        return list(result.controller_events)
    if not scenario.controller.default_fmu or len(result.trace) < 2:
        return None
    try:
        return replay(scenario, result.trace)
    except Exception:  # the events explain a failure: never a second failure of their own
        return None


def replay(scenario: Scenario, trace: np.ndarray) -> list | None:
    """The project's controller stepped in-process on the inputs recorded in `trace` (rows ×
    master.SIGNALS); its events if its outputs equal the recorded ones at every row, else
    None."""
    from camt.orchestration.cosim.slaves import PythonController

    ctl = PythonController(scenario.controller.parameters)
    sources = master._CTL_SOURCES
    n_plant = len(sources) - 2  # the last two: torque demand and gear request
    plant_first = scenario.coupling != "jacobi" and scenario.order[0] == "plant"
    h, t0 = scenario.step, 0.0
    first = trace[0, sources].tolist() if scenario.initialization == "exchange" else None
    ctl.initialize(t0, scenario.stop_time, first)
    n = len(trace)
    # every step's inputs at once (the sources' rows as in master.run), the outputs collected
    # and compared once at the end
    inputs = np.empty((n - 1, len(sources)))
    measured = trace[1:] if plant_first else trace[:-1]
    inputs[:, :n_plant] = measured[:, sources[:n_plant]]
    inputs[:, n_plant:] = trace[1:, sources[n_plant:]]
    outputs = np.empty((n, len(_CTL_COLUMNS)))
    outputs[0] = ctl.outputs
    into, out, step = ctl.inputs, ctl.outputs, ctl.step
    for k in range(n - 1):
        into[:] = inputs[k]
        step(t0 + k * h, h)
        outputs[k + 1] = out
    if not np.array_equal(outputs, trace[:, _CTL_COLUMNS]):
        return None
    return list(ctl.events)


def plant_accounts(scenario: Scenario, result: master.RunResult) -> dict[str, np.ndarray]:
    """{"energy_cone_slip", "energy_lock"} [J] per trace row: the project's plant's exact
    cumulative cone friction work and Σ ΔE_lock (cone locks, dog-flank impacts), by
    replaying it on the recorded inputs; {} when the plant is not the project's or the
    replay does not reproduce the recorded outputs."""
    if not scenario.plant.default_fmu or len(result.trace) < 2:
        return {}
    stage = result.trace[:, master.SIGNALS.index("shift_stage")]
    if not np.any(stage[np.isfinite(stage)] != 0):
        return {}  # no shift: no window to integrate over (the replay costs a plant run)
    try:
        return replay_plant(scenario, result.trace) or {}
    except Exception:  # the accounts refine the metrics: never a failure of their own
        return {}


def replay_plant(scenario: Scenario, trace: np.ndarray) -> dict[str, np.ndarray] | None:
    """The project's plant stepped in-process on the inputs recorded in `trace`; its
    cumulative cone-slip and lock energies per row if its outputs equal the recorded ones at
    every row, else None."""
    from camt.orchestration.cosim.slaves import PythonPlant
    from camt.orchestration.running.runner import plant_parameter_values
    from camt.plant.energy import FLOWS

    pl = PythonPlant(plant_parameter_values(scenario))
    h, t0 = scenario.step, 0.0
    pl.initialize(t0, scenario.stop_time, None)
    sources = master._PLANT_SOURCES  # the controller's commands, then the grade
    controller_first = scenario.coupling != "jacobi" and scenario.order[0] == "controller"
    n = len(trace)
    inputs = np.empty((n - 1, len(sources)))
    commands = trace[1:] if controller_first else trace[:-1]
    inputs[:, :-1] = commands[:, sources[:-1]]
    inputs[:, -1] = trace[1:, sources[-1]]
    outputs = np.empty((n, len(_PLANT_COLUMNS)))
    outputs[0] = pl.outputs
    state = pl._plant._state
    cone = FLOWS.index("cone_slip")
    slip, lock = np.zeros(n), np.zeros(n)
    into, out, step = pl.inputs, pl.outputs, pl.step
    for k in range(n - 1):
        into[:] = inputs[k]
        step(t0 + k * h, h)
        outputs[k + 1] = out
        slip[k + 1] = state.flows[cone]
        lock[k + 1] = state.lock_loss
    if not np.array_equal(outputs, trace[:, _PLANT_COLUMNS]):
        return None
    return {"energy_cone_slip": slip, "energy_lock": lock}
