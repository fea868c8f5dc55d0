"""Hypothesis: random legal and illegal FMI call sequences against CamtPlant.fmu and
ShiftController.fmu through fmpy, each call checked against fmi_sequences_model.

Run by test_fmi_call_sequences.py in a child process (see there why, and for the rules);
it can also be run on its own: `pytest tests/robustness/fmi_sequences_cases.py` builds the
FMUs itself unless CAMT_FMI_SEQ_FMU_DIR names a folder holding them.

Each example instantiates one FMU, in half of the examples initializes it (checked like
any call), and draws 5 to MAX_CALLS calls, one at a time from the state the model predicts
(LEGAL: mostly calls legal there with good arguments, plus a few that are often illegal;
one draw in 10 from ANY: any call with any arguments — wrong state, unknown or wrong-type
value references, outputs and fixed parameters, bad h and t, bad setupExperiment
arguments, foreign and corrupt FMU states). After every call that can change a value the
driver reads back every variable, so each check below runs on every such call:

* the status is the predicted one (OK or Warning for a legal call, Discard for a rejected
  step, Error for a refused call or a failed initialization), never Fatal, no crash;
* a legal call with fmi2OK logs no message of status Warning or worse; any other call logs
  a message naming the fmi2 function with the status it returns, and none of another status
  (a refused call's message also names the state it was refused in);
* values: inputs and parameters read back as set, a refused set changed nothing, outputs
  are finite and within their declared range, unchanged between steps, and equal bit for
  bit whenever the same lineage (experiment, parameters, inputs, steps) is replayed — after
  fmi2SetFMUstate, after fmi2Reset, or from a deserialized state;
* fmi2GetRealStatus(fmi2LastSuccessfulTime) after a doStep in stepComplete is t + h
  (accepted) or, for a rejected step, where the last accepted step ended (the start time
  before any): "the end time of the last successfully completed communication step".

The numbers of sequences, calls and outcomes are written to CAMT_FMI_SEQ_STATS (JSON).
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import pytest
from fmi_sequences_driver import Instance, Session
from fmi_sequences_model import (
    ERROR,
    INITIALIZATION_MODE,
    INSTANTIATED,
    KINDS,
    OK,
    READABLE,
    STEP_COMPLETE,
    TERMINATED,
    WARNING,
    Core,
    Expect,
    InputContract,
    Model,
)
from hypothesis import given, note
from hypothesis import strategies as st

MAX_CALLS = 60
MAX_STATES = 4  # FMU states held at once by a sequence
MODELS = ("CamtPlant", "ShiftController")

# ---------------------------------------------------------------------- input contracts


def _finite(x) -> bool:
    return isinstance(x, float | int) and math.isfinite(x)


def _plant_accepts(v, x) -> bool:
    """README "Inputs": |V| <= V_dc (360 V, never changed here), gear_select 0..4,
    sleeve_force >= 0, road_grade in (-pi/2, pi/2), all finite."""
    if v.type == "Integer":
        return v.minimum <= x <= v.maximum
    if not _finite(x):
        return False
    if v.name == "motor_voltage":
        return abs(x) <= v.maximum
    if v.name == "sleeve_force":
        return x >= 0.0
    if v.name == "road_grade":
        return abs(x) < 0.5 * math.pi
    return True


def _controller_accepts(v, x) -> bool:
    """The controller's step: real measurements finite, engaged_gear 0..n_gears (4)."""
    if v.name == "engaged_gear":
        return 0 <= x <= 4
    if v.type == "Integer":
        return True
    return _finite(x)


def _controller_time_ok(step_size, t: float, h: float) -> bool:
    """ShiftController.fmu runs at one communication step size (it declares
    canHandleVariableCommunicationStepSize = false): after the first accepted step of a run,
    a doStep whose h differs from that step's by more than 1e-9 relative is rejected."""
    return step_size is None or abs(h - step_size) <= 1e-9 * step_size


def _controller_warns(values: dict, step_size, h: float) -> bool:
    """ShiftController.fmu's SampleRateWarning (its modelDescription: max_omega_c_h is the
    "largest ω_c·h stepped without a SampleRateWarning"): the step that sets the run's
    sample period h (the first accepted one) warns when omega_c·h > max_omega_c_h."""
    return step_size is None and values["omega_c"] * h > values["max_omega_c_h"]


