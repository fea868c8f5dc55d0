"""An FMU's outputs in initialization mode, as the master will read them (`camt check-fmu`).

The master initializes the plant first and gives its outputs at t0, with the driver's
inputs, to the controller during the controller's initialization (camt.orchestration.cosim.master):
whatever an FMU reports after fmi2ExitInitializationMode is what the other FMU's first step
uses. An FMU that computes its outputs only in doStep leaves their start values there — a
controller then commands 0 V over the first step (the motor current drops from 400 to
312 A), a plant reports gear 0 at rest. docs/PORTS.md (Initialization) states the rule; this
module checks it: instantiate, set the parameters and the initial inputs, enter and exit
initialization mode, read the outputs.

The FMU is loaded in a child process (``python -m camt.orchestration.interop.init_probe SPEC``), so
a
crash, a hang or a Python-written FMU's teardown cannot take the checking process down.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from typing import Any

#: the initial point when no scenario gives one: in first gear at 10 m/s, holding 150 N·m
DEFAULT_POINT = {
    "initial_gear": 1,
    "initial_vehicle_speed": 10.0,
    "initial_motor_torque": 150.0,
    "initial_road_grade": 0.0,
    "torque_demand": 150.0,
    "gear_request": 0,
    "stop_time": 1.0,
}
#: a probe that takes longer has hung (a real FMU initializes in well under a second)
TIMEOUT_S = 60.0
#: |vehicle_speed − initial_vehicle_speed| allowed at t0, relative to max(1 m/s, |v0|)
SPEED_TOLERANCE = 1e-3
REQUIREMENT = "outputs must be computed in initialization mode (docs/PORTS.md, Initialization)"


def initial_point(scenario=None) -> dict[str, Any]:
    """The run's initial point: the plant's `initial_*` values, the torque demand [N·m] and
    gear request at t0, the stop time [s]; :data:`DEFAULT_POINT` without a scenario."""
    if scenario is None:
        return dict(DEFAULT_POINT)
    from camt.orchestration.running.runner import plant_parameter_values

    values = plant_parameter_values(scenario)
    d = scenario.torque_demand
    return {
        **{k: values[k] for k in DEFAULT_POINT if k.startswith("initial_")},
        "torque_demand": d if isinstance(d, float) else d(0.0),
        "gear_request": 0,
        "stop_time": scenario.stop_time,
    }


def controller_inputs(point: dict[str, Any]) -> dict[str, float]:
    """The controller's inputs at t0 (contract names): the project's plant at the initial
    point (its consistent initial state) and the driver's inputs."""
    from camt.orchestration.cosim.slaves import ROLES, PythonPlant

    plant = PythonPlant({k: v for k, v in point.items() if k.startswith("initial_")})
    plant.initialize(0.0, point["stop_time"], None)
    measured = dict(zip((p.name for p in ROLES["plant"][1]), plant.outputs.tolist(), strict=True))
    driver = {"torque_demand": point["torque_demand"], "gear_request": point["gear_request"]}
    return {p.name: driver.get(p.name, measured.get(p.name)) for p in ROLES["controller"][0]}


def probe(path, role: str, port_map: dict, parameters: dict, inputs: list | None, stop: float):
    """The FMU's outputs after initialization (contract name → value, None when absent), or
    the error text, from a child process: (outputs | None, error | None)."""
    spec = {"path": str(path), "role": role, "port_map": port_map, "parameters": parameters,
            "inputs": inputs, "stop_time": stop}  # fmt: skip
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "camt.orchestration.interop.init_probe", json.dumps(spec)],
            capture_output=True, text=True, timeout=TIMEOUT_S,
        )  # fmt: skip
    except subprocess.TimeoutExpired:
        return None, f"no answer within {TIMEOUT_S:g} s (a hang in instantiate or initialization)"
    lines = proc.stdout.strip().splitlines()
    try:
        answer = json.loads(lines[-1])
    except (IndexError, ValueError):
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
        return None, f"the probe process ended with status {proc.returncode}: {' | '.join(tail)}"
    return answer.get("outputs"), answer.get("error")


