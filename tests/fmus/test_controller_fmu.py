"""ShiftController.fmu: valid, described from the port declaration, and the very controller
component when run in a fresh process through fmpy."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
import zipfile

import pytest

from camt.controller import (
    ControllerInputs,
    ControllerParameters,
    ShiftController,
    inputs_from_plant,
)
from camt.controller.ports import INPUT_PORTS, OUTPUT_PORTS, PORTS
from camt.fmus.build import validate
from camt.plant import Plant, PlantInputs, PlantParameters, consistent_initial_state
from conftest import run_probe

pytestmark = pytest.mark.integration

H = 1e-4
OUT = [p.name for p in OUTPUT_PORTS]


@pytest.fixture(scope="module")
def controller_fmu(fmu_dir):
    return fmu_dir / "ShiftController.fmu"


def _closed_loop_inputs(steps: int) -> list[dict]:
    """Controller inputs seen in a Python closed-loop 1→2 upshift (request at 10 ms)."""
    p = PlantParameters()
    plant = Plant(p, consistent_initial_state(p, 1, 10.0, 200.0))
    ctl = ShiftController(ControllerParameters.from_plant(p))
    y = plant.outputs
    seen = []
    for k in range(steps):
        u_c = inputs_from_plant(y, 200.0, 2 if k >= 100 else 0)
        seen.append(dict(u_c._asdict()))
        u = ctl.step(k * H, H, u_c)
        y = plant.step(k * H, H, PlantInputs(u.motor_voltage, u.gear_select, u.sleeve_force, 0.0))
    return seen


def _python_outputs(inputs: list[dict], params=None) -> list[dict]:
    """The adapter's semantics in Python: doStep(t, h) consumes the inputs as of t + h."""
    ctl = ShiftController(params)
    out = []
    for k, u in enumerate(inputs):
        y = ctl.step(k * H + H, H, ControllerInputs(**u))  # t + h exactly as the adapter
        out.append(dict(y._asdict()))
    return out


def test_fmpy_validate_reports_no_problems(controller_fmu):
    assert validate(controller_fmu) == []


def test_model_description_is_the_port_declaration(controller_fmu):
    with zipfile.ZipFile(controller_fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    svs = root.find("ModelVariables").findall("ScalarVariable")
    assert [sv.get("name") for sv in svs] == [p.name for p in PORTS]
    for vr, (sv, port) in enumerate(zip(svs, PORTS, strict=True)):
        assert int(sv.get("valueReference")) == vr
        assert (sv.get("causality"), sv.get("variability")) == (port.causality, port.variability)
        assert sv[0].tag == port.type
    # the adapter computes its commands inside doStep: no output depends directly on an input
    # at a communication point, so FMI's dependencies are empty (the algorithmic
    # dependencies, `depends_on`, are documented in docs/PORTS.md)
    index = {p.name: k + 1 for k, p in enumerate(PORTS)}
    outputs = root.find("ModelStructure/Outputs").findall("Unknown")
    assert [int(u.get("index")) for u in outputs] == [index[p.name] for p in OUTPUT_PORTS]
    assert all(u.get("dependencies") == "" for u in outputs)
    assert all(p.depends_on for p in OUTPUT_PORTS)


def test_packed_fmu_equals_the_python_component(controller_fmu, tmp_path):
    steps = 9000  # the whole 1→2 upshift, every stage
    inputs = _closed_loop_inputs(steps)
    expected = _python_outputs(inputs)
    assert {0, 1, 2, 3, 4, 5} <= {o["shift_stage"] for o in expected}
    result = run_probe(
        {"fmu": str(controller_fmu), "h": H, "steps": steps, "inputs": inputs, "outputs": OUT,
         "save_restore_at": 4000, "reset": True, "instances": 2,
         "second_parameters": {"t_release": 0.05}},
        tmp_path,
    )  # fmt: skip
    assert result["project_modules"] == []
    first, second = result["traces"]
    assert first == expected  # bit for bit
    assert second != first  # its own parameters: no shared state
    fast = _python_outputs(inputs, ControllerParameters(t_release=0.05))
    assert second == fast
    assert result["replay"] == first[4001:]
    assert result["after_reset"] == expected


@pytest.mark.parametrize(
    ("call", "message"),
    [
        ({"t": 0.0, "h": H, "inputs": {"motor_speed": math.nan}}, "motor_speed"),
        ({"t": 0.0, "h": H, "inputs": {"torque_demand": math.inf}}, "torque_demand"),
        ({"t": 0.0, "h": 0.0}, "must be finite and > 0"),
        ({"t": 1.0, "h": H}, "does not continue"),
    ],
)
def test_bad_calls_are_discarded_with_a_clear_log(controller_fmu, tmp_path, call, message):
    good = {"motor_speed": 420.0, "motor_current": 400.0, "wheel_speed": 33.3,
            "output_speed": 33.3, "engaged_gear": 1, "sleeve_position": 9e-3,
            "torque_demand": 200.0, "gear_request": 0}  # fmt: skip
    result = run_probe(
        {"fmu": str(controller_fmu), "h": H, "steps": 0, "inputs": good, "outputs": OUT,
         "calls": [{**call, "inputs": {**good, **call.get("inputs", {})}},
                   {"t": 0.0, "h": H, "inputs": good}]},
        tmp_path,
    )  # fmt: skip
    assert [c["status"] for c in result["calls"]] == [2, 0]
    # logged with the status the call returned (fmi2Discard)
    assert any(message in m["message"] for m in result["logs"] if m["status"] == 2)


def test_sample_period_warning_reaches_the_fmu_log(controller_fmu, tmp_path):
    good = {"motor_speed": 420.0, "motor_current": 400.0, "wheel_speed": 33.3,
            "output_speed": 33.3, "engaged_gear": 1, "sleeve_position": 9e-3,
            "torque_demand": 200.0, "gear_request": 0}  # fmt: skip
    result = run_probe(
        {"fmu": str(controller_fmu), "h": 1e-3, "steps": 2, "inputs": good, "outputs": OUT},
        tmp_path,
    )
    warnings = [m["message"] for m in result["logs"] if m["status"] == 1]
    assert any("omega_c*h = 2" in w for w in warnings), result["logs"]


def test_ports_match_the_named_tuples():
    assert tuple(p.name for p in INPUT_PORTS) == ControllerInputs._fields
