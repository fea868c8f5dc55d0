"""CamtPlant.fmu: valid to the letter, described from the port declaration, and the very
plant component when run in a fresh process through fmpy."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest

from camt.fmus.build import validate
from camt.plant import Plant, PlantInputs, PlantParameters, consistent_initial_state
from camt.plant.ports import INPUT_PORTS, OUTPUT_PORTS, PORTS
from camt.plant.scripted_shift import ScriptedShifts
from conftest import run_probe

pytestmark = pytest.mark.integration

H = 1e-4
OUT = [p.name for p in OUTPUT_PORTS]
INIT = {"initial_gear": 1, "initial_vehicle_speed": 10.0, "initial_motor_torque": 200.0}


def _core_initial_state(params: PlantParameters, gear=1, speed=10.0, torque=200.0):
    """The initial state the FMU starts from: the core's consistent initial state, solved in
    C (plant.consistent_initial_state, in numpy, agrees to round-off: <= 6e-16 in the
    twists), as the Python component's initial state."""
    from camt.plant import _native
    from camt.plant.plant import PlantInitialState
    from camt.plant.synchronizer import SleeveState

    status, c = _native.consistent_initial_state(params, gear, speed, torque, 0.0, None)
    assert status == 0, c
    python = consistent_initial_state(params, gear, speed, torque)
    assert np.allclose(python.state, c.x[:], rtol=1e-14, atol=1e-14)
    s = c.sleeve
    sleeve = SleeveState(s.position, s.velocity, s.side, bool(s.cone_locked), bool(s.meshed))
    return PlantInitialState(np.array(c.x[:]), sleeve, c.motor_voltage, c.road_grade)


def _python_trace(params: PlantParameters, steps: int):
    """The Python component's outputs and the inputs it was given, step by step."""
    plant = Plant(params, _core_initial_state(params))
    driver = ScriptedShifts(params, first_shift=0.02)
    y = plant.outputs
    inputs, outputs = [], []
    for k in range(steps):
        u = driver.inputs(k * H, y)
        y = plant.step(k * H, H, u)
        inputs.append(dict(u._asdict()))
        outputs.append({n: getattr(y, n) for n in OUT})
    return inputs, outputs, plant


def test_fmpy_validate_reports_no_problems(plant_fmu):
    assert validate(plant_fmu) == []