CONTRACTS = {
    "CamtPlant": InputContract(_plant_accepts, init_reads_inputs=False),
    "ShiftController": InputContract(
        _controller_accepts,
        init_reads_inputs=True,
        time_ok=_controller_time_ok,
        warns=_controller_warns,
    ),
}

# values a legal call sets: inputs in their documented range, parameters at their start
# value except the plant's initial operating point in a box checked to initialize
VALID = {
    "CamtPlant": {
        "motor_voltage": st.floats(-360.0, 360.0),
        "gear_select": st.integers(0, 4),
        "sleeve_force": st.floats(0.0, 2000.0),
        "road_grade": st.floats(-0.3, 0.3),
        "initial_gear": st.integers(0, 4),
        "initial_vehicle_speed": st.floats(0.0, 15.0),
        "initial_motor_torque": st.floats(-150.0, 200.0),
        "initial_road_grade": st.floats(-0.1, 0.1),
    },
    "ShiftController": {
        "motor_speed": st.floats(0.0, 800.0),
        "motor_current": st.floats(-400.0, 400.0),
        "wheel_speed": st.floats(0.0, 60.0),
        "output_speed": st.floats(0.0, 60.0),
        "engaged_gear": st.integers(0, 4),
        "sleeve_position": st.floats(0.0, 9e-3),
        "torque_demand": st.floats(-250.0, 250.0),
        "gear_request": st.integers(0, 4),
    },
}
ANY_VALUE = {
    "Real": st.one_of(
        st.floats(), st.sampled_from([math.nan, math.inf, -math.inf, -1.0, 1e3, 1e308])
    ),
    "Integer": st.one_of(
        st.integers(-(2**31), 2**31 - 1), st.sampled_from([-1, 5, 7, 2**31 - 1, -(2**31)])
    ),
    "Boolean": st.integers(0, 1),
    "String": st.text(st.characters(exclude_categories=("Cs",), exclude_characters="\x00"),
                      max_size=8),
}  # fmt: skip
INVALID = {
    "Real": st.sampled_from([math.nan, math.inf, -math.inf, -1.0, 1e3, -1e3, 2.0, -2.0]),
    "Integer": st.sampled_from([-1, 5, 7, 2**31 - 1, -(2**31)]),
}
# mostly a few communication steps (the plant discretizes each new h once, ~1 ms), and now
# and then any h in a range (a master varying h)
GOOD_STEPS = st.sampled_from([1e-4, 2e-4, 5e-4, 1e-3, 1e-4, 1e-3, None]).flatmap(
    lambda h: st.just(h) if h is not None else st.floats(1e-6, 2e-3)
)
BAD_STEPS = st.sampled_from([0.0, -1e-4, -1.0, math.nan, math.inf, -math.inf])

# ---------------------------------------------------------------------- sessions and stats

STATS: dict[str, Counter] = {m: Counter() for m in MODELS}
_SESSIONS: dict[str, Session] = {}
_DONORS: dict[str, tuple] = {}
_BUILT: list[Path] = []


def _fmu_dir() -> Path:
    named = os.environ.get("CAMT_FMI_SEQ_FMU_DIR")
    if named:
        return Path(named)
    if not _BUILT:
        from camt.orchestration.running.runner import build_fmus

        out = Path(tempfile.mkdtemp(prefix="camt-fmi-seq-"))
        build_fmus(out)
        _BUILT.append(out)
    return _BUILT[0]


def session(model: str) -> Session:
    if model not in _SESSIONS:
        _SESSIONS[model] = Session(_fmu_dir() / f"{model}.fmu")
    return _SESSIONS[model]


def foreign_state(model: str) -> tuple:
    """An FMU state of the *other* FMU (and its serialization), from an instance kept for the
    whole session: fmi2SetFMUstate must refuse it."""
    other = MODELS[1 - MODELS.index(model)]
    if other not in _DONORS:
        donor = session(other).open("donor")
        donor.call("setupExperiment", startTime=0.0)
        donor.call("enterInitializationMode")
        donor.call("exitInitializationMode")
        state = donor.call("getFMUstate").value
        blob = donor.call("serializeFMUstate", state).value
        _DONORS[other] = (donor, state, blob)
    return _DONORS[other]


@pytest.fixture(scope="module", autouse=True)
def _write_stats():
    yield
    path = os.environ.get("CAMT_FMI_SEQ_STATS")
    if path:
        Path(path).write_text(json.dumps({m: dict(c) for m, c in STATS.items()}, indent=1))


