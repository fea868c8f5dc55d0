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


#: where each signal lives in the master's signal vector (= a trace row, SIGNALS order)
_PLANT_SLICE = slice(1, 1 + len(PLANT_OUT))
_CTL_SLICE = slice(_PLANT_SLICE.stop, _PLANT_SLICE.stop + len(CTL_OUT))
_DEMAND, _REQUEST, _GRADE = (SIGNALS.index(n) for n in EXTERNAL)
#: each slave input's source in the signal vector, in input-port order
_PLANT_SOURCES = np.array(
    [_CTL_SLICE.start + i for i in _P_FROM_C] + [_GRADE], dtype=np.intp
)  # fmt: skip
_CTL_SOURCES = np.array([_PLANT_SLICE.start + i for i in _C_FROM_P] + [_DEMAND, _REQUEST],
                        dtype=np.intp)  # fmt: skip


class _ListSlave:
    """The array interface (see slaves.FmuSlave) over a slave that has only the list one
    (`set_inputs(list)`, `step`, `outputs` as a sequence)."""

    def __init__(self, slave, n_inputs: int, n_outputs: int) -> None:
        self._slave = slave
        self.name = getattr(slave, "name", repr(slave))
        self.input_order = np.arange(n_inputs, dtype=np.intp)
        self.inputs = np.zeros(n_inputs)
        self.outputs = np.zeros(n_outputs)

    def initialize(self, start, stop, inputs) -> None:
        self._slave.initialize(start, stop, inputs)
        self.outputs[:] = self._slave.outputs

    def bind_outputs(self, buffer) -> None:
        buffer[:] = self.outputs
        self.outputs = buffer

    def push(self) -> None:
        self._slave.set_inputs(self.inputs.tolist())

    def step(self, t, h) -> None:
        self._slave.step(t, h)
        self.outputs[:] = self._slave.outputs

    def advance(self, t, h) -> None:
        self.push()
        self.step(t, h)

    def terminate(self) -> None:
        self._slave.terminate()

    @property
    def events(self):
        return getattr(self._slave, "events", [])


def _array_slave(slave, role: str):
    if hasattr(slave, "advance") and hasattr(slave, "input_order"):
        return slave
    return _ListSlave(slave, len(ROLES[role][0]), len(ROLES[role][1]))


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

    Per step the master moves values in batches: the slaves' outputs are views of one
    signal vector in trace-row order (`bind_outputs`), each slave's inputs are gathered
    from it with one `take` through a precomputed index map, and recording copies the
    vector into the step's row.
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
    clock = time.perf_counter
    in_slaves = 0.0
    wall0 = clock()
    k = 0
    n_rec = 0
    error = None
    signals = np.zeros(len(SIGNALS))  # the master's signal vector: one trace row
    rest, row_rest, row_time = signals[1:], rows[:, 1:], rows[:, 0]
    plant_slave, controller_slave = plant, controller
    plant, controller = _array_slave(plant, "plant"), _array_slave(controller, "controller")
    try:
        plant.initialize(t0, scenario.stop_time, None)
        plant.bind_outputs(signals[_PLANT_SLICE])
        yp = plant.outputs
        demand, request = driver.torque_demand(t0), driver.gear_request(t0, yp)
        grade = driver.grade(t0, yp)
        signals[_DEMAND], signals[_REQUEST], signals[_GRADE] = demand, request, grade
        if scenario.initialization == "exchange":
            initial_inputs = signals[_CTL_SOURCES].tolist()
        else:  # as Ecos and libcosim: no exchange before the first communication point
            initial_inputs = None
        controller.initialize(t0, scenario.stop_time, initial_inputs)
        controller.bind_outputs(signals[_CTL_SLICE])
        # each slave's inputs, in its transfer order, from the signal vector
        gather_p = _PLANT_SOURCES[plant.input_order]
        gather_c = _CTL_SOURCES[controller.input_order]
        take = signals.take  # mode "clip" (the indices are valid): no buffered copy of the result
        p_in, c_in = plant.inputs, controller.inputs
        row_rest[0] = rest
        row_time[0] = t0  # last: a row with a time is complete
        n_rec = 1
        jacobi = scenario.coupling == "jacobi"
        plant_first = scenario.order[0] == "plant"
        ppush, pstep, padvance = plant.push, plant.step, plant.advance
        cpush, cstep, cadvance = controller.push, controller.step, controller.advance
        if timed:  # time every call into a slave: what is left of the wall time is the master's
            spent = [0.0]

            def timing(fn):
                def call(*args):
                    a = clock()
                    fn(*args)
                    spent[0] += clock() - a

                return call

            ppush, pstep, padvance, cpush, cstep, cadvance = map(
                timing, (ppush, pstep, padvance, cpush, cstep, cadvance)
            )
        grade_of, demand_of, request_of = driver.grade, driver.torque_demand, driver.gear_request
        chunk = 2000 if progress is not None else n
        for start in range(0, n, chunk):
            for k in range(start, min(start + chunk, n)):
                t = t0 + k * h
                t1 = t0 + (k + 1) * h
                if jacobi:  # every output at t_k, every input set, both step from t_k
                    signals[_GRADE] = grade_of(t, yp)
                    signals[_DEMAND] = demand_of(t)
                    signals[_REQUEST] = request_of(t, yp)
                    take(gather_p, None, p_in, "clip")
                    take(gather_c, None, c_in, "clip")
                    ppush()
                    cpush()
                    pstep(t, h)
                    cstep(t, h)
                elif plant_first:  # the controller sees the plant at t_k+1
                    signals[_GRADE] = grade_of(t, yp)
                    take(gather_p, None, p_in, "clip")
                    padvance(t, h)
                    signals[_DEMAND] = demand_of(t1)
                    signals[_REQUEST] = request_of(t1, yp)
                    take(gather_c, None, c_in, "clip")
                    cadvance(t, h)
                else:  # the controller steps first, on the plant at t_k
                    signals[_DEMAND] = demand_of(t)
                    signals[_REQUEST] = request_of(t, yp)
                    take(gather_c, None, c_in, "clip")
                    cadvance(t, h)
                    signals[_GRADE] = grade_of(t, yp)
                    take(gather_p, None, p_in, "clip")
                    padvance(t, h)
                row_rest[k + 1] = rest
                row_time[k + 1] = t1  # last: a row with a time is complete
                n_rec = k + 2
            if progress is not None:
                progress(min(start + chunk, n), n)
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
    if progress is not None and k != n:
        progress(k, n)
    if timed and k:
        in_slaves = spent[0]
    return RunResult(
        trace=rows[:n_rec],
        steps_done=k,
        wall_s=clock() - wall0,
        time_in_slaves_s=in_slaves,
        error=error,
        plant_events=list(getattr(plant_slave, "events", []) or []),
        controller_events=list(getattr(controller_slave, "events", []) or []),
    )


def recorded(rows: np.ndarray) -> int:
    """How many rows of a `rows` buffer were recorded (the leading rows with a time)."""
    missing = np.flatnonzero(np.isnan(rows[:, 0]))
    return int(missing[0]) if missing.size else len(rows)