def test_model_description_is_the_port_declaration(plant_fmu):
    with zipfile.ZipFile(plant_fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    svs = root.find("ModelVariables").findall("ScalarVariable")
    assert [sv.get("name") for sv in svs] == [p.name for p in PORTS]
    for vr, (sv, port) in enumerate(zip(svs, PORTS, strict=True)):
        assert int(sv.get("valueReference")) == vr  # registration order = declaration order
        assert sv.get("causality") == port.causality
        assert sv.get("variability") == port.variability
        typed = sv[0]
        assert typed.tag == port.type
        assert (typed.get("unit") or "") == (port.unit if port.type == "Real" else "")
        if port.minimum is not None:
            assert float(typed.get("min")) == port.minimum
    outputs = root.find("ModelStructure/Outputs").findall("Unknown")
    assert [int(u.get("index")) for u in outputs] == [PORTS.index(p) + 1 for p in OUTPUT_PORTS]
    assert all(u.get("dependencies") == "" for u in outputs)  # the plant breaks every loop
    assert len(root.find("ModelStructure/InitialUnknowns")) == len(OUTPUT_PORTS)
    units = {u.get("name") for u in root.find("UnitDefinitions")}
    assert {"rad/s", "N.m", "m/s3"} <= units
    assert root.find("CoSimulation").get("canGetAndSetFMUstate") == "true"


def test_packed_fmu_equals_the_python_component(plant_fmu, tmp_path):
    steps = 7000  # through pull-out, unmesh, free fly, cone lock, ring index, entry, impact
    inputs, expected, plant = _python_trace(PlantParameters(), steps)
    # the force engagement model's (the default, PHYSICS.md §7) chain of events
    assert {"pull_out", "unmesh", "lock", "ring_index", "enter", "impact"} <= {
        e.kind for e in plant.events
    }
    result = run_probe(
        {"fmu": str(plant_fmu), "h": H, "steps": steps, "parameters": INIT,
         "inputs": inputs, "outputs": OUT},
        tmp_path,
    )  # fmt: skip
    assert result["project_modules"] == []  # the FMU ran its own packed copy
    assert result["statuses"] == [0]
    got = result["traces"][0]
    for k in (0, 1, steps // 2, steps - 1):
        assert got[k] == expected[k], k
    assert got == expected  # bit for bit


def test_two_instances_do_not_share_state_and_reset_restores(plant_fmu, tmp_path):
    steps = 1500
    inputs, expected, _ = _python_trace(PlantParameters(), steps)
    heavy = PlantParameters(M=1800.0)
    _, expected_heavy, _ = _python_trace(heavy, steps)
    result = run_probe(
        {"fmu": str(plant_fmu), "h": H, "steps": steps, "parameters": INIT,
         "second_parameters": {"M": 1800.0}, "instances": 2, "inputs": inputs,
         "outputs": OUT, "reset": True},
        tmp_path,
    )  # fmt: skip
    first, second = result["traces"]
    assert first == expected
    assert second != first
    # the heavy instance saw the same inputs as the Python run only while no feedback
    # differed: compare the first steps, before the driver's decisions could diverge
    assert second[:10] == expected_heavy[:10]  # the first driver sample, held for 10 steps
    assert result["after_reset"] == expected


def test_fmu_state_save_restore_is_bit_for_bit(plant_fmu, tmp_path):
    steps = 7000
    inputs, _, _ = _python_trace(PlantParameters(), steps)
    k0 = 3500  # mid-shift: the sleeve returning toward neutral, the cone lock still ahead
    result = run_probe(
        {"fmu": str(plant_fmu), "h": H, "steps": steps, "parameters": INIT,
         "inputs": inputs, "outputs": OUT, "save_restore_at": k0},
        tmp_path,
    )  # fmt: skip
    assert result["replay"] == result["traces"][0][k0 + 1 :]
    assert result["serialized_bytes"] > 100
    # serialized, deserialized into another instance: the same steps, bit for bit
    assert result["replay_deserialized"] == result["replay"]
    assert result["reserialized_equal"]


@pytest.mark.parametrize(
    ("calls", "message"),
    [
        ([{"t": 0.0, "h": H, "inputs": {"motor_voltage": math.nan}}], "motor_voltage = nan"),
        ([{"t": 0.0, "h": H, "inputs": {"motor_voltage": math.inf}}], "motor_voltage = inf"),
        ([{"t": 0.0, "h": 0.0}], "step size h = 0.0"),
        ([{"t": 0.0, "h": -H}], "must be finite and > 0"),
        ([{"t": 0.0, "h": H}, {"t": 5 * H, "h": H}], "does not continue"),
        ([{"t": 0.0, "h": 2.0}], "past the stop time"),
        ([{"t": 0.0, "h": H, "inputs": {"gear_select": 7}}], "gear_select = 7"),
        ([{"t": 0.0, "h": H, "inputs": {"motor_voltage": 1000.0}}], "exceeds the supply"),
    ],
)
def test_bad_calls_are_discarded_with_a_clear_log_and_recoverable(
    plant_fmu, tmp_path, calls, message
):
    good = {"motor_voltage": 220.0, "gear_select": 1, "sleeve_force": 0.0, "road_grade": 0.0}
    retry = {"t": 0.0 if len(calls) == 1 else H, "h": H, "inputs": good}
    result = run_probe(
        {"fmu": str(plant_fmu), "h": H, "steps": 0, "parameters": INIT, "stop_time": 1.0,
         "inputs": good, "outputs": OUT, "calls": [*calls, retry]},
        tmp_path,
    )  # fmt: skip
    statuses = [c["status"] for c in result["calls"]]
    assert statuses[-2] == 2  # fmi2Discard, never Fatal
    assert statuses[-1] == 0  # rejected input: the plant is unchanged and goes on
    # logged with the status the call returned (fmi2Discard), naming the call and the time
    discards = [m["message"] for m in result["logs"] if m["status"] == 2]
    assert any(message in m and m.startswith("fmi2DoStep at t = ") for m in discards), result[
        "logs"
    ]


def test_bad_parameter_is_reported_and_every_step_refused(plant_fmu, tmp_path):
    result = run_probe(
        {"fmu": str(plant_fmu), "h": H, "steps": 0,
         "parameters": {**INIT, "K1": -1.0, "C1": 50.0}, "inputs": {}, "outputs": OUT,
         "calls": [{"t": 0.0, "h": H}, {"t": 0.0, "h": H}]},
        tmp_path,
    )  # fmt: skip
    # FMI 2.0: the initialization fails with fmi2Error, and the instance is in the error
    # state, where every fmi2DoStep is refused with fmi2Error
    assert result["init_statuses"] == [3]
    assert [c["status"] for c in result["calls"]] == [3, 3]
    errors = [m["message"] for m in result["logs"] if m["status"] == 3]
    assert any("fmi2ExitInitializationMode" in m and "initialization failed" in m
               and "'K1' = -1.0" in m for m in errors), errors  # fmt: skip
    assert all("refused in state error" in m for m in errors[1:]), errors


def test_failed_initialization_is_an_error_with_the_cores_message(plant_fmu, tmp_path):
    # the log text reaches the logger as the argument of "%s" (printf-safe; fmpy's proxy
    # formats it), so the message arrives verbatim
    result = run_probe(
        {"fmu": str(plant_fmu), "h": H, "steps": 0, "parameters": {**INIT, "initial_gear": 9},
         "inputs": {}, "outputs": OUT, "calls": [{"t": 0.0, "h": H}]},
        tmp_path,
    )  # fmt: skip
    assert result["init_statuses"] == [3]
    assert result["calls"][0]["status"] == 3
    assert any("initial gear = 9" in m["message"] for m in result["logs"])


def test_input_ports_match_plant_inputs():
    assert tuple(p.name for p in INPUT_PORTS) == PlantInputs._fields
    from camt.plant import PlantOutputs

    assert ("time", *OUT) == PlantOutputs._fields


def test_docs_port_tables_are_generated_from_the_declarations():
    from pathlib import Path

    from camt.fmus.port_table import render

    committed = Path(__file__).resolve().parents[2] / "docs" / "PORTS.md"
    assert committed.read_text() == render(), (
        "regenerate: python -m camt.fmus.port_table > docs/PORTS.md"
    )
