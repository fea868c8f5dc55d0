"""The plant core (src/plant/native/plant.c) and its binding (camt.plant._native).

The binding exposes every port of camt.plant.ports in declaration order; the core's parameter
check is the dataclass's (same ranges, same messages); the core's step validation gives the
Python implementation's messages; save/restore and step_array agree with step bit for bit;
and, when the pure-Python checkout is at hand, a scripted shift sequence matches the
Python step to round-off.
"""

from __future__ import annotations

import ctypes
import dataclasses
import json
import math
import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from camt.plant import (
    ParameterError,
    Plant,
    PlantInputError,
    PlantInputs,
    PlantOutputs,
    PlantParameters,
    _native,
    consistent_initial_state,
    ports,
)

H = 1e-4
REF = Path(os.environ.get("CAMT_REF_PYTHON", "/work/ref-python"))


def test_binding_exposes_every_port_in_declaration_order():
    assert tuple(p.name for p in ports.INPUT_PORTS) == _native.INPUT_NAMES
    assert tuple(p.name for p in ports.OUTPUT_PORTS) == _native.OUTPUT_NAMES
    assert PlantInputs._fields == _native.INPUT_NAMES
    assert PlantOutputs._fields == ("time", *_native.OUTPUT_NAMES)
    p = PlantParameters()
    plant = Plant(p, consistent_initial_state(p, 1, 10.0, 100.0))
    out = plant.step(0.0, H, PlantInputs(plant.snapshot().motor_voltage, 1, 0.0, 0.0))
    view = plant.output_array
    for k, name in enumerate(_native.OUTPUT_NAMES):
        assert view[k] == getattr(out, name), name
    assert isinstance(out.engaged_gear, int) and out.engaged_gear == 1


def test_structs_match_the_header():
    assert _native.LIB.camt_plant_state_sizeof() == ctypes.sizeof(_native.State)
    assert _native.MODEL_SIZE >= _native.OFFSET_CALL + 6 * 8
    fields = [f.name for f in dataclasses.fields(PlantParameters)]
    names = [name for name, _ in _native.ParamStruct._fields_]
    assert [n for n in names if n != "n_gear_ratios"] == fields


# ---------------------------------------------------------------- parameters
def _bad_values(f):
    meta = f.metadata
    lo, hi = meta["minimum"], meta["maximum"]
    yield lo if not meta["min_inclusive"] else lo - 1.0
    yield -1.0
    if math.isfinite(hi):
        yield hi * 1.5
    yield math.nan
    yield math.inf


def _python_message(**change) -> str:
    with pytest.raises(ParameterError) as info:
        PlantParameters(**change)
    return str(info.value)


def _c_message(params: PlantParameters, **raw) -> str | None:
    s = _native.param_struct(params)
    for name, value in raw.items():
        setattr(s, name, value)
    message = ctypes.create_string_buffer(_native.MESSAGE_SIZE)
    if _native.LIB.camt_plant_check_params(ctypes.byref(s), message) == _native.OK:
        return None
    return message.value.decode()


@pytest.mark.parametrize(
    "field",
    [f for f in dataclasses.fields(PlantParameters) if "minimum" in f.metadata
     and f.name != "gear_ratios"],
    ids=lambda f: f.name,
)  # fmt: skip
def test_core_checks_every_range_with_the_dataclass_message(field):
    default = PlantParameters()
    assert _c_message(default) is None
    for value in _bad_values(field):
        assert _c_message(default, **{field.name: value}) == _python_message(**{field.name: value})


@pytest.mark.parametrize(
    "change",
    [
        {"Ke": 0.6},
        {"mu_static": 0.05},
        {"mesh_position": 2e-3},
        {"mesh_position": 9.5e-3},
        {"neutral_tolerance": 3e-3},
    ],
)
def test_core_checks_the_relations_with_the_dataclass_message(change):
    assert _c_message(PlantParameters(), **change) == _python_message(**change)


def test_core_checks_the_gear_ratios():
    p = PlantParameters()
    s = _native.param_struct(p)
    s.gear_ratios[2] = 2.5
    message = ctypes.create_string_buffer(_native.MESSAGE_SIZE)
    assert _native.LIB.camt_plant_check_params(ctypes.byref(s), message) == _native.BAD_INPUT
    assert message.value.decode() == _python_message(gear_ratios=(3.0, 2.0, 2.5, 1.0))
    s.gear_ratios[2] = -1.0
    _native.LIB.camt_plant_check_params(ctypes.byref(s), message)
    assert message.value.decode() == _python_message(gear_ratios=(3.0, 2.0, -1.0, 1.0))
    assert _c_message(PlantParameters(allow_ke_kt_mismatch=True), Ke=0.6) is None