# ---------------------------------------------------------------------- one sequence


@dataclass
class Slot:
    handle: object
    saved: Core  # the model's state when the FMU state was saved


class Run:
    """One example: an instance, its model, the FMU states and serialized blobs it holds."""

    def __init__(self, model: str) -> None:
        self.name = model
        self.session = session(model)
        self.info = self.session.info
        self.model = Model(self.info, CONTRACTS[model])
        self.inst: Instance = self.session.open(f"{model}-seq")
        self.slots: list[Slot] = []
        self.blobs: list[tuple[bytes, Core | None]] = []
        self.stats = STATS[model]
        self.kinds = [k for k in KINDS if any(v.type == k for v in self.info.variables)]

    # -------------------------------------------------------------- checks
    def check(self, fmi_name: str, expect: Expect, result) -> None:
        self.stats[f"outcome {expect.kind}"] += 1
        self.stats["calls checked"] += 1
        what = f"{fmi_name}: {expect.kind} expected ({expect.why or 'legal'}), got"
        assert result.status != "Fatal", f"{what} Fatal; log: {result.logs}"
        assert result.status == expect.status, f"{what} status {result.status}; {result.logs}"
        if expect.status == WARNING:
            self.stats["outcome ok with Warning"] += 1
        level = expect.log_status
        if level is None:
            assert not result.problems, f"{what} messages: {result.problems}"
            return
        logged = result.messages(level)
        other = [(s, m) for s, m in result.problems if s != level]
        assert not other, f"{what} messages of another status than {level}: {other}"
        assert any(fmi_name in m for m in logged), (
            f"{what} no message of status {level} naming it: {result.logs}"
        )
        if expect.kind == "refused":
            needle = f"refused in state {expect.state_before}"
            assert any(needle in m for m in logged), f"{what} not '{needle}': {logged}"

    def read_back(self) -> None:
        """Every variable of every type, where a get is legal: values and outputs checked."""
        if self.model.core.state not in READABLE:
            return
        read: dict[int, object] = {}
        for kind in self.kinds:
            vrs = [v.vr for v in self.info.variables if v.type == kind]
            expected = self.model.expected_values(kind, vrs)
            expect = self.model.get(kind, vrs)
            result = self.inst.call(f"get{kind}", vrs)
            self.check(f"fmi2Get{kind}", expect, result)
            self._compare(kind, vrs, expected, result.value)
            read.update(zip(vrs, result.value, strict=True))
        outputs = {v.vr: read[v.vr] for v in self.model.outputs}
        problem = self.model.outputs_read(outputs)
        assert problem is None, problem

    def _compare(self, kind, vrs, expected, got) -> None:
        if got is None:  # a refused get: fmpy raises on fmi2Error and returns no values
            return
        for vr, want, have in zip(vrs, expected, got, strict=True):
            if want is None:
                continue
            if kind == "Real":
                same = (math.isnan(want) and math.isnan(have)) or want == have
            elif kind == "String":
                same = (have or b"") == (want.encode() if isinstance(want, str) else want)
            else:
                same = int(want) == int(have)
            v = self.info.var(vr)
            assert same, f"get{kind}: {v.name if v else vr} = {have!r}, expected {want!r}"

    # -------------------------------------------------------------- calls
    def setup(self, tolerance, start, stop) -> None:
        expect = self.model.setup_experiment(tolerance, start, stop)
        result = self.inst.call("setupExperiment", tolerance=tolerance, startTime=start,
                                stopTime=stop)  # fmt: skip
        self.check("fmi2SetupExperiment", expect, result)

    def enter(self) -> None:
        expect = self.model.enter_initialization_mode()
        self.check("fmi2EnterInitializationMode", expect, self.inst.call("enterInitializationMode"))

    def exit(self) -> None:
        expect = self.model.exit_initialization_mode()
        self.check("fmi2ExitInitializationMode", expect, self.inst.call("exitInitializationMode"))
        if expect.kind == "ok":
            self.read_back()

    def step(self, t, h) -> None:
        reached = self.model.core.time  # where the last accepted step ended
        expect = self.model.do_step(t, h)
        self.check("fmi2DoStep", expect, self.inst.call("doStep", t, h))
        if expect.state_before == STEP_COMPLETE:
            # §4.2.3: "the end time of the last successfully completed communication step"
            last = self.inst.last_successful_time()
            want = t + h if expect.kind == "ok" else reached
            assert last == want, (
                f"lastSuccessfulTime {last!r} after {expect.kind} doStep, want {want!r}"
            )
            self.stats["steps accepted" if expect.kind == "ok" else "steps rejected"] += 1
        if expect.kind == "ok":
            self.read_back()

    def terminate(self) -> None:
        expect = self.model.terminate()
        self.check("fmi2Terminate", expect, self.inst.call("terminate"))

    def reset(self) -> None:
        expect = self.model.reset()
        self.check("fmi2Reset", expect, self.inst.call("reset"))
        self.stats["resets"] += 1

    def get(self, kind, vrs) -> None:
        expected = self.model.expected_values(kind, vrs)
        expect = self.model.get(kind, vrs)
        result = self.inst.call(f"get{kind}", vrs)
        self.check(f"fmi2Get{kind}", expect, result)
        self._compare(kind, vrs, expected, result.value)

    def set(self, kind, vrs, values) -> None:
        expect = self.model.set(kind, vrs, values)
        self.check(f"fmi2Set{kind}", expect, self.inst.call(f"set{kind}", vrs, values))
        self.read_back()  # a refused set changed nothing, a set of inputs no output

    def save(self) -> None:
        if len(self.slots) >= MAX_STATES:
            self.free(0)
        saved = self.model.snapshot()
        result = self.inst.call("getFMUstate")
        self.check("fmi2GetFMUstate", Expect("ok", OK), result)
        self.slots.append(Slot(result.value, saved))
        self.stats["states saved"] += 1

    def restore(self, k: int) -> None:
        slot = self.slots[k]
        expect = self.model.restore(slot.saved)
        self.check("fmi2SetFMUstate", expect, self.inst.call("setFMUstate", slot.handle))
        if expect.kind == "ok":
            self.stats["states restored"] += 1
            self.read_back()

    def restore_foreign(self) -> None:
        _donor, state, _blob = foreign_state(self.name)
        expect = self.model.restore(None, "a state of the other FMU")
        self.check("fmi2SetFMUstate", expect, self.inst.call("setFMUstate", state))

    def free(self, k: int) -> None:
        slot = self.slots.pop(k)
        self.check(
            "fmi2FreeFMUstate", Expect("ok", OK), self.inst.call("freeFMUstate", slot.handle)
        )

    def serialize(self, k: int) -> None:
        slot = self.slots[k]
        result = self.inst.call("serializeFMUstate", slot.handle)
        self.check("fmi2SerializeFMUstate", Expect("ok", OK), result)
        self.blobs = [*self.blobs[-3:], (bytes(result.value), slot.saved)]

    def deserialize(self, blob: bytes, saved: Core | None, why: str = "") -> None:
        """`saved` None: a blob that is no serialized state of this FMU (refused here)."""
        if len(self.slots) >= MAX_STATES:
            self.free(0)
        expect = self.model.deserialize(saved is not None, why)
        result = self.inst.call("deSerializeFMUstate", blob)
        self.check("fmi2DeSerializeFMUstate", expect, result)
        if expect.kind == "ok":
            self.slots.append(Slot(result.value, saved))
            self.stats["states deserialized"] += 1

    def close(self) -> None:
        self.inst.close([s.handle for s in self.slots])


