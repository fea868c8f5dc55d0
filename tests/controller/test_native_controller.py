"""The C controller core and its binding: ports, layout, messages, and bit-for-bit agreement
with the last pure-Python controller (commit 46c2e2d, extracted from git) on every step.

The pure-Python implementation is the oracle: it is taken from the repository's history with
``git archive`` and imported under a module name of its own, then stepped side by side with
the core (closed loops on the test driveline of ``_controller_plants``, faults, requests,
automatic schedule, reset) and on the recorded inputs of reference runs of the shipped
scenarios. Outputs and event texts must be identical, not merely close.
"""

from __future__ import annotations

import ctypes
import dataclasses
import importlib.util
import io
import json
import math
import os
import random
import subprocess
import sys
import tarfile
import warnings
from pathlib import Path

import numpy as np
import pytest
from _controller_plants import MiniDriveline, run

from camt.controller import (
    ControllerInputError,
    ControllerInputs,
    ControllerParameterError,
    ControllerParameters,
    SampleRateWarning,
    ShiftController,
    _native,
    initial_outputs,
)
from camt.controller.ports import INPUT_PORTS, OUTPUT_PORTS

ROOT = Path(__file__).resolve().parents[2]
#: the last commit with the pure-Python controller
REFERENCE_COMMIT = "46c2e2d"
H = 1e-4
GOOD = ControllerInputs(420.0, 400.0, 33.3, 33.3, 1, 9e-3, 200.0, 0)


