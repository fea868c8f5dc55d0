"""The reference model of the call-sequence tests: what an FMI 2.0 co-simulation slave must
do with each call, from the standard and the modelDescription alone.

It is written independently of fmus/slave_support.py (which enforces the same rules inside
the FMUs), so that a test compares two readings of FMI 2.0.4 §4.2.4 rather than an
implementation with itself. Per call it predicts

* ``ok``: a legal call — status OK, no Error message, the values below;
* ``refused``: an illegal call — no effect, an Error message naming the fmi2 function and the
  state, the instance in the error state. pythonfmu 0.7.0 gives a Python slave no way to
  return fmi2Error (see the test module), so the status is OK, and Discard for fmi2DoStep;
* ``rejected``: a doStep in stepComplete whose arguments or inputs are bad — Discard, an Error
  message, nothing computed, the instance still in stepComplete (the project's documented
  retry contract: lastSuccessfulTime = t);
* ``failed``: fmi2ExitInitializationMode whose component cannot be built from the values set
  (Error message, error state).

Values: a get returns what was last set (or the start value) for inputs and parameters; the
outputs change only in initializationMode (where they are calculated from the values set so
far, FMI 2.0 InitialUnknowns: a set there makes them unknown until read again),
exitInitializationMode, an accepted doStep, setFMUstate and reset (no direct feedthrough, as
declared), are finite, and depend only on the experiment, the
parameters, the inputs and the step sequence (`lineage`): a state restored and stepped again
with the same inputs must give the same outputs, bit for bit.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass, field

INSTANTIATED = "instantiated"
INITIALIZATION_MODE = "initializationMode"
STEP_COMPLETE = "stepComplete"
TERMINATED = "terminated"
ERROR = "error"
STATES = (INSTANTIATED, INITIALIZATION_MODE, STEP_COMPLETE, TERMINATED, ERROR)
READABLE = frozenset((INITIALIZATION_MODE, STEP_COMPLETE, TERMINATED, ERROR))
SETTABLE = frozenset((INSTANTIATED, INITIALIZATION_MODE, STEP_COMPLETE))
KINDS = ("Real", "Integer", "Boolean", "String")
#: the slack the FMUs allow on t for round-off in a running sum of h, relative to max(1, |t|)
#: (fmus/slave_support.py TIME_TOLERANCE; a test pins the two together)
TIME_TOLERANCE = 1e-9
#: what a refused get returns for a value reference it cannot read
FILL = {"Real": math.nan, "Integer": 0, "Boolean": 0, "String": b""}


@dataclass(frozen=True)
class Variable:
    name: str
    vr: int
    type: str
    causality: str
    variability: str
    initial: str | None
    start: object
    minimum: float | None
    maximum: float | None

    @property
    def settable_before_init(self) -> bool:
        """instantiated and initializationMode (fmpy's reading of the FMI 2.0 table)."""
        return self.variability != "constant" and (
            self.causality == "input" or self.initial in ("exact", "approx")
        )

    @property
    def settable_stepping(self) -> bool:
        """stepComplete: inputs and tunable parameters only."""
        return self.causality == "input" or (
            self.causality == "parameter" and self.variability == "tunable"
        )


def _typed(kind: str, text: str | None):
    if text is None:
        return None
    if kind == "Real":
        return float(text)
    if kind == "Integer":
        return int(text)
    if kind == "Boolean":
        return text in ("true", "1")
    return text


@dataclass(frozen=True)
class FmuInfo:
    model: str
    guid: str
    variables: tuple[Variable, ...]

    @classmethod
    def from_model_description(cls, md) -> FmuInfo:
        variables = tuple(
            Variable(v.name, v.valueReference, v.type, v.causality, v.variability, v.initial,
                     _typed(v.type, v.start), _typed(v.type, v.min), _typed(v.type, v.max))
            for v in md.modelVariables
        )  # fmt: skip
        return cls(md.coSimulation.modelIdentifier, md.guid, variables)

    def var(self, vr: int) -> Variable | None:
        return self._by_vr.get(vr)

    @property
    def _by_vr(self) -> dict[int, Variable]:
        cache = self.__dict__.get("_cache")
        if cache is None:
            cache = {v.vr: v for v in self.variables}
            object.__setattr__(self, "_cache", cache)
        return cache

    def of(self, causality: str) -> tuple[Variable, ...]:
        return tuple(v for v in self.variables if v.causality == causality)


@dataclass(frozen=True)
class InputContract:
    """Which input values a component accepts at a step (its documented input contract), and
    whether exitInitializationMode needs them (the controller computes its initial command
    from the inputs; the plant does not read them before its first step)."""

    accepts: Callable[[Variable, object], bool]
    init_reads_inputs: bool
    #: (last accepted (t, h) or None, t, h) → whether the component takes a step at that
    #: time (beyond the FMI rules that every step must continue from the last point)
    time_ok: Callable[[tuple | None, float, float], bool] = lambda last, t, h: True


@dataclass(frozen=True)
class Expect:
    kind: str  # "ok" | "refused" | "rejected" | "failed"
    status: str  # "OK" | "Discard"
    why: str = ""
    state_before: str = ""

    @property
    def logs_error(self) -> bool:
        return self.kind != "ok"


@dataclass
class Core:
    """The part of the model an FMU state saves and restores."""

    state: str = INSTANTIATED
    setup: bool = False
    start: float = 0.0
    stop: float | None = None
    time: float | None = None
    values: dict = field(default_factory=dict)  # inputs and parameters: vr → value
    outputs: dict | None = None  # vr → value of every output, when known
    lineage: tuple | None = None  # what the outputs are a function of
    last_step: tuple | None = None  # (t, h) of the last accepted doStep since initialization


def _key(value) -> str:
    return repr(value)


class Model:
    """The predicted state of one FMU instance; each method predicts one call and updates."""

    def __init__(self, fmu: FmuInfo, contract: InputContract) -> None:
        self.fmu = fmu
        self.contract = contract
        self.inputs = fmu.of("input")
        self.outputs = fmu.of("output")
        self.core = self._fresh()
        #: lineage key → outputs seen after it (determinism and save/restore round trips)
        self.seen: dict[tuple, tuple] = {}

    def _fresh(self) -> Core:
        values = {v.vr: v.start for v in self.fmu.variables if v.causality != "output"}
        return Core(values=values)

    # ------------------------------------------------------------------ predictions
    def _refuse(self, why: str, status: str = "OK") -> Expect:
        before = self.core.state
        self.core.state = ERROR
        return Expect("refused", status, why, before)

    def _ok(self) -> Expect:
        return Expect("ok", "OK", "", self.core.state)

    def setup_experiment(self, tolerance, start, stop) -> Expect:
        c = self.core
        if c.state != INSTANTIATED:
            return self._refuse("setupExperiment only in instantiated")
        if not math.isfinite(start):
            return self._refuse("startTime not finite")
        if stop is not None and not (math.isfinite(stop) and stop >= start):
            return self._refuse("stopTime not finite or before startTime")
        if tolerance is not None and not (math.isfinite(tolerance) and tolerance > 0):
            return self._refuse("tolerance not finite and > 0")
        expect = self._ok()
        c.setup, c.start, c.stop = True, start, stop
        return expect

    def enter_initialization_mode(self) -> Expect:
        c = self.core
        if c.state != INSTANTIATED:
            return self._refuse("enterInitializationMode only in instantiated")
        if not c.setup:
            return self._refuse("setupExperiment must come first")
        expect = self._ok()
        c.state, c.outputs, c.lineage = INITIALIZATION_MODE, None, None
        return expect

    def exit_initialization_mode(self) -> Expect:
        c = self.core
        if c.state != INITIALIZATION_MODE:
            return self._refuse("exitInitializationMode only in initializationMode")
        before = c.state
        if self.contract.init_reads_inputs and not self._inputs_accepted():
            c.state = ERROR
            return Expect("failed", "OK", "the initial outputs need valid inputs", before)
        c.state, c.time, c.outputs, c.last_step = STEP_COMPLETE, c.start, None, None
        c.lineage = (
            "init",
            _key(c.start),
            tuple(sorted((vr, _key(x)) for vr, x in c.values.items())),
        )
        return Expect("ok", "OK", "", before)

    def do_step(self, t: float, h: float) -> Expect:
        c = self.core
        if c.state != STEP_COMPLETE:
            return self._refuse("doStep only in stepComplete", status="Discard")
        before = c.state
        if not (math.isfinite(h) and h > 0):
            return Expect("rejected", "Discard", "h not finite and > 0", before)
        if not math.isfinite(t):
            return Expect("rejected", "Discard", "t not finite", before)
        if abs(t - c.time) > TIME_TOLERANCE * max(1.0, abs(c.time)):
            return Expect("rejected", "Discard", "t is not the last communication point", before)
        if c.stop is not None and t + h > c.stop + TIME_TOLERANCE * max(1.0, abs(c.stop)):
            return Expect("rejected", "Discard", "past the stop time", before)
        if not self._inputs_accepted():
            return Expect("rejected", "Discard", "an input value is not accepted", before)
        if not self.contract.time_ok(c.last_step, t, h):
            return Expect("rejected", "Discard", "the component refuses a step at t", before)
        step = (_key(t), _key(h), tuple(_key(c.values[v.vr]) for v in self.inputs))
        c.time, c.outputs, c.last_step = t + h, None, (t, h)
        c.lineage = None if c.lineage is None else (*c.lineage, step)
        return Expect("ok", "OK", "", before)

    def terminate(self) -> Expect:
        c = self.core
        if c.state != STEP_COMPLETE:
            return self._refuse("terminate only in stepComplete")
        expect = self._ok()
        c.state = TERMINATED
        return expect

    def get(self, kind: str, vrs) -> Expect:
        if self.core.state not in READABLE:
            return self._refuse("get only from initializationMode on")
        for vr in vrs:
            v = self.fmu.var(vr)
            if v is None or v.type != kind:
                return self._refuse(f"value reference {vr} is not a {kind}")
        return self._ok()

    def expected_values(self, kind: str, vrs) -> list:
        """What a get returns (None: not predicted, an output not read since it changed)."""
        out = []
        for vr in vrs:
            v = self.fmu.var(vr)
            if v is None or v.type != kind:
                out.append(FILL[kind])
            elif v.causality == "output":
                known = self.core.outputs
                out.append(None if known is None else known.get(vr))
            else:
                out.append(self.core.values[vr])
        return out

    def set(self, kind: str, vrs, values) -> Expect:
        c = self.core
        if c.state not in SETTABLE:
            return self._refuse(f"no set in {c.state}")
        for vr in vrs:
            v = self.fmu.var(vr)
            if v is None or v.type != kind:
                return self._refuse(f"value reference {vr} is not a {kind}")
            settable = v.settable_stepping if c.state == STEP_COMPLETE else v.settable_before_init
            if not settable:
                return self._refuse(f"{v.name} ({v.causality}, {v.variability}) not settable")
        expect = self._ok()
        c.values.update(zip(vrs, values, strict=True))
        if c.state == INITIALIZATION_MODE:  # the outputs follow the values set (InitialUnknowns)
            c.outputs, c.lineage = None, None
        return expect

    def reset(self) -> Expect:
        expect = self._ok()
        self.core = self._fresh()
        return expect

    def snapshot(self) -> Core:
        return copy.deepcopy(self.core)

    def restore(self, saved: Core | None, why: str = "") -> Expect:
        """setFMUstate: `saved` None for a state the FMU must refuse (foreign, corrupt)."""
        if saved is None:
            return self._refuse(why or "not a state of this FMU")
        expect = self._ok()
        self.core = copy.deepcopy(saved)
        return expect

    # ------------------------------------------------------------------ outputs
    def outputs_read(self, values: dict) -> str | None:
        """The outputs as read now; returns a problem, or None. The first read after a change
        fixes them; later reads, and a replay of the same lineage, must agree bit for bit."""
        c = self.core
        for v in self.outputs:
            x = values[v.vr]
            if v.type == "Real" and not math.isfinite(x):
                return f"output {v.name} = {x!r} is not finite"
            below = v.minimum is not None and x < v.minimum
            if below or (v.maximum is not None and x > v.maximum):
                return f"output {v.name} = {x!r} outside [{v.minimum}, {v.maximum}]"
        if c.outputs is not None:
            if _bits(c.outputs) != _bits(values):
                return f"outputs changed without a step: {c.outputs} -> {values}"
            return None
        c.outputs = dict(values)
        if c.lineage is not None:
            before = self.seen.setdefault(c.lineage, _bits(values))
            if before != _bits(values):
                return f"the same lineage gave other outputs: {before} vs {_bits(values)}"
        return None

    def _inputs_accepted(self) -> bool:
        values, accepts = self.core.values, self.contract.accepts
        return all(accepts(v, values[v.vr]) for v in self.inputs)


def _bits(values: dict) -> tuple:
    return tuple(sorted((vr, repr(x)) for vr, x in values.items()))