# ---------------------------------------------------------------- step validation
@pytest.fixture
def plant():
    p = PlantParameters()
    init = consistent_initial_state(p, 1, 10.0, 100.0)
    pl = Plant(p, init)
    u = PlantInputs(init.motor_voltage, 1, 0.0, 0.0)
    for k in range(10):
        pl.step(k * H, H, u)
    return pl


@pytest.mark.parametrize(
    ("t", "h", "inputs", "message"),
    [
        (1e-3, H, (400.0, 1, 0.0, 0.0), "input motor_voltage = 400.0 V at t = 0.001 s exceeds the "
         "supply: |V| must be <= V_dc = 360.0 V (the controller must limit its voltage)"),
        (1e-3, H, (1.0, 1, -2.5, 0.0), "input sleeve_force = -2.5 N at t = 0.001 s must be >= 0"),
        (1e-3, H, (1.0, 1, 0.0, 1.6), "input road_grade = 1.6 rad at t = 0.001 s must be in "
         "(-pi/2, pi/2)"),
        (1e-3, H, (1.0, 7, 0.0, 0.0), "input gear_select = 7 at t = 0.001 s is not a gear: "
         "expected an integer in 0..4 (0 = neutral)"),
        (1e-3, H, (1.0, 2.5, 0.0, 0.0), "input gear_select = 2.5 at t = 0.001 s is not a gear: "
         "expected an integer in 0..4 (0 = neutral)"),
        (1e-3, H, (math.inf, 1, 0.0, 0.0), "input motor_voltage = inf at t = 0.001 s is not a "
         "finite number"),
        (1e-3, 0.0, (1.0, 1, 0.0, 0.0), "step size h = 0.0 s must be a finite number > 0"),
        (2e-3, H, (1.0, 1, 0.0, 0.0), "step time t = 0.002 s skips ahead: the plant is at "
         "t = 0.001 s (each step must start where the last one ended)"),
        (math.nan, H, (1.0, 1, 0.0, 0.0), "step time t = nan s is not a finite number"),
    ],
)  # fmt: skip
def test_core_rejects_a_step_with_the_python_message(plant, t, h, inputs, message):
    before = plant.get_state()
    with pytest.raises(PlantInputError) as info:
        plant.step(t, h, PlantInputs(*inputs))
    assert str(info.value) == message
    with pytest.raises(PlantInputError) as info:
        plant.step_array(t, h, inputs)
    assert str(info.value) == message
    assert plant.get_state() == before


def test_step_array_is_step(plant):
    twin = Plant(plant.p)
    twin.set_state(plant.get_state())
    u = PlantInputs(plant.outputs.motor_current * 0.0 + 150.0, 1, 0.0, 0.01)
    for _ in range(50):
        a = plant.step(plant.time, H, u)
        b = twin.step_array(twin.time, H, u)
        assert tuple(b) == a[1:]
    assert twin.outputs == a
    assert not plant.output_array.flags.writeable


# ---------------------------------------------------------------- state
def test_core_save_restore_is_bit_for_bit_through_a_shift():
    from plant_runs import run_scripted

    p = PlantParameters(engagement_model=0.0)  # the kinematic model's events (below)
    run = run_scripted(p, gears=(2,), seconds=0.15)
    plant, driver = run.plant, run.driver
    core = plant._core
    saved = core.save()
    saved_json = json.loads(json.dumps(plant.get_state()))
    y, first = plant.outputs, []
    for _ in range(6000):
        y = plant.step(plant.time, H, driver.inputs(plant.time, y))
        first.append(np.array(plant.output_array))
    assert {"contact", "lock", "mesh"} <= {e.kind for e in plant.events}
    for restore in (lambda: core.restore(saved), lambda: plant.set_state(saved_json)):
        assert restore() in (None, _native.OK)
        plant._outputs = None
        driver = run_scripted(p, gears=(2,), seconds=0.15).driver
        y = plant.outputs
        for k in range(6000):
            y = plant.step(plant.time, H, driver.inputs(plant.time, y))
            assert np.array_equal(plant.output_array, first[k]), k


def test_restore_refuses_a_broken_state(plant):
    s = plant._core.save()
    s.x[3] = math.nan
    assert plant._core.restore(s) == _native.BAD_INPUT
    assert "not a plant state" in plant._core.error()
    s = plant._core.save()
    s.x[2] += 1.0  # ω2 off i·ω3 in gear 1
    assert plant._core.restore(s) == _native.BAD_INPUT
    assert "coupled in gear 1 needs sync speed" in plant._core.error()
    s = plant._core.save()
    s.sleeve.side = 9
    assert plant._core.restore(s) == _native.BAD_INPUT