# ----------------------------------------------------------------- the oracle
@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The controller package of REFERENCE_COMMIT, importable as camt_reference_controller."""
    name = "camt_reference_controller"
    if name in sys.modules:
        return sys.modules[name]
    proc = subprocess.run(
        ["git", "-C", str(ROOT), "archive", REFERENCE_COMMIT, "src/controller"],
        capture_output=True,
    )
    if proc.returncode != 0:
        pytest.skip(f"commit {REFERENCE_COMMIT} not available: {proc.stderr.decode().strip()}")
    folder = tmp_path_factory.mktemp("reference")
    with tarfile.open(fileobj=io.BytesIO(proc.stdout)) as tar:
        tar.extractall(folder, filter="data")
    package = folder / "src" / "controller"
    spec = importlib.util.spec_from_file_location(
        name, package / "__init__.py", submodule_search_locations=[str(package)]
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def _bits(values) -> tuple:
    return tuple(float(v).hex() for v in values)


#: issue 15's policies switched to what the oracle does (they are on by default since the
#: force engagement model is: PHYSICS.md §7-8)
ORACLE_POLICIES = {"anti_jerk_gain": 0.0, "disengage_torque": 0.0, "block_detect_time": 0.0,
                   "engage_slip": 0.0}  # fmt: skip


class Twin:
    """Steps the core and the oracle with the same arguments; every output must be equal
    bit for bit (and of the same Python type), every error the same text."""

    def __init__(self, reference, params: ControllerParameters | None = None) -> None:
        params = (params or ControllerParameters()).replace(**ORACLE_POLICIES)
        # the policies added since the oracle's commit (issue 15: anti-jerk, the stage-2 hold,
        # overspeed protection, blocked-engagement pulses, the engagement slip) are not the
        # oracle's: it gets the parameters it has, and the runs compared here stay where the
        # new ones act as the oracle (ORACLE_POLICIES; the motor far below max_motor_speed)
        known = {f.name for f in dataclasses.fields(reference.ControllerParameters)}
        self.ref = reference.ShiftController(
            reference.ControllerParameters(
                **{k: v for k, v in params.as_dict().items() if k in known}
            )
        )
        self.ctl = ShiftController(params)
        self.steps = 0

    def step(self, t, h, inputs):
        try:
            expected = self.ref.step(t, h, inputs)
        except Exception as exc:
            with pytest.raises(Exception) as info:  # the oracle has its own classes
                self.ctl.step(t, h, inputs)
            assert type(info.value).__name__ == type(exc).__name__
            assert str(info.value) == str(exc)
            raise
        got = self.ctl.step(t, h, inputs)
        assert _bits(got) == _bits(expected), (t, got, expected)
        assert [type(v) for v in got] == [type(v) for v in expected]
        self.steps += 1
        return got

    def reset(self) -> None:
        self.ref.reset()
        self.ctl.reset()

    def check(self) -> None:
        assert [tuple(e) for e in self.ctl.events] == [tuple(e) for e in self.ref.events]
        assert self.ctl.stage == self.ref.stage
        assert self.ctl.target_gear == self.ref.target_gear
        assert self.ctl.queued_gear == self.ref.queued_gear
        assert self.ctl.fault_reason == self.ref.fault_reason
        assert self.ctl.filtered_wheel_speed == self.ref.filtered_wheel_speed
        a, b = self.ctl.last_shift_duration, self.ref.last_shift_duration
        assert a == b or (math.isnan(a) and math.isnan(b))


def upshift(t):
    return 2 if t >= 0.05 else 0


CLOSED_LOOPS = {
    "upshift": dict(duration=1.0, request=upshift),
    "t_D 0.05": dict(duration=0.8, request=upshift, params={"t_D": 0.05}),
    "t_D 0.5": dict(duration=2.2, request=upshift, params={"t_D": 0.5}),
    "queued, latest wins": dict(
        duration=2.0, request=lambda t: 0 if t < 0.05 else 2 if t < 0.1 else 3 if t < 0.2 else 4
    ),
    "queued then cancelled": dict(
        duration=1.5, request=lambda t: 0 if t < 0.05 else 2 if t < 0.1 else 3 if t < 0.2 else 2
    ),
    "no such gear, same gear": dict(
        duration=0.3, request=lambda t: [0, 7, 0, 1, -1, 2][min(5, int(t / 0.05))]
    ),
    "over-speed": dict(
        duration=0.3,
        request=lambda t: 1 if t >= 0.05 else 0,
        # the refusal of the request; the overspeed limit (not the oracle's) off
        params={"max_motor_speed": 300.0, "overspeed_gain": 0.0},
        gear=2,
    ),
    "downshift with demand steps": dict(
        duration=1.5,
        request=lambda t: 1 if t >= 0.05 else 0,
        gear=2,
        demand=lambda t: 150.0 if t < 0.5 else -80.0,
    ),
    "sleeve stuck": dict(duration=1.0, request=upshift, plant={"stuck_in_gear": True}),
    "cone never locks": dict(duration=1.5, request=upshift, plant={"never_lock": True}),
    "dead motor torque": dict(duration=1.0, request=upshift, plant={"dead_torque": True}),
    "current sensor stuck": dict(
        duration=0.6, request=upshift, sensor=lambda t, y: y._replace(motor_current=400.0)
    ),
    "wrong gear": dict(
        duration=1.0,
        request=upshift,
        sensor=lambda t, y: y._replace(engaged_gear=3) if y.engaged_gear == 2 else y,
    ),
    "gear lost": dict(
        duration=1.0,
        request=upshift,
        sensor=lambda t, y: y._replace(engaged_gear=0) if t > 0.55 else y,
    ),
    "automatic schedule": dict(
        duration=1.5,
        params={
            "auto_shift": True,
            "upshift_wheel_speeds": (30.0, 60.0, 85.0),
            "downshift_wheel_speeds": (20.0, 45.0, 65.0),
        },
    ),
    "no wheel filter": dict(
        duration=1.0, request=upshift, params={"wheel_filter_time_constant": 0.0}
    ),
}


@pytest.mark.parametrize("case", CLOSED_LOOPS)
def test_closed_loop_is_bit_for_bit_the_python_controller(reference, case):
    spec = CLOSED_LOOPS[case]
    twin = Twin(reference, ControllerParameters.from_mapping(spec.get("params", {})))
    plant = MiniDriveline(**spec.get("plant", {}))
    if "gear" in spec:
        plant = MiniDriveline(gear=spec["gear"], **spec.get("plant", {}))
    run(twin, plant, spec["duration"], H, spec.get("demand", 200.0),
        spec.get("request", lambda t: 0), spec.get("sensor", lambda t, y: y))  # fmt: skip
    twin.check()
    assert twin.steps == round(spec["duration"] / H)


def test_fault_reset_and_shift_from_neutral_bit_for_bit(reference):
    twin = Twin(reference)
    plant = MiniDriveline(never_lock=True)
    run(twin, plant, 1.2, H, 200.0, upshift)
    run(twin, plant, 0.3, H, 200.0, lambda t: 3, start=1.2)
    plant.never_lock = False
    twin.reset()
    run(twin, plant, 1.0, H, 200.0, lambda t: 2 if t >= 1.6 else 0, start=1.5)
    twin.check()
    assert any("from neutral" in e.reason for e in twin.ctl.events)


def test_varying_step_sizes_and_time_gaps_bit_for_bit(reference):
    twin = Twin(reference)
    plant = MiniDriveline()
    rng = random.Random(3)
    t = 0.0
    for _ in range(6000):
        h = rng.choice((1e-4, 1e-4, 1e-4, 5e-5, 1.2e-4))
        y = plant.outputs()
        u = twin.step(t, h, ControllerInputs(y.motor_speed, y.motor_current, y.wheel_speed,
                                             y.output_speed, y.engaged_gear, y.sleeve_position,
                                             200.0, 2 if t > 0.05 else 0))  # fmt: skip
        plant.step(h, u.motor_voltage, u.gear_select, u.sleeve_force)
        t += h * rng.choice((1, 1, 1, 2))
    twin.check()


def test_rejected_inputs_give_the_python_messages(reference):
    """Single faults: every check of the step, with the oracle's text."""
    twin = Twin(reference)
    run(twin, MiniDriveline(), 0.3, H, 200.0, upshift)
    t = 0.3
    bad_calls = [(math.nan, H, GOOD), (t, 0.0, GOOD), (t, -0.0, GOOD), (t, -H, GOOD),
                 (t, math.inf, GOOD), (t, math.nan, GOOD), (0.1, H, GOOD), (t - H / 2, H, GOOD),
                 ("0.3", H, GOOD), (t, None, GOOD), (t, H, GOOD[:7]), (t, H, None)]  # fmt: skip
    for field in ControllerInputs._fields:
        for bad in (math.nan, math.inf, -math.inf, 1.5, -2.0, 99, True, "1", None, 1e300):
            bad_calls.append((t, H, GOOD._replace(**{field: bad})))
    n_errors = 0
    for call in bad_calls:
        try:
            twin.step(*call)
        except (ControllerInputError, reference.ControllerInputError):
            n_errors += 1
    assert n_errors > 60
    run(twin, MiniDriveline(), 0.1, H, 200.0, upshift, start=t + H)
    twin.check()