# ---------------------------------------------------------------------- drawing calls

#: per state, what a draw picks from (repeated: weights; the first shrinks best). Mostly
#: legal calls with good arguments, and a few calls that are often illegal there: "bad step",
#: "set input" (any value, often one the step refuses), "set other" (a variable of any
#: causality: outputs and fixed parameters are refused after initialization, outputs
#: always), "get other" (a variable read as another type). One draw in 10 picks from ANY.
LEGAL = {
    INSTANTIATED: ["progress"] * 5 + ["set", "save", "restore", "set other"],
    INITIALIZATION_MODE: ["progress"] * 4 + ["set", "set", "get", "save", "restore",
                                             "set input", "set other"],
    STEP_COMPLETE: ["step"] * 8 + ["set"] * 4 + ["get", "save", "restore", "serialize",
                                                  "deserialize", "terminate", "reset",
                                                  "bad step", "bad step", "set input",
                                                  "set input", "set other", "get other"],
    TERMINATED: ["reset", "get", "save", "restore", "set other"],
    ERROR: ["reset", "restore", "restore", "get", "save"],
}  # fmt: skip
ANY = ["setup", "enter", "exit", "step", "step", "step", "step", "terminate", "reset", "get",
       "set", "set input", "set input", "set input", "save", "restore", "free", "serialize",
       "deserialize", "garbage", "foreign", "foreign blob"]  # fmt: skip