def test_consistent_initial_state_messages_are_pythons():
    p = PlantParameters()
    with pytest.raises(ParameterError, match=r"^initial gear = 9 must be an integer in 0\.\.4$"):
        consistent_initial_state(p, 9, 10.0)
    with pytest.raises(ParameterError, match=r"^initial gear = True"):
        consistent_initial_state(p, True, 10.0)
    with pytest.raises(ParameterError, match=r"^initial vehicle_speed = nan is not finite$"):
        consistent_initial_state(p, 1, math.nan)


# ---------------------------------------------------------------- against the Python step
_REF_RUN = r"""
import pickle, sys
sys.path.insert(0, sys.argv[1] + "/src")
sys.path.insert(0, sys.argv[1] + "/tests/plant")
import numpy as np
import plant
from plant import PlantParameters
from plant_runs import run_scripted
assert plant.__file__.startswith(sys.argv[1]), plant.__file__
run = run_scripted(PlantParameters(), gears=(2, 3, 2, 1), seconds=float(sys.argv[3]))
events = [(e.time, e.kind, e.gear, e.detail) for e in run.plant.events]
pickle.dump((np.array(run.outputs, dtype=float), events), open(sys.argv[2], "wb"))
"""


@pytest.mark.skipif(not (REF / "src" / "plant" / "discretization.py").exists(),
                    reason="no pure-Python checkout")  # fmt: skip
def test_trace_matches_the_python_step(tmp_path):
    from plant_runs import run_scripted

    seconds = 1.2
    out = tmp_path / "ref.pkl"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    subprocess.run(
        [sys.executable, "-c", _REF_RUN, str(REF), str(out), str(seconds)], check=True, env=env
    )
    ref, ref_events = pickle.load(open(out, "rb"))  # noqa: SIM115
    # the pure-Python implementation had the kinematic engagement model only
    run = run_scripted(PlantParameters(engagement_model=0.0), gears=(2, 3, 2, 1), seconds=seconds)
    # the outputs added since the pure-Python implementation (the force engagement model's)
    # come after its columns
    new = np.array(run.outputs, dtype=float)[:, : ref.shape[1]]
    assert new.shape == ref.shape
    for k, name in enumerate(PlantOutputs._fields[: ref.shape[1]]):
        scale = max(np.max(np.abs(ref[:, k])), 1e-300)
        assert np.max(np.abs(new[:, k] - ref[:, k])) <= 1e-11 * scale, name
    events = [(e.time, e.kind, e.gear, e.detail) for e in run.plant.events]
    assert [e[1:3] for e in events] == [e[1:3] for e in ref_events]
    for a, b in zip(events, ref_events, strict=True):
        assert a[0] == pytest.approx(b[0], rel=1e-12, abs=1e-12)
        assert a[3] == pytest.approx(b[3], rel=1e-8, abs=1e-9)


def test_step_array_reads_the_input_array(plant):
    twin = Plant(plant.p)
    twin.set_state(plant.get_state())
    u = PlantInputs(120.0, 1, 0.0, 0.0)
    twin.input_array[:] = u
    for _ in range(20):
        a = plant.step(plant.time, H, u)
        b = twin.step_array(twin.time, H)
        assert tuple(b) == a[1:]
    twin.input_array[1] = 9.0
    with pytest.raises(PlantInputError, match="gear_select = 9 at"):
        twin.step_array(twin.time, H)


def test_step_sizes_of_an_integer_nanosecond_master_reuse_the_step_matrices():
    """libcosim passes h = double(t_k+1) - double(t_k) of integer-nanosecond time points:
    thousands of ulps of jitter in h. Those steps reuse the matrices of the first (each
    fresh set costs milliseconds), agree with steady steps to round-off, and the time
    still advances by exactly the h given."""
    import time

    p = PlantParameters()
    init = consistent_initial_state(p, 1, 10.0, 200.0)
    u = PlantInputs(init.motor_voltage, 1, 0.0, 0.0)
    k0, n = 40000, 300
    jittered = Plant(p, init, start_time=k0 * 100000 / 1e9)
    steady = Plant(p, init, start_time=k0 * 1e-4)
    sizes = set()
    t_start = time.perf_counter()
    for k in range(k0, k0 + n):
        t0, t1 = k * 100000 / 1e9, (k + 1) * 100000 / 1e9
        out = jittered.step(t0, t1 - t0, u)
        sizes.add(t1 - t0)
        assert out.time == t1
    elapsed = time.perf_counter() - t_start
    assert len(sizes) > 1  # the jitter is there
    assert elapsed < 0.1 * n * 1e-3  # a fresh set of matrices per step would take >= 1 ms
    for k in range(k0, k0 + n):
        ref = steady.step(k * 1e-4, 1e-4, u)
    a, b = np.array(out[1:]), np.array(ref[1:])
    assert np.allclose(a, b, rtol=1e-10, atol=1e-9)