# ----------------------------------------------------------------- recorded reference runs
REF_PYTHON = Path(os.environ.get("CAMT_REF_PYTHON", "/work/ref-python"))
_RECORD = r"""
import json, sys
import numpy as np
import controller
from controller import shift_controller as sc
import orchestration.slaves as slaves
from orchestration import runner
from orchestration.scenario import load

calls, made = [], []
step = sc.ShiftController.step
def recording_step(self, t, h, inputs):
    out = step(self, t, h, inputs)
    calls.append((t, h, *inputs, *out))
    return out
sc.ShiftController.step = recording_step
init = slaves.PythonController.__init__
def recording_init(self, parameters):
    init(self, parameters)
    made.append(self)
slaves.PythonController.__init__ = recording_init
result = runner.simulate(load(sys.argv[1]), "monolithic")
assert result.error is None, result.error
ctl = made[0]._ctl
np.save(sys.argv[2] + ".npy", np.array(calls, dtype=float))
with open(sys.argv[2] + ".json", "w") as f:
    json.dump({"params": ctl.params.as_dict(), "events": [list(e) for e in ctl.events],
               "module": controller.__file__}, f)
"""


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["upshift_1_2", "paper_fig5_td200"])
def test_replay_of_reference_runs_is_bit_for_bit(scenario, tmp_path):
    """The controller inputs of a monolithic run of the pure-Python worktree (plant and
    controller of REFERENCE_COMMIT), replayed open loop into the core: every output of every
    step and every event as the reference computed them."""
    if not (REF_PYTHON / "src" / "controller" / "shift_controller.py").exists():
        pytest.skip(f"no pure-Python worktree at {REF_PYTHON} (set CAMT_REF_PYTHON)")
    script = tmp_path / "record.py"
    script.write_text(_RECORD)
    env = {**os.environ, "PYTHONPATH": f"{REF_PYTHON / 'src'}{os.pathsep}{REF_PYTHON}"}
    subprocess.run(
        [sys.executable, str(script), str(REF_PYTHON / "scenarios" / f"{scenario}.yaml"),
         str(tmp_path / scenario)],
        check=True, cwd=REF_PYTHON, env=env, capture_output=True,
    )  # fmt: skip
    calls = np.load(tmp_path / f"{scenario}.npy")
    meta = json.loads((tmp_path / f"{scenario}.json").read_text())
    assert meta["module"].startswith(str(REF_PYTHON))
    params = {k: tuple(v) if isinstance(v, list) else v for k, v in meta["params"].items()}
    ctl = ShiftController(ControllerParameters(**{**ORACLE_POLICIES, **params}))
    n_in = len(INPUT_PORTS)
    inputs = calls[:, 2 : 2 + n_in]
    expected = calls[:, 2 + n_in :]
    got = np.empty_like(expected)
    for k in range(len(calls)):
        got[k] = ctl.step_array(calls[k, 0], calls[k, 1], inputs[k])
    scale = np.maximum(np.max(np.abs(expected), axis=0), 1e-300)
    deviation = np.max(np.abs(got - expected), axis=0) / scale
    names = [p.name for p in OUTPUT_PORTS]
    assert np.all(deviation <= 1e-12), dict(zip(names, deviation, strict=True))
    assert np.array_equal(got, expected)  # in fact bit for bit
    assert [list(e) for e in ctl.events] == meta["events"]


