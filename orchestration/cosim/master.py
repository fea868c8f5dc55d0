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

Events (scenario `simulation.events`): with "grid" (the default) the communication points
are the t_k. With "align" the plant is an FMI 3 FMU made with earlyReturnAllowed and
eventModeUsed (slaves.FmuSlave, early_return): a plant step that locates an event inside
[t_k, t_k+1] (a mesh, a lock, a flank impact: the core's events) ends just past it, at t_e,
with the event's discrete change done. The master puts the plant in event mode there
(fmi3EnterEventMode, the inputs set again, fmi3UpdateDiscreteStates until no more,
fmi3EnterStepMode), records the point t_e (the plant's outputs at t_e, the controller's held
command, the external inputs of the step) and continues the plant from t_e to t_k+1. The
controller is a sampled controller (its loops are discretized at h, its FMU takes one h): it
stays on the grid and reads the plant at its samples, as on an ECU; the points at the events
are extra rows of `RunResult.event_rows`, not trace rows, so the trace keeps one row per t_k.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from camt.orchestration.cosim.slaves import ROLES
from camt.orchestration.scenario.driver import Driver
from camt.orchestration.scenario.language import Scenario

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
    #: events: align — one row per early return of the plant (SIGNALS order, time first: the
    #: event time t_e), in time order; None with events: grid
    event_rows: np.ndarray | None = None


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
    if scenario.controller_every != 1:
        if getattr(scenario, "events", "grid") == "align":
            raise ValueError("events: align runs the single-rate loop (controller_every = 1)")
        return _run_multirate(scenario, plant, controller, progress, rows)
    if getattr(scenario, "events", "grid") == "align":
        return _run_aligned(scenario, plant, controller, progress, rows)
    h, n, t0 = scenario.step, scenario.n_steps, 0.0
    # every communication point is kept (metrics need the full rate); the trace file is
    # written at the scenario's record interval
    driver = Driver(scenario, PLANT_OUT)
    width = len(SIGNALS)
    shape = (n + 1, width)
    if rows is None:
        rows = np.full(shape, np.nan)
    elif rows.shape != shape or rows.dtype != np.float64 or not rows.flags.c_contiguous:
        raise ValueError(
            f"rows: expected C-contiguous float64 {shape}, got {rows.dtype} {rows.shape}"
        )
    clock = time.perf_counter
    in_slaves = 0.0
    wall0 = clock()
    k = 0
    n_rec = 0
    looping = False
    error = None
    signals = np.zeros(width)  # the master's signal vector: one trace row
    # scalar stores and row copies through memoryviews (no numpy call per value)
    sig = memoryview(signals)
    rest = sig[1:]
    recorded_rows = memoryview(rows).cast("B").cast("d")  # the rows, flat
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
        rows[0] = signals
        recorded_rows[0] = t0  # last: a row with a time is complete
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
        # The external inputs: with a constant demand and grade and only timed requests
        # (`driver.constant`), the demand and grade stay as set at t0 and the request
        # changes between steps at known points: the steps run in segments between those
        # points with no driver call. Else the driver is called at every step as below.
        dynamic = not driver.constant
        # where the loop stops: (before step k, the request to set or None)
        stops: dict[int, int | None] = {}
        if not dynamic:
            # the request at t_j is evaluated in step j - 1 (Gauss-Seidel, plant first: with
            # the plant outputs at t_k+1; the plant does not read it), else in step j
            shift = 1 if plant_first and not jacobi else 0
            for j, gear in driver.request_steps(t0, h, n):
                if j > 0 and j - shift < n:
                    stops[j - shift] = gear
            if 0 in stops:  # before the first step
                sig[_REQUEST] = stops.pop(0)
        # progress every 2000 steps and at the end
        reports = set(range(2000, n, 2000)) | {n} if progress is not None and n else set()
        for b in reports:
            stops.setdefault(b, None)
        stops.setdefault(n, None)
        # the steps between two stops in C when both slaves are the in-process cores
        # (camt.orchestration.cosim.native.segment_loop: the same loop, bit for bit)
        fast = None if dynamic or timed else _segment_loop(
            plant_slave, controller_slave, jacobi, plant_first, t0, h, signals, rows,
            gather_p, gather_c)  # fmt: skip
        start = 0
        looping = True
        for stop in sorted(stops):
            k = start
            while start < stop:
                if fast is not None and fast.ready():
                    try:
                        k = start = fast.segment(start, stop)
                    except Exception:
                        k = fast.k
                        raise
                    continue
                # the Python loop: the segment, or (until the C loop is ready) one step
                end = stop if fast is None else start + 1
                i = (start + 1) * width  # the flat index of row k + 1's time
                if jacobi:  # every output at t_k, every input set, both step from t_k
                    for k in range(start, end):
                        t = t0 + k * h
                        if dynamic:
                            sig[_GRADE] = grade_of(t, yp)
                            sig[_DEMAND] = demand_of(t)
                            sig[_REQUEST] = request_of(t, yp)
                        take(gather_p, None, p_in, "clip")
                        take(gather_c, None, c_in, "clip")
                        ppush()
                        cpush()
                        pstep(t, h)
                        cstep(t, h)
                        recorded_rows[i + 1 : i + width] = rest
                        recorded_rows[i] = t0 + (k + 1) * h  # last: a row with a time is complete
                        i += width
                elif plant_first:  # the controller sees the plant at t_k+1
                    for k in range(start, end):
                        t = t0 + k * h
                        if dynamic:
                            sig[_GRADE] = grade_of(t, yp)
                        take(gather_p, None, p_in, "clip")
                        padvance(t, h)
                        t1 = t0 + (k + 1) * h
                        if dynamic:
                            sig[_DEMAND] = demand_of(t1)
                            sig[_REQUEST] = request_of(t1, yp)
                        take(gather_c, None, c_in, "clip")
                        cadvance(t, h)
                        recorded_rows[i + 1 : i + width] = rest
                        recorded_rows[i] = t1  # last: a row with a time is complete
                        i += width
                else:  # the controller steps first, on the plant at t_k
                    for k in range(start, end):
                        t = t0 + k * h
                        if dynamic:
                            sig[_DEMAND] = demand_of(t)
                            sig[_REQUEST] = request_of(t, yp)
                        take(gather_c, None, c_in, "clip")
                        cadvance(t, h)
                        if dynamic:
                            sig[_GRADE] = grade_of(t, yp)
                        take(gather_p, None, p_in, "clip")
                        padvance(t, h)
                        recorded_rows[i + 1 : i + width] = rest
                        recorded_rows[i] = t0 + (k + 1) * h  # last: a row with a time is complete
                        i += width
                start = end
            k = start = stop  # steps done
            gear = stops[stop]
            if gear is not None:
                sig[_REQUEST] = gear
            if stop in reports:
                progress(stop, n)
        k = n
        n_rec = n + 1
    except Exception as exc:  # a slave failure: keep what was computed
        error = exc
        if looping:  # k: the step that failed, or the steps done between two segments
            n_rec = k + 1
    finally:
        _terminate(plant, controller)
    if progress is not None and k != n:
        progress(k, n)
    if timed and k:
        in_slaves = spent[0]
    return _result(rows[:n_rec], k, clock() - wall0, error, plant_slave, controller_slave,
                   in_slaves)  # fmt: skip


def _run_multirate(scenario: Scenario, plant, controller, progress, rows) -> RunResult:
    """:func:`run` with the controller stepped every k-th plant step (k =
    `scenario.controller_every`) with step H = k·h: its sample period H stays fixed while the
    plant's step h is refined (the convergence study). Every plant step is recorded; the
    controller's outputs are held between its samples.

    Per controller period, from t_m = t0 + m·H (plant step j = m·k):
    * gauss-seidel, [plant, controller]: the plant steps k times with the held command; the
      controller gets the plant outputs and external inputs at t_m + H and steps (t_m, H);
    * jacobi and [controller, plant]: the controller steps (t_m, H) on the plant outputs at
      t_m (external inputs at t_m), then the plant steps k times with its new command.
    The external inputs reaching the plant (grade) are evaluated at every plant step. With
    k = 1 this is the single-rate loop's algorithm (not its code: :func:`run` keeps its own
    fast path)."""
    k_every = scenario.controller_every
    h, n, t0 = scenario.step, scenario.n_steps, 0.0
    if k_every < 1 or n % k_every:
        raise ValueError(f"controller_every = {k_every} must divide the {n} steps")
    H = k_every * h
    driver = Driver(scenario, PLANT_OUT)
    width = len(SIGNALS)
    if rows is None:
        rows = np.full((n + 1, width), np.nan)
    clock = time.perf_counter
    wall0 = clock()
    signals = np.zeros(width)
    plant_slave, controller_slave = plant, controller
    plant, controller = _array_slave(plant, "plant"), _array_slave(controller, "controller")
    error, j, n_rec = None, 0, 0
    try:
        plant.initialize(t0, scenario.stop_time, None)
        plant.bind_outputs(signals[_PLANT_SLICE])
        yp = plant.outputs
        signals[_DEMAND] = driver.torque_demand(t0)
        signals[_REQUEST] = driver.gear_request(t0, yp)
        signals[_GRADE] = driver.grade(t0, yp)
        first = signals[_CTL_SOURCES].tolist() if scenario.initialization == "exchange" else None
        controller.initialize(t0, scenario.stop_time, first)
        controller.bind_outputs(signals[_CTL_SLICE])
        gather_p = _PLANT_SOURCES[plant.input_order]
        gather_c = _CTL_SOURCES[controller.input_order]
        rows[0] = signals
        rows[0, 0] = t0
        n_rec = 1
        jacobi = scenario.coupling == "jacobi"
        plant_first = not jacobi and scenario.order[0] == "plant"
        grade_at = np.flatnonzero(gather_p == _GRADE)  # the grade's place in the plant inputs

        def control(t_now: float, t_step: float) -> None:
            signals[_DEMAND] = driver.torque_demand(t_now)
            signals[_REQUEST] = driver.gear_request(t_now, yp)
            controller.inputs[:] = signals[gather_c]
            controller.advance(t_step, H)

        for m in range(n // k_every):
            t_m = t0 + m * H
            held = signals[gather_p]  # jacobi: the command from before this sample
            if not plant_first:
                control(t_m, t_m)
            for _ in range(k_every):
                t = t0 + j * h
                signals[_GRADE] = driver.grade(t, yp)
                if jacobi:
                    held[grade_at] = signals[_GRADE]
                    plant.inputs[:] = held
                else:
                    plant.inputs[:] = signals[gather_p]
                plant.advance(t, h)
                j += 1
                if plant_first and j % k_every == 0:
                    control(t0 + j * h, t_m)
                rows[j] = signals
                rows[j, 0] = t0 + j * h
                n_rec = j + 1
            if progress is not None and (m + 1) % max(1, 2000 // k_every) == 0:
                progress(j, n)
    except Exception as exc:  # a slave failure: keep what was computed
        error = exc
    finally:
        _terminate(plant, controller)
    if progress is not None:
        progress(j, n)
    return _result(rows[:n_rec], j, clock() - wall0, error, plant_slave, controller_slave)


def _run_aligned(scenario: Scenario, plant, controller, progress, rows) -> RunResult:
    """:func:`run` with `events: align` (see the module docstring): the same schemes step by
    step, the external inputs evaluated as the general path of :func:`run` does (every
    step), the plant advanced from t_k to t_k+1 through its early returns.

    Per step, the plant's part (`advance_plant`): from τ = t_k, `plant.step_to_event(τ,
    t_k+1 − τ)`; on an early return at t_e, `plant.event_iteration(t_e)` with the inputs it
    holds (the controller's command does not change between samples), a row at t_e, τ = t_e,
    again until t_k+1 is reached."""
    if not hasattr(plant, "step_to_event"):
        raise ValueError(
            "events: align needs a plant slave that may return early (an FMI 3 plant FMU "
            "driven with early_return=True, camt.orchestration.cosim.slaves.FmuSlave)"
        )
    h, n, t0 = scenario.step, scenario.n_steps, 0.0
    driver = Driver(scenario, PLANT_OUT)
    width = len(SIGNALS)
    if rows is None:
        rows = np.full((n + 1, width), np.nan)
    clock = time.perf_counter
    wall0 = clock()
    signals = np.zeros(width)
    plant_slave, controller_slave = plant, controller
    controller = _array_slave(controller, "controller")
    events: list[np.ndarray] = []
    error, k, n_rec = None, 0, 0
    try:
        plant.initialize(t0, scenario.stop_time, None)
        plant.bind_outputs(signals[_PLANT_SLICE])
        yp = plant.outputs
        signals[_DEMAND] = driver.torque_demand(t0)
        signals[_REQUEST] = driver.gear_request(t0, yp)
        signals[_GRADE] = driver.grade(t0, yp)
        first = signals[_CTL_SOURCES].tolist() if scenario.initialization == "exchange" else None
        controller.initialize(t0, scenario.stop_time, first)
        controller.bind_outputs(signals[_CTL_SLICE])
        gather_p = _PLANT_SOURCES[plant.input_order]
        gather_c = _CTL_SOURCES[controller.input_order]
        p_in, c_in = plant.inputs, controller.inputs
        take = signals.take
        rows[0] = signals
        rows[0, 0] = t0
        n_rec = 1
        jacobi = scenario.coupling == "jacobi"
        plant_first = scenario.order[0] == "plant"

        def advance_plant(t: float, t_end: float) -> None:
            # a whole step is h itself, as the grid run passes it: (k+1)·h − k·h is h only
            # to within an ulp, and an h that differs changes the step's round-off
            tau, span = t, h
            while True:
                reached, early = plant.step_to_event(tau, span)
                if not early:
                    return
                plant.event_iteration(reached)
                row = signals.copy()
                row[0] = reached
                events.append(row)
                tau, span = reached, t_end - reached

        for k in range(n):
            t, t1 = t0 + k * h, t0 + (k + 1) * h
            if jacobi:  # every output at t_k, every input set, both step from t_k
                signals[_GRADE] = driver.grade(t, yp)
                signals[_DEMAND] = driver.torque_demand(t)
                signals[_REQUEST] = driver.gear_request(t, yp)
                take(gather_p, None, p_in, "clip")
                take(gather_c, None, c_in, "clip")
                controller.push()
                advance_plant(t, t1)
                controller.step(t, h)
            elif plant_first:  # the controller sees the plant at t_k+1
                signals[_GRADE] = driver.grade(t, yp)
                take(gather_p, None, p_in, "clip")
                advance_plant(t, t1)
                signals[_DEMAND] = driver.torque_demand(t1)
                signals[_REQUEST] = driver.gear_request(t1, yp)
                take(gather_c, None, c_in, "clip")
                controller.advance(t, h)
            else:  # the controller steps first, on the plant at t_k
                signals[_DEMAND] = driver.torque_demand(t)
                signals[_REQUEST] = driver.gear_request(t, yp)
                take(gather_c, None, c_in, "clip")
                controller.advance(t, h)
                signals[_GRADE] = driver.grade(t, yp)
                take(gather_p, None, p_in, "clip")
                advance_plant(t, t1)
            rows[k + 1] = signals
            rows[k + 1, 0] = t1
            n_rec = k + 2
            if progress is not None and (k + 1) % 2000 == 0:
                progress(k + 1, n)
        k = n
    except Exception as exc:  # a slave failure: keep what was computed
        error = exc
    finally:
        _terminate(plant, controller)
    if progress is not None:
        progress(k, n)
    return _result(rows[:n_rec], k, clock() - wall0, error, plant_slave, controller_slave,
                   event_rows=np.array(events).reshape(-1, width))  # fmt: skip


def _segment_loop(plant, controller, jacobi: bool, plant_first: bool, t0: float, h: float,
                  signals: np.ndarray, rows: np.ndarray, gather_p, gather_c):  # fmt: skip
    """The C loop of camt.orchestration.cosim.native.segment_loop for these slaves, or None where it
    does
    not apply (other slaves, no C compiler): the Python loop then makes every step."""
    try:
        from camt.orchestration.cosim.native import segment_loop
    except ImportError:  # pragma: no cover - a packaging without the helper
        return None
    if jacobi:
        scheme = segment_loop.JACOBI
    else:
        scheme = segment_loop.PLANT_FIRST if plant_first else segment_loop.CONTROLLER_FIRST
    return segment_loop.for_run(plant, controller, scheme, t0, h, signals, rows, gather_p,
                                gather_c, _PLANT_SLICE.start, _CTL_SLICE.start)  # fmt: skip


def _result(
    trace: np.ndarray,
    steps: int,
    wall_s: float,
    error: Exception | None,
    plant_slave,
    controller_slave,
    in_slaves: float = 0.0,
    event_rows: np.ndarray | None = None,
) -> RunResult:
    """A loop's RunResult: its recorded rows and timing, with each slave's own event log (a
    slave without one: None → [])."""
    return RunResult(
        trace=trace,
        steps_done=steps,
        wall_s=wall_s,
        time_in_slaves_s=in_slaves,
        error=error,
        plant_events=list(getattr(plant_slave, "events", []) or []),
        controller_events=list(getattr(controller_slave, "events", []) or []),
        event_rows=event_rows,
    )


def recorded(rows: np.ndarray) -> int:
    """How many rows of a `rows` buffer were recorded (the leading rows with a time)."""
    missing = np.flatnonzero(np.isnan(rows[:, 0]))
    return int(missing[0]) if missing.size else len(rows)


def _terminate(*slaves) -> None:
    """Terminate every slave at the end of a run, whatever happened: a failing terminate is a
    warning, so that it never hides the error that ended the run."""
    for slave in slaves:
        try:
            slave.terminate()
        except Exception as exc:  # pragma: no cover - terminate must not hide the cause
            print(f"warning: terminating {getattr(slave, 'name', slave)}: {exc}", file=sys.stderr)
