"""The same two FMUs under other co-simulation masters: Ecos (ecospy) and libcosim (libcosimpy).

Both are Jacobi fixed-step masters with an initialization pass: they read the FMUs' outputs
in initialization mode and pass them along the connections before the FMUs leave it. The
FMUs compute those outputs from the values set so far (fmus/slave_support.py), so the
controller starts from the plant's initial outputs with its bumpless holding command — this
project's `simulation: {coupling: jacobi, initialization: exchange}`, the default
initialization (tests/interop/test_other_masters.py: round-off agreement).

The system is wired through each tool's own API with the connections of the coupling
contract, the scenario's parameters as start values, its
constant torque demand set before the start, and its timed shift requests applied by
stepping to the request time and setting the controller's `gear_request` input. Outputs are
read after every step, so the traces line up with this project's Jacobi traces row by row.

Time: Ecos passes a running sum of h as the communication point (its fixed-step algorithm
returns currentTime + stepSize), libcosim integer nanoseconds converted to seconds (h =
double(t_k+1) - double(t_k), jittering by ulps); this project's master passes t0 + k·h. The
controller FMU puts the host's t and h back on its sample grid start + k·h
(fmus/native/controller_model.c): before it did, a stage whose duration is a whole number of
steps ended one step later under Ecos whenever the running sum fell an ulp short — the
engage stage of the 1→2 upshift began at 0.6855 s instead of 0.6854 s, 1e-2 relative from
there on (tests/interop/test_other_masters.py runs whole shifts up and down).

These masters are optional dev dependencies; each function raises ImportError when its
package is missing.

FMI 3.0 (issue 17): Ecos (ecospy 0.7.2) loads and runs the FMI 3 builds of both FMUs, mixed
with FMI 2 ones too, with the traces of the FMI 2 pair (tests/interop/test_fmi3_other_masters.py).
libcosim (libcosimpy 0.0.6) does not load FMI 3.0 FMUs: :func:`run_libcosim` refuses them.
"""

from __future__ import annotations

import numpy as np

from camt.orchestration.interop.ssp import CONNECTIONS
from camt.orchestration.running.runner import ensure_default_fmus, plant_parameter_values
from camt.orchestration.scenario.language import Scenario

#: signals read back after every step: (component, output) — the plant's motion and the
#: controller's commands and stage, so that a comparison sees which one departs first
SOURCES = {
    **{n: "plant" for n in ("vehicle_speed", "vehicle_acceleration", "vehicle_jerk",
                            "motor_speed", "motor_current", "sleeve_position", "engaged_gear")},
    **{n: "controller" for n in ("motor_voltage", "sleeve_force", "gear_select",
                                 "shift_stage")},
}  # fmt: skip
SIGNALS = tuple(SOURCES)


def _requests(scenario: Scenario) -> list[tuple[int, int]]:
    """(step index at which the request is set, gear) of the timed shift requests."""
    out = []
    for s in scenario.shifts:
        if s.at is None:
            raise ValueError("only timed shift requests can be given to another master")
        out.append((int(np.ceil(s.at / scenario.step - 1e-9)), s.gear))
    return sorted(out)


def _start_values(scenario: Scenario) -> dict[str, dict]:
    """Start values per component: the scenario's parameters, the initial operating point and
    the torque demand (the controller's input, held)."""
    demand = scenario.torque_demand
    controller = dict(scenario.controller.parameters)
    controller["torque_demand"] = float(demand if isinstance(demand, float) else demand(0.0))
    return {"plant": plant_parameter_values(scenario), "controller": controller}


def _types(path) -> dict[str, str]:
    """Variable name → the contract's type name (an FMI 3 Float64 is a Real, Int32 an
    Integer: camt.orchestration.interop.conformance.contract_type)."""
    from fmpy import read_model_description

    from camt.orchestration.interop.conformance import contract_type

    variables = read_model_description(str(path)).modelVariables
    return {v.name: contract_type(v.type) for v in variables}


