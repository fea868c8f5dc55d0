"""The master algorithm: plant and controller coupled at a fixed communication step h.

Time is an integer step count, t_k = t0 + k·h. The plant's inputs are the controller's
outputs (motor_voltage, gear_select, sleeve_force) and the road grade; the controller's are
the plant's measurements (motor_speed, motor_current, wheel_speed, output_speed,
engaged_gear, sleeve_position), the torque demand and the gear request.

Initialization: the plant is initialized first; its outputs at t0 (and the driver's inputs
at t0) are set as the controller's inputs during its initialization, which answers with the
bumpless holding command (`controller.initial_outputs`).

Coupling schemes — when a controller output becomes visible to the plant:

* **jacobi** (as Ecos and libcosim do it): at t_k read every output, set every input, step
  both slaves from t_k. The plant's voltage over [t_k, t_k+1] was computed by the
  controller's step from t_{k-1}, from the plant outputs at t_{k-1}: two steps of loop
  delay. External inputs are evaluated at t_k.
* **gauss-seidel**, order [plant, controller] (the default): step the plant from t_k with the
  controller's last outputs, then give the controller the plant outputs at t_{k+1} (and the
  external inputs at t_{k+1}) and step it. The voltage over [t_{k+1}, t_{k+2}] was computed
  from the measurements at t_{k+1}: one step of delay, as on an ECU.
  Order [controller, plant]: the controller steps first on the outputs at t_k.

The monolithic backend runs this same loop on the in-process components, so that a
difference between the two is an FMI packaging bug, not a different algorithm.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .driver import Driver
from .scenario import Scenario
from .slaves import ROLES

PLANT_IN = tuple(p.name for p in ROLES["plant"][0])
PLANT_OUT = tuple(p.name for p in ROLES["plant"][1])
CTL_IN = tuple(p.name for p in ROLES["controller"][0])
CTL_OUT = tuple(p.name for p in ROLES["controller"][1])
EXTERNAL = ("torque_demand", "gear_request", "road_grade")
SIGNALS = ("time", *PLANT_OUT, *CTL_OUT, *EXTERNAL)

# where each input comes from: ("plant"|"controller", output index)
_P_FROM_C = [CTL_OUT.index(n) for n in ("motor_voltage", "gear_select", "sleeve_force")]
_C_FROM_P = [
    PLANT_OUT.index(n)
    for n in ("motor_speed", "motor_current", "wheel_speed", "output_speed", "engaged_gear",
              "sleeve_position")
]  # fmt: skip
assert PLANT_IN == ("motor_voltage", "gear_select", "sleeve_force", "road_grade")
assert CTL_IN[6:] == ("torque_demand", "gear_request")


@dataclass
class RunResult:
    """What a run produced: the trace (rows × SIGNALS), timing, and the failure if any."""

    trace: np.ndarray
    steps_done: int
    wall_s: float
    time_in_slaves_s: float
    error: Exception | None = None
    plant_events: list | None = None
    controller_events: list | None = None


def run(
    scenario: Scenario,
    plant,
    controller,
    progress: Callable[[int, int], None] | None = None,
    timed: bool = False,
    rows: np.ndarray | None = None,
) -> RunResult:
    """Co-simulate `scenario` with the two slaves; never raises for a slave failure (the
    result carries the error and the trace recorded up to it).

    `rows`: where to record, (n_steps + 1) × len(SIGNALS) float64 filled with NaN — an
    isolated run passes memory that its parent can read after a crash. A row's time is
    written last, so the recorded rows are exactly those with a time (:func:`recorded`).
    """
    h, n, t0 = scenario.step, scenario.n_steps, 0.0
    # every communication point is kept (metrics need the full rate); the trace file is
    # written at the scenario's record interval
    driver = Driver(scenario, PLANT_OUT)
    shape = (n + 1, len(SIGNALS))
    if rows is None:
        rows = np.full(shape, np.nan)
    elif rows.shape != shape or rows.dtype != np.float64:
        raise ValueError(f"rows: expected float64 {shape}, got {rows.dtype} {rows.shape}")
    n_rec = 0
    clock = time.perf_counter
    in_slaves = 0.0
    wall0 = clock()
    k = 0
    error = None

    def record(t, yp, yc, ext):
        nonlocal n_rec
        rows[n_rec, 1 : 1 + len(yp)] = yp
        rows[n_rec, 1 + len(yp) : 1 + len(yp) + len(yc)] = yc
        rows[n_rec, -3:] = ext
        rows[n_rec, 0] = t  # last: a row with a time is complete
        n_rec += 1

    try:
        plant.initialize(t0, scenario.stop_time, None)
        yp = plant.outputs
        demand, request = driver.torque_demand(t0), driver.gear_request(t0, yp)
        grade = driver.grade(t0, yp)
        if scenario.initialization == "exchange":
            initial_inputs = [yp[i] for i in _C_FROM_P] + [demand, request]
        else:  # as Ecos and libcosim: no exchange before the first communication point
            initial_inputs = None
        controller.initialize(t0, scenario.stop_time, initial_inputs)
        yc = controller.outputs
        record(t0, yp, yc, (demand, request, grade))
        jacobi = scenario.coupling == "jacobi"
        plant_first = scenario.order[0] == "plant"
        pset, pstep = plant.set_inputs, plant.step
        cset, cstep = controller.set_inputs, controller.step
        if timed:  # time every call into a slave: what is left of the wall time is the master's
            spent = [0.0]

            def timing(fn):
                def call(*args):
                    a = clock()
                    fn(*args)
                    spent[0] += clock() - a

                return call

            pset, pstep, cset, cstep = map(timing, (pset, pstep, cset, cstep))
        for k in range(n):
            t = t0 + k * h
            if jacobi:
                yp, yc = plant.outputs, controller.outputs
                grade = driver.grade(t, yp)
                demand, request = driver.torque_demand(t), driver.gear_request(t, yp)
                pset([yc[_P_FROM_C[0]], yc[_P_FROM_C[1]], yc[_P_FROM_C[2]], grade])
                cset([yp[i] for i in _C_FROM_P] + [demand, request])
                pstep(t, h)
                cstep(t, h)
            elif plant_first:
                yc = controller.outputs
                grade = driver.grade(t, plant.outputs)
                pset([yc[_P_FROM_C[0]], yc[_P_FROM_C[1]], yc[_P_FROM_C[2]], grade])
                pstep(t, h)
                yp = plant.outputs
                t1 = t0 + (k + 1) * h
                demand, request = driver.torque_demand(t1), driver.gear_request(t1, yp)
                cset([yp[i] for i in _C_FROM_P] + [demand, request])
                cstep(t, h)
            else:
                yp = plant.outputs
                demand, request = driver.torque_demand(t), driver.gear_request(t, yp)
                cset([yp[i] for i in _C_FROM_P] + [demand, request])
                cstep(t, h)
                yc = controller.outputs
                grade = driver.grade(t, yp)
                pset([yc[_P_FROM_C[0]], yc[_P_FROM_C[1]], yc[_P_FROM_C[2]], grade])
                pstep(t, h)
            record(t0 + (k + 1) * h, plant.outputs, controller.outputs, (demand, request, grade))
            if progress is not None and (k + 1) % 2000 == 0:
                progress(k + 1, n)
        k = n
    except Exception as exc:  # a slave failure: keep what was computed
        error = exc
    finally:
        for slave in (plant, controller):
            try:
                slave.terminate()
            except Exception as exc:  # pragma: no cover - terminate must not hide the cause
                print(
                    f"warning: terminating {getattr(slave, 'name', slave)}: {exc}", file=sys.stderr
                )
    if progress is not None:
        progress(k, n)
    if timed and k:
        in_slaves = spent[0]
    return RunResult(
        trace=rows[:n_rec],
        steps_done=k,
        wall_s=clock() - wall0,
        time_in_slaves_s=in_slaves,
        error=error,
        plant_events=list(getattr(plant, "events", []) or []),
        controller_events=list(getattr(controller, "events", []) or []),
    )


def recorded(rows: np.ndarray) -> int:
    """How many rows of a `rows` buffer were recorded (the leading rows with a time)."""
    missing = np.flatnonzero(np.isnan(rows[:, 0]))
    return int(missing[0]) if missing.size else len(rows)