def initialization_findings(path, role: str, port_map: dict, parameters: dict, point: dict):
    """(findings, fact): the conformance findings (camt.orchestration.interop.conformance.Finding)
    of the
    FMU's outputs in initialization mode at `point` (see :func:`initial_point`), and a line
    with the outputs checked (None when the probe failed)."""
    from camt.orchestration.interop.conformance import Finding

    if role == "plant":
        values = {k: v for k, v in point.items() if k.startswith("initial_")}
        values.update(parameters)
        outputs, error = probe(path, role, port_map, values, None, point["stop_time"])
    else:
        from camt.orchestration.cosim.slaves import ROLES

        given = controller_inputs(point)
        inputs = [given[p.name] for p in ROLES["controller"][0]]
        outputs, error = probe(path, role, port_map, parameters, inputs, point["stop_time"])
    if error is not None:
        return [Finding("error", None, f"initialization mode: {error}")], None
    problems = []
    shown = ("motor_voltage", "gear_select") if role == "controller" else (
        "engaged_gear", "vehicle_speed", "motor_speed")  # fmt: skip
    fact = ", ".join(f"{n} = {outputs[n]:.6g}" for n in shown)
    if role == "controller":
        v = outputs["motor_voltage"]
        w = given["motor_speed"]
        if v == 0.0 and w != 0.0:
            problems.append(("motor_voltage", (
                f"0 V after initialization at motor_speed = {w:.6g} rad/s, torque_demand = "
                f"{given['torque_demand']:.6g} N.m: the {REQUIREMENT}; the plant's first "
                "step would get 0 V"
            )))  # fmt: skip
    else:
        gear, v0 = point["initial_gear"], point["initial_vehicle_speed"]
        if outputs["engaged_gear"] != gear:
            problems.append(("engaged_gear", (
                f"{outputs['engaged_gear']:g} after initialization, initial_gear = {gear}: the "
                f"{REQUIREMENT}; the controller initializes from them"
            )))  # fmt: skip
        speed = outputs["vehicle_speed"]
        if abs(speed - v0) > SPEED_TOLERANCE * max(1.0, abs(v0)):
            problems.append(("vehicle_speed", (
                f"{speed:.6g} m/s after initialization, initial_vehicle_speed = {v0:.6g} m/s: "
                f"the {REQUIREMENT}; the controller initializes from them"
            )))  # fmt: skip

    def label(port: str) -> str:
        name = port_map.get(port, port)
        return port if name == port else f"{port} -> {name}"

    return [Finding("error", label(port), message) for port, message in problems], fact


def main(argv: list[str]) -> int:
    """The child: one FmuSlave instantiated and initialized; one JSON line on stdout."""
    spec = json.loads(argv[0])
    from camt.orchestration.cosim.slaves import ROLES, FmuSlave, SlaveError, exit_process

    try:
        slave = FmuSlave(spec["path"], spec["role"], spec["parameters"], spec["port_map"],
                         "check-fmu")  # fmt: skip
        try:
            slave.initialize(0.0, spec["stop_time"], spec["inputs"])
            names = (p.name for p in ROLES[spec["role"]][1])
            values = slave.outputs.tolist()
            answer = {"outputs": {n: None if math.isnan(x) else x
                                  for n, x in zip(names, values, strict=True)}}  # fmt: skip
        finally:
            slave.terminate()
    except SlaveError as exc:
        answer = {"error": str(exc)}
    except Exception as exc:  # a broken FMU may fail in any way: report it, do not crash
        answer = {"error": f"{type(exc).__name__}: {exc}"}
    print(json.dumps(answer))
    exit_process(0)
    return 0


if __name__ == "__main__":
    main(sys.argv[1:])