def run_ecos(scenario: Scenario, record: bool = True) -> dict[str, np.ndarray]:
    """The scenario under Ecos (in-process, ecospy); traces of SIGNALS after every step.

    record=False steps between the shift requests in one call and reads nothing (for
    timing); the result then holds only "stepping_s", the wall time of the stepping.
    """
    from ecospy import EcosSimulation, EcosSimulationStructure

    ensure_default_fmus(scenario, quiet=True)
    components = {"plant": scenario.plant.fmu, "controller": scenario.controller.fmu}
    with EcosSimulationStructure() as structure:
        for name, path in components.items():
            structure.add_model(name, str(path))
        types = {name: _types(path) for name, path in components.items()}
        for a, out, b, inp in CONNECTIONS:
            connect = (
                structure.make_int_connection
                if types[a][out] == "Integer"
                else structure.make_real_connection
            )
            connect(f"{a}::{out}", f"{b}::{inp}")
        params = {}
        for role, values in _start_values(scenario).items():
            for key, value in values.items():
                kind = types[role][key]
                params[f"{role}::{key}"] = int(value) if kind == "Integer" else (
                    bool(value) if kind == "Boolean" else float(value))  # fmt: skip
        structure.add_parameter_set("scenario", params)
        with EcosSimulation(structure=structure, step_size=scenario.step) as sim:
            sim.init(parameter_set="scenario")

            def request(gear: int) -> None:
                sim.set_integer("controller::gear_request", gear)

            def read(name: str) -> float:
                role = SOURCES[name]
                get = sim.get_integer if types[role][name] == "Integer" else sim.get_real
                return get(f"{role}::{name}")

            return _stepping(scenario, sim.step, request, read if record else None)