GARBAGE = [b"", b"not json", b"[1, 2]", b'{"model": "CamtPlant"}', b"\xff\xfe", b"null"]


def _vrs(data, run: Run, legal: bool):
    """(kind, candidates): legal, the variables of one type; else any value references."""
    info = run.info
    if legal:
        kind = data.draw(st.sampled_from(run.kinds))
        return kind, [v for v in info.variables if v.type == kind]
    kind = data.draw(st.sampled_from(KINDS))
    n = len(info.variables)
    unknown = [n, n + 7, 1000, 2**31 - 1, 2**32 - 1]
    vrs = data.draw(
        st.lists(st.one_of(st.sampled_from([v.vr for v in info.variables]),
                           st.sampled_from(unknown)), max_size=4)
    )  # fmt: skip
    return kind, vrs


def _value(data, run: Run, kind: str, v, legal: bool):
    """A value to set: legal, a valid one (the start value where none is listed); else any
    value of the type, valid ones included."""
    valid = VALID[run.name].get(v.name) if v is not None and v.type == kind else None
    if v is not None and v.type == kind and v.causality == "parameter":
        # where a parameter can be set, only valid values: whether a parameter set
        # initializes is the component's business (its own tests), not the state machine's
        legal = legal or run.model.core.state in (INSTANTIATED, INITIALIZATION_MODE)
    if legal:
        return data.draw(valid) if valid is not None else v.start
    return data.draw(st.one_of(valid, ANY_VALUE[kind]) if valid is not None else ANY_VALUE[kind])