# ----------------------------------------------------------------- binding and layout
def test_binding_exposes_every_port_in_declaration_order():
    assert tuple(p.name for p in INPUT_PORTS) == _native.INPUT_NAMES
    assert tuple(p.name for p in OUTPUT_PORTS) == _native.OUTPUT_NAMES
    assert list(_native.INPUT_INDEX) == list(ControllerInputs._fields)
    for k, port in enumerate(INPUT_PORTS):
        assert _native.INPUT_INDEX[port.name] == k
    for k, port in enumerate(OUTPUT_PORTS):
        assert _native.OUTPUT_INDEX[port.name] == k
    ctl = ShiftController()
    assert ctl.input_array.shape == (len(INPUT_PORTS),)
    assert ctl.output_array.shape == (len(OUTPUT_PORTS),)


def test_mirrored_structs_match_the_core():
    assert ctypes.sizeof(_native.State) == _native.state_sizeof()
    assert ctypes.sizeof(_native.Params) == _native.params_sizeof()
    for k, (name, *_) in enumerate(_native.State._fields_):
        assert getattr(_native.State, name).offset == _native.state_offset(k), name


def test_default_parameters_are_the_dataclass_defaults():
    p = ControllerParameters()
    fields = {f.name: getattr(p, f.name) for f in dataclasses.fields(p)}
    struct = _native.param_struct(p)
    for name, value in fields.items():
        if isinstance(value, tuple):
            assert getattr(struct, f"n_{name}") == len(value)
            assert tuple(getattr(struct, name)[: len(value)]) == value
        else:
            assert getattr(struct, name) == value
    assert _native.check(p) == ""


# ----------------------------------------------------------------- parameter checks
def _python_message(overrides) -> str:
    with pytest.raises(ControllerParameterError) as info:
        ControllerParameters(**{**ControllerParameters().as_dict(), **overrides})
    return str(info.value)


def _core_message(overrides) -> str:
    struct = _native.param_struct(ControllerParameters())
    for name, value in overrides.items():
        if isinstance(value, tuple):
            setattr(struct, f"n_{name}", len(value))
            getattr(struct, name)[: len(value)] = value
        else:
            setattr(struct, name, value)
    buffer = ctypes.create_string_buffer(_native.MESSAGE_SIZE)
    assert _native.check_params(ctypes.byref(struct), buffer) == _native.BAD_INPUT
    return buffer.value.decode()


def _bad_values():
    for f in dataclasses.fields(ControllerParameters):
        meta = f.metadata
        if isinstance(f.default, bool):  # auto_shift, disengage_damping: no range
            continue
        lo, hi = meta["minimum"], meta["maximum"]
        bad = [math.nan, math.inf, -math.inf, -1.0, lo - 1e-300 if meta["min_inclusive"] else lo]
        if math.isfinite(hi):
            bad.append(math.nextafter(hi, math.inf))
        for value in bad:
            if isinstance(f.default, tuple):
                yield f.name, (*f.default[:-1], value)
            else:
                yield f.name, value


@pytest.mark.parametrize(("name", "value"), list(_bad_values()))
def test_range_messages_are_the_dataclass_messages(name, value):
    assert _core_message({name: value}) == _python_message({name: value})