def run_libcosim(scenario: Scenario, record: bool = True) -> dict[str, np.ndarray]:
    """The scenario under libcosim (in-process, libcosimpy); traces of SIGNALS after every
    step, recorded by libcosim's time-series observer (record=False: only the stepping's
    wall time, see :func:`run_ecos`; with record=True "stepping_s" includes recording)."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    quiet_libcosim()
    ensure_default_fmus(scenario, quiet=True)
    refuse_fmi3_in_libcosim(scenario)
    step_ns = round(scenario.step * 1e9)
    execution = CosimExecution.from_step_size(step_size=step_ns)
    slaves, refs = {}, {}
    for name, component in (("plant", scenario.plant), ("controller", scenario.controller)):
        slave = CosimLocalSlave(fmu_path=str(component.fmu), instance_name=name)
        slaves[name] = execution.add_local_slave(local_slave=slave)
        refs[name] = {
            v.name.decode(): (v.reference, v.type) for v in execution.slave_variables(slaves[name])
        }
    for a, out, b, inp in CONNECTIONS:
        src, dst = refs[a][out], refs[b][inp]
        if src[1] == 1:  # integer
            execution._CosimExecution__connect_int_variables(
                execution._CosimExecution__ptr, slaves[a], src[0], slaves[b], dst[0]
            )  # connect_integer_variables is misspelt in libcosimpy 0.0.6 (INTEROP.md)
        else:
            execution.connect_real_variables(slaves[a], src[0], slaves[b], dst[0])
    types = {"plant": _types(scenario.plant.fmu), "controller": _types(scenario.controller.fmu)}
    for role, values in _start_values(scenario).items():
        for key, value in values.items():
            kind = types[role][key]
            ref = refs[role][key][0]
            if kind == "Integer":
                execution.integer_initial_value(slaves[role], ref, int(value))
            elif kind == "Boolean":
                execution.boolean_initial_value(slaves[role], ref, bool(value))
            else:
                execution.real_initial_value(slaves[role], ref, float(value))
    manipulator = CosimManipulator.create_override()
    execution.add_manipulator(manipulator=manipulator)
    request_ref = refs["controller"]["gear_request"][0]
    n = scenario.n_steps
    if record:
        # libcosim records every step itself (a time-series observer): reading the values
        # back after each step costs a foreign call per signal and step
        from libcosimpy.CosimEnums import CosimVariableType

        observer = CosimObserver.create_time_series(buffer_size=n + 1)
        execution.add_observer(observer=observer)
        for name in SIGNALS:
            ref, kind = refs[SOURCES[name]][name]
            variable = CosimVariableType.INTEGER if kind == 1 else CosimVariableType.REAL
            if not observer.start_time_series(slaves[SOURCES[name]], ref, variable):
                raise RuntimeError(f"libcosim: cannot observe {SOURCES[name]}.{name}")
    else:  # as the timing has always been taken (bench/bench_cosim.py): a last-value observer
        execution.add_observer(observer=CosimObserver.create_last_value())

    def step(count: int) -> None:
        execution.step(step_count=count)

    def request(gear: int) -> None:
        manipulator.slave_integer_values(slaves["controller"], [request_ref], [gear])

    traces = _stepping(scenario, step, request, None)
    if record:
        for name in SIGNALS:
            ref, kind = refs[SOURCES[name]][name]
            read = (observer.time_series_integer_samples if kind == 1
                    else observer.time_series_real_samples)  # fmt: skip
            samples = read(slaves[SOURCES[name]], ref, 1, n)
            values = np.asarray(samples[-1] if isinstance(samples, tuple) else samples, float)
            if len(values) != n:
                raise RuntimeError(f"libcosim recorded {len(values)} of {n} steps of {name}")
            traces[name] = values
    return traces


def refuse_fmi3_in_libcosim(scenario: Scenario) -> None:
    """libcosim (libcosimpy 0.0.6) loads FMI 1.0 and 2.0 FMUs only: given an FMI 3.0 FMU its
    FMI layer finds an "Unsupported FMI version", and libcosimpy's add_local_slave then
    crashes the process (SIGSEGV, tried here) instead of raising. So an FMI 3 FMU is refused
    first, with a ValueError naming it."""
    from fmpy import read_model_description

    for role, component in (("plant", scenario.plant), ("controller", scenario.controller)):
        version = read_model_description(str(component.fmu)).fmiVersion
        if str(version).startswith("3"):
            raise ValueError(
                f"libcosim: the {role} FMU {component.fmu.name} is FMI {version}; libcosim "
                "(libcosimpy 0.0.6) loads FMI 1.0 and 2.0 FMUs only (given an FMI 3 FMU it "
                "crashes): use the FMI 2.0 build, or Ecos, which runs FMI 3.0"
            )


def quiet_libcosim() -> None:
    """libcosim's log at WARNING and above: at its default level the FMI Library prints a
    dozen debug lines per FMU load and per state change on stdout."""
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.WARNING)


def _stepping(scenario: Scenario, step, request, read) -> dict[str, np.ndarray]:
    """Step through the scenario, applying the shift requests; read SIGNALS after every step
    (or, with read=None, step from request to request in one call and only time it)."""
    import time

    requests = _requests(scenario)
    t0 = time.perf_counter()
    if read is None:
        k = 0
        for at, gear in [*requests, (scenario.n_steps, None)]:
            if at > k:
                step(min(at, scenario.n_steps) - k)
                k = min(at, scenario.n_steps)
            if gear is not None:
                request(gear)
        return {"stepping_s": np.array(time.perf_counter() - t0)}
    traces = {name: np.empty(scenario.n_steps) for name in SIGNALS}
    for k in range(scenario.n_steps):
        while requests and requests[0][0] <= k:
            request(requests.pop(0)[1])
        step(1)
        for name in SIGNALS:
            traces[name][k] = read(name)
    traces["stepping_s"] = np.array(time.perf_counter() - t0)
    return traces