def draw_and_run(data, run: Run) -> None:
    m = run.model
    state = m.core.state
    legal = data.draw(st.integers(0, 9), label="from LEGAL if > 0") > 0
    what = data.draw(st.sampled_from(LEGAL[state] if legal else ANY))
    if what == "bad step":
        what, legal = "step", False
    if what == "progress":
        what = {INSTANTIATED: "enter" if m.core.setup else "setup",
                INITIALIZATION_MODE: "exit"}[state]  # fmt: skip
    if what in ("restore", "serialize") and not run.slots:
        what = "save"
    note(f"{state}: {what}{'' if legal else ' (any)'}")
    run.stats[f"drawn {what} in {state}"] += 1
    if what == "setup":
        if legal:
            start = data.draw(st.sampled_from([0.0, 1.5, 1000.0]))
            stop = data.draw(st.sampled_from([None, start + 0.01, start + 1.0]))
            tolerance = data.draw(st.sampled_from([None, 1e-6]))
        else:
            start = data.draw(st.sampled_from([0.0, math.nan, math.inf, -5.0]))
            stop = data.draw(st.sampled_from([None, 1.0, -1.0, 0.0, math.nan, math.inf]))
            tolerance = data.draw(st.sampled_from([None, 1e-6, 0.0, -1.0, math.nan]))
        note(f"  setupExperiment(tolerance={tolerance}, start={start}, stop={stop})")
        run.setup(tolerance, start, stop)
    elif what == "enter":
        run.enter()
    elif what == "exit":
        run.exit()
    elif what == "step":
        now = m.core.time if m.core.time is not None else 0.0
        if legal:
            t, h = now, data.draw(GOOD_STEPS)
            if m.core.stop is not None and m.core.stop - now < h:
                # up to the stop time exactly, or past it
                h = data.draw(st.sampled_from([m.core.stop - now, m.core.stop - now + 1.0]))
        else:
            t = data.draw(st.sampled_from([now, now, now + 1e-3, now - 1e-3, now + 1.0,
                                           math.nan, math.inf]))  # fmt: skip
            h = data.draw(st.one_of(GOOD_STEPS, BAD_STEPS))
        note(f"  doStep({t!r}, {h!r})")
        run.step(t, h)
    elif what == "terminate":
        run.terminate()
    elif what == "reset":
        run.reset()
    elif what in ("get", "set"):
        kind, vrs = _vrs(data, run, legal)
        if what == "get":
            if legal:
                vrs = [v.vr for v in data.draw(st.lists(st.sampled_from(vrs), max_size=5))]
            note(f"  get{kind}({vrs})")
            run.get(kind, vrs)
            return
        if legal:  # settable variables of the state, valid values
            ok = [v for v in vrs if v.settable_in(state)]
            chosen = data.draw(st.lists(st.sampled_from(ok), max_size=4)) if ok else []
            vrs = [v.vr for v in chosen]
            values = [_value(data, run, kind, v, True) for v in chosen]
        else:
            values = [_value(data, run, kind, run.info.var(vr), False) for vr in vrs]
        note(f"  set{kind}({vrs}, {values})")
        run.set(kind, vrs, values)
    elif what == "set input":  # any value, often an invalid one: the next step rejects it
        v = data.draw(st.sampled_from(run.model.inputs))
        value = data.draw(st.one_of(ANY_VALUE[v.type], INVALID[v.type]))
        note(f"  set{v.type}([{v.vr}] ({v.name}), [{value!r}])")
        run.set(v.type, [v.vr], [value])
    elif what == "set other":  # 1 to 3 variables of one type, any causality, valid values
        kind = data.draw(st.sampled_from(run.kinds))
        chosen = data.draw(
            st.lists(
                st.sampled_from([v for v in run.info.variables if v.type == kind]),
                min_size=1,
                max_size=3,
            )
        )
        values = [_value(data, run, kind, v, True) if v.causality != "output" else v.start
                  for v in chosen]  # fmt: skip
        values = [data.draw(ANY_VALUE[kind]) if x is None else x for x in values]
        note(f"  set{kind}({[(v.vr, v.name, v.causality) for v in chosen]}, {values!r})")
        run.set(kind, [v.vr for v in chosen], values)
    elif what == "get other":
        v = data.draw(st.sampled_from(run.info.variables))
        kind = data.draw(st.sampled_from([k for k in KINDS if k != v.type]))
        note(f"  get{kind}([{v.vr}] ({v.name}, a {v.type}))")
        run.get(kind, [v.vr])
    elif what == "save":
        run.save()
    elif what == "restore":
        run.restore(data.draw(st.integers(0, len(run.slots) - 1)))
    elif what == "free":
        if run.slots:
            run.free(data.draw(st.integers(0, len(run.slots) - 1)))
    elif what == "serialize":
        run.serialize(data.draw(st.integers(0, len(run.slots) - 1)))
    elif what == "deserialize":
        if run.blobs:
            blob, saved = run.blobs[data.draw(st.integers(0, len(run.blobs) - 1))]
            run.deserialize(blob, saved)
    elif what == "garbage":
        run.deserialize(data.draw(st.sampled_from(GARBAGE)), None, "not a readable state")
    elif what == "foreign":
        run.restore_foreign()
    elif what == "foreign blob":
        run.deserialize(foreign_state(run.name)[2], None, "a state of the other FMU")


def initialize(data, run: Run) -> None:
    """The usual start (setupExperiment, parameters, enter/exit initialization), checked
    call by call like the rest: half of the sequences begin in stepComplete."""
    run.setup(None, 0.0, data.draw(st.sampled_from([None, 0.05, 10.0])))
    run.enter()
    kind = data.draw(st.sampled_from(run.kinds))
    chosen = data.draw(
        st.lists(
            st.sampled_from(
                [
                    v
                    for v in run.info.variables
                    if v.type == kind and v.settable_in(INITIALIZATION_MODE)
                ]
            ),
            max_size=3,
        )
    )
    # now and then an input value its step would refuse (parameters stay valid: whether a
    # set of parameters initializes is the component's business, not the FMI state machine's)
    bad = data.draw(st.integers(0, 9), label="an invalid input if 0") == 0
    values = [_value(data, run, kind, v, not (bad and v.causality == "input")) for v in chosen]
    run.set(kind, [v.vr for v in chosen], values)
    run.exit()


def run_sequence(data, model: str) -> None:
    run = Run(model)
    STATS[model]["sequences"] += 1
    try:
        if data.draw(st.booleans(), label="start initialized"):
            initialize(data, run)
        for _ in range(data.draw(st.integers(5, MAX_CALLS), label="calls")):
            draw_and_run(data, run)
    finally:
        run.close()
        STATS[model]["FMI calls"] = run.session.calls


@given(st.data())
def test_camt_plant_call_sequences(data):
    run_sequence(data, "CamtPlant")


@given(st.data())
def test_shift_controller_call_sequences(data):
    run_sequence(data, "ShiftController")