@pytest.mark.parametrize(
    "overrides",
    [
        {"gear_ratios": (3.0, 3.0, 1.0)},
        {"gear_ratios": (1.0, 2.0)},
        {"omega_s": 2000.0},
        {"omega_s": 3000.0, "omega_c": 1e-7},
        {"sleeve_neutral_position": 8.5e-3},
        {"auto_shift": True, "upshift_wheel_speeds": (40.0, 60.0)},
        {"auto_shift": True, "downshift_wheel_speeds": (30.0, 45.0, 65.0, 70.0)},
        {"auto_shift": True, "upshift_wheel_speeds": (40.0, 40.0, 85.0)},
        {"auto_shift": True, "downshift_wheel_speeds": (30.0, 25.0, 65.0)},
        {"auto_shift": True, "downshift_wheel_speeds": (30.0, 60.0, 65.0)},
        {"auto_shift": True, "gear_ratios": (3.0,), "upshift_wheel_speeds": (1.0,)},
    ],
)
def test_relation_messages_are_the_dataclass_messages(overrides):
    assert _core_message(overrides) == _python_message(overrides)


def test_core_only_parameter_limits():
    struct = _native.param_struct(ControllerParameters())
    struct.auto_shift = 2
    buffer = ctypes.create_string_buffer(_native.MESSAGE_SIZE)
    assert _native.check_params(ctypes.byref(struct), buffer) == _native.BAD_INPUT
    assert buffer.value.decode() == "controller parameter 'auto_shift' must be true or false, got 2"
    struct = _native.param_struct(ControllerParameters())
    struct.n_gear_ratios = 0
    assert _native.check_params(ctypes.byref(struct), buffer) == _native.BAD_INPUT
    assert "'gear_ratios' must be a non-empty sequence" in buffer.value.decode()
    with pytest.raises(ControllerParameterError, match="at most 8"):
        ShiftController(ControllerParameters(gear_ratios=tuple(range(10, 0, -1))))


# ----------------------------------------------------------------- number formatting
def _doubles():
    rng = random.Random(1)
    special = [5e-324, 2.2250738585072014e-308, 1.7976931348623157e308, 1e16, 9999999999999998.0,
               1e15, 123456789012345678.0, 1e-4, 9.999999999999999e-05, 1e-5, 0.1, 0.3,
               1 / 3, 2.5, 100.0, 1e22, 1.5e-7, 0.30000000000000004]  # fmt: skip
    values = special + [rng.uniform(0, 1) * 10.0 ** rng.randint(-30, 30) for _ in range(400)]
    values += [struct_double(rng.getrandbits(63)) for _ in range(400)]
    return [v for v in values if math.isfinite(v) and v > 0.0]


def struct_double(bits: int) -> float:
    return ctypes.c_double.from_buffer_copy(bits.to_bytes(8, sys.byteorder)).value


def test_numbers_in_messages_are_python_repr():
    ctl = ShiftController()
    for x in _doubles():
        if x == int(x):
            continue
        for value in (x, -x):
            with pytest.raises(ControllerInputError) as info:
                ctl.step(0.0, H, GOOD._replace(engaged_gear=value))
            assert str(info.value) == f"input 'engaged_gear' must be an integer, got {value!r}"
        with pytest.raises(ControllerInputError) as info:
            ctl.step(0.0, -x, GOOD)
        assert str(info.value) == f"step size h = {-x!r} s must be > 0"


def test_sample_rate_message_uses_python_g_formats():
    p = ControllerParameters()
    buffer = ctypes.create_string_buffer(_native.MESSAGE_SIZE)
    for h in (1.6e-4, 2e-4, 1e-3, 0.123456, 1e-2 / 3, 7.0, 1e5):
        assert _native.sample_rate_exceeded(ctypes.byref(_native.param_struct(p)), h, buffer)
        wch = p.omega_c * h
        expected = (
            f"controller stepped with h = {h!r} s: omega_c*h = {wch:.3g} exceeds "
            f"max_omega_c_h = {p.max_omega_c_h:g} (omega_c = {p.omega_c:g} rad/s); the "
            "discrete current loop with one sample of delay loses its damping and goes "
            f"unstable near omega_c*h = 1. Use h <= {p.max_omega_c_h / p.omega_c:.3g} s."
        )
        assert buffer.value.decode() == expected
    assert not _native.sample_rate_exceeded(ctypes.byref(_native.param_struct(p)), 1.5e-4 - 1e-9,
                                            buffer)  # fmt: skip


# ----------------------------------------------------------------- the array path
def _recorded_inputs(n=9000):
    ctl = ShiftController()
    trace = run(ctl, MiniDriveline(), n * H, H, 200.0, upshift)
    return [ControllerInputs(y.motor_speed, y.motor_current, y.wheel_speed, y.output_speed,
                             y.engaged_gear, y.sleeve_position, 200.0, upshift(t))
            for t, y in zip(trace.t, trace.plant, strict=True)]  # fmt: skip


def test_step_array_equals_step():
    seq = _recorded_inputs()
    a, b, c = ShiftController(), ShiftController(), ShiftController()
    for k, u in enumerate(seq):
        ua = a.step(k * H, H, u)
        ub = b.step_array(k * H, H, np.array(u, dtype=float))
        c.input_array[:] = u
        uc = c.step_array(k * H, H)
        assert ub is b.output_array
        assert _bits(ua) == _bits(ub) == _bits(uc)
    assert a.events == b.events == c.events
    assert a.get_state() == b.get_state() == c.get_state()


def test_step_array_checks_warns_and_refuses_like_step():
    ctl = ShiftController()
    ctl.step_array(0.0, H, np.array(GOOD, dtype=float))
    with pytest.raises(ControllerInputError, match="time must not go backwards"):
        ctl.step_array(0.0, H)
    with pytest.raises(ControllerInputError, match=r"'engaged_gear' must be an integer, got 1\.5"):
        ctl.step_array(H, H, [*GOOD[:4], 1.5, *GOOD[5:]])
    with pytest.raises(ControllerInputError, match="inputs must be 8 numbers"):
        ctl.step_array(H, H, [1.0, 2.0])
    with pytest.raises(ControllerInputError, match="input 't' must be a real number"):
        ctl.step_array("x", H, np.array(GOOD, dtype=float))
    before = ctl.get_state()
    with warnings.catch_warnings():
        warnings.simplefilter("error", SampleRateWarning)
        with pytest.raises(SampleRateWarning, match="omega_c\\*h = 2 exceeds"):
            ctl.step_array(H, 1e-3, np.array(GOOD, dtype=float))
    assert ctl.get_state() == before
    with pytest.warns(SampleRateWarning):
        ctl.step_array(H, 1e-3, np.array(GOOD, dtype=float))


# ----------------------------------------------------------------- state, rollback, init
def test_set_state_refuses_states_the_core_refuses():
    ctl = ShiftController()
    ctl.step(0.0, H, GOOD)
    state = ctl.get_state()
    for key, value, match in (("stage", 9, "stage code 9"), ("queued", 5, "'queued' = 5"),
                              ("started", 2, "'started' = 2"), ("stage", 1.5, "TypeError"),
                              ("outputs", [0.0], "1 outputs")):  # fmt: skip
        with pytest.raises(ControllerInputError, match=f"not a controller state: .*{match}"):
            ctl.set_state({**state, key: value})
    assert ctl.get_state() == state


def test_non_finite_command_is_refused_and_rolled_back():
    ctl = ShiftController(ControllerParameters(L=1.0, Ke=10.0))
    ctl.step(0.0, H, GOOD)
    before = ctl.get_state()
    huge = GOOD._replace(motor_speed=-1e308, motor_current=-1e308)  # inf - inf in the loop
    with pytest.raises(ControllerInputError, match="non-finite command or loop state"):
        ctl.step(H, H, huge)
    assert ctl.get_state() == before
    ctl.step(H, H, GOOD)


def test_initial_outputs_is_the_python_formula(reference):
    p = ControllerParameters()
    for u in (GOOD, GOOD._replace(motor_speed=700.0), GOOD._replace(motor_current=-2000.0),
              GOOD._replace(engaged_gear=0, gear_request=3)):  # fmt: skip
        expected = reference.initial_outputs(reference.ControllerParameters(), u)
        got = initial_outputs(p, u)
        assert _bits(got) == _bits(expected)
        assert [type(v) for v in got] == [type(v) for v in expected]
    with pytest.raises(ControllerInputError, match="'engaged_gear' = 7 is out of range"):
        initial_outputs(p, GOOD._replace(engaged_gear=7))


def test_loops_are_views_of_the_controller_state():
    ctl = ShiftController()
    ctl.step(0.0, H, GOOD)
    s = ctl.get_state()
    assert ctl._current.integral == s["current_loop"][0]
    assert ctl._speed.integral == s["speed_loop"][0]
    assert ctl._current.Kp == ctl.params.current_gains[0]
    assert ctl._speed.Ki == ctl.params.speed_gains[1]
