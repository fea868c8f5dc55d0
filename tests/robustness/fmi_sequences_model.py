"""The reference model of the call-sequence tests: what an FMI 2.0 co-simulation slave must
do with each call, from the standard (FMI 2.0.4: §2.1.3 the statuses, §2.1.6 setup and
initialization, §4.2.2-4.2.3 fmi2DoStep and its status, §4.2.4 the co-simulation state
machine) and the modelDescription alone.

It is written independently of the FMUs' code (fmus/native/fmi2_functions.c enforces the
same rules inside the FMUs), so that a test compares two readings of the standard rather
than an implementation with itself. Per call it predicts

* ``ok``: a legal call — fmi2OK, or fmi2Warning for a step the component warns about (see
  below); no message of status Warning or worse but that warning; the values below;
* ``refused``: an illegal call — fmi2Error, no effect, a message of status Error naming the
  fmi2 function and the state, the instance in the error state;
* ``rejected``: a doStep in stepComplete whose arguments or inputs the component cannot take
  — fmi2Discard, a message of status Discard naming fmi2DoStep, nothing computed, the
  instance still in stepComplete (the project's documented retry contract);
* ``failed``: fmi2ExitInitializationMode whose component cannot be built from the values set
  — fmi2Error, a message of status Error naming it, the error state.

Every message is logged with the status the call returns.

The rules, and what in the standard each one rests on:

* Which call is legal in which state: the table of §4.2.4, for the states these FMUs can be
  in (fmi2DoStep never returns fmi2Pending: no stepInProgress, no stepCanceled; for
  stepFailed see the rejected steps below)::

    setupExperiment, enterInitializationMode   instantiated
    exitInitializationMode                     initializationMode
    doStep, terminate                          stepComplete
    get{Real,Integer,Boolean,String}           initializationMode, stepComplete,
                                               terminated, error
    set{Real,Integer,Boolean,String}           instantiated: inputs, initial exact/approx;
                                               initializationMode: inputs, initial exact;
                                               stepComplete: inputs, tunable parameters
                                               (Variable.settable_in)
    reset; get/set/free/serialize/deSerialize  every state (the states of fmi2FreeInstance)
    FMUstate

* An illegal call — a function outside its states, an unknown or wrong-type value
  reference, a variable not settable in the state — returns fmi2Error, and the instance is
  then in the error state. The standard does not say how an FMU must answer a call the
  state machine does not allow (it is the master's error); of the statuses of §2.1.3 only
  fmi2Error fits: fmi2Discard is defined for co-simulation only for fmi2Set*, fmi2DoStep
  and fmi2Get*Status (and says "could not do it", not "must not be called"), and OK or
  Warning would report a success. That choice (an error rather than undefined behaviour)
  is the model's and the FMUs'.
* The error state: §2.1.3, fmi2Error: "The simulation cannot be continued with this FMU
  instance. If one of the functions returns fmi2Error, it can be tried to restart the
  simulation from a formerly stored FMU state by calling fmi2SetFMUstate ... If not, the
  simulation cannot be continued and fmi2FreeInstance or fmi2Reset must be called
  afterwards." So in the error state only what the table of §4.2.4 lists for it is legal:
  get (the values can be inquired), reset, and the FMU-state functions (a state got there
  restores the error state); a set, doStep, terminate, setupExperiment or initialization
  call there is refused again (fmi2Error, still the error state).
* fmi2EnterInitializationMode without a prior fmi2SetupExperiment is refused: §2.1.6,
  fmi2SetupExperiment "must be called after fmi2Instantiate and before
  fmi2EnterInitializationMode is called". It may be repeated in instantiated (the table
  allows it there; the last call counts).
* fmi2SetupExperiment with a startTime that is not finite, a stopTime (when defined) not
  finite or before startTime, or a tolerance (when defined) not finite and > 0 describes no
  experiment: refused (fmi2Discard is not defined for the function).
* fmi2ExitInitializationMode that cannot build the component from the values set: fmi2Error
  (§2.1.3: "the FMU encountered an error"), the error state.
* fmi2DoStep in stepComplete with an h that is not finite and > 0, a t that is not the
  point the last accepted step reached (within TIME_TOLERANCE), a step past the stopTime
  given to setupExperiment, an input value the component's documented input contract
  rejects, or, for a component that declares canHandleVariableCommunicationStepSize =
  false, an h other than the run's: fmi2Discard, which §2.1.3 allows for fmi2DoStep, and
  fmi2GetRealStatus(fmi2LastSuccessfulTime) — "the end time of the last successfully
  completed communication step" (§4.2.3) — is where the last accepted step ended: nothing
  was computed. For a bad h or t (the master's error) fmi2Error would fit the standard as
  well; Discard with nothing computed is the FMUs' documented choice. After a Discard the
  table of §4.2.4 has the slave in stepFailed, where the master may inquire the status,
  terminate, reset or restore an FMU state; the FMUs document more (the retry contract):
  as nothing was computed the instance stays in stepComplete, and the master may also set
  inputs and call doStep again. A master that keeps to §4.2.4 sees no difference.
* fmi2Warning (§2.1.3: "things are not quite right, but the computation can continue") for
  an accepted step the component warns about, with the warning logged at status Warning:
  ShiftController.fmu's sample-rate warning, documented in its modelDescription
  (max_omega_c_h: "largest ω_c·h stepped without a SampleRateWarning"): the step that sets
  the run's sample period warns when omega_c·h > max_omega_c_h (InputContract.warns).
* fmi2DeSerializeFMUstate of bytes that are no serialized state of this FMU (another FMU's,
  or garbage) returns fmi2Error: the FMU cannot construct the state it is asked for, and
  that call is the earliest point to say so. fmi2SetFMUstate with an FMU state of another
  FMU returns fmi2Error. A state restored restores the FMI state it was saved in.

Values: a get returns what was last set (or the start value) for inputs and parameters; the
outputs change only in initializationMode (where they are calculated from the values set so
far, FMI 2.0 InitialUnknowns: a set there makes them unknown until read again),
exitInitializationMode, an accepted doStep, setFMUstate and reset (no direct feedthrough, as
declared), are finite, and depend only on the experiment, the parameters, the inputs and the
step sequence (`lineage`): a state restored and stepped again with the same inputs must give
the same outputs, bit for bit. A refused get returns no values (fmpy raises on fmi2Error),
so what it writes is not predicted.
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
#: (the FMUs' TIME_TOLERANCE; a test pins the two together)
TIME_TOLERANCE = 1e-9
#: the statuses a call returns (fmi2Status), and the status of the message it logs
OK, WARNING, DISCARD, ERROR_STATUS = "OK", "Warning", "Discard", "Error"
#: fmi2Status codes of the logger's status argument
LOG_STATUS = {OK: 0, WARNING: 1, DISCARD: 2, ERROR_STATUS: 3}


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

    def settable_in(self, state: str) -> bool:
        """Whether fmi2Set* may set the variable in `state` (the footnotes of the §4.2.4
        table): instantiated, variability not constant and initial exact or approx (fmpy
        reads an input's initial as exact); initializationMode, initial exact or an input;
        stepComplete, an input or a tunable parameter; no other state."""
        if self.variability == "constant":
            return False
        if state == INSTANTIATED:
            return self.causality == "input" or self.initial in ("exact", "approx")
        if state == INITIALIZATION_MODE:
            return self.causality == "input" or self.initial == "exact"
        if state == STEP_COMPLETE:
            return self.causality == "input" or (
                self.causality == "parameter" and self.variability == "tunable"
            )
        return False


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
    #: (the run's step size: h of the first accepted step since initialization, or None;
    #: t, h) → whether the component takes a step at that time (beyond the FMI rules that
    #: every step must continue from the last point)
    time_ok: Callable[[float | None, float, float], bool] = lambda step_size, t, h: True
    #: (the values of the inputs and parameters by name, the run's step size before this
    #: step, h) → whether the component warns about this (accepted) step: fmi2Warning
    warns: Callable[[dict, float | None, float], bool] = lambda values, step_size, h: False


@dataclass(frozen=True)
class Expect:
    kind: str  # "ok" | "refused" | "rejected" | "failed"
    status: str  # OK | WARNING (ok); DISCARD (rejected); ERROR_STATUS (refused, failed)
    why: str = ""
    state_before: str = ""

    @property
    def log_status(self) -> int | None:
        """The status of the message the call must log (naming its fmi2 function), or None
        for a call that logs nothing of status Warning or worse."""
        return None if self.status == OK else LOG_STATUS[self.status]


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
    step_size: float | None = None  # h of the first accepted doStep since initialization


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
    def _refuse(self, why: str) -> Expect:
        before = self.core.state
        self.core.state = ERROR
        return Expect("refused", ERROR_STATUS, why, before)

    def _ok(self, status: str = OK) -> Expect:
        return Expect("ok", status, "", self.core.state)

    def _reject(self, why: str) -> Expect:
        return Expect("rejected", DISCARD, why, self.core.state)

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
            return Expect("failed", ERROR_STATUS, "the initial outputs need valid inputs", before)
        c.state, c.time, c.outputs, c.step_size = STEP_COMPLETE, c.start, None, None
        c.lineage = (
            "init",
            _key(c.start),
            tuple(sorted((vr, _key(x)) for vr, x in c.values.items())),
        )
        return Expect("ok", OK, "", before)

    def do_step(self, t: float, h: float) -> Expect:
        c = self.core
        if c.state != STEP_COMPLETE:
            return self._refuse("doStep only in stepComplete")
        if not (math.isfinite(h) and h > 0):
            return self._reject("h not finite and > 0")
        if not math.isfinite(t):
            return self._reject("t not finite")
        if abs(t - c.time) > TIME_TOLERANCE * max(1.0, abs(c.time)):
            return self._reject("t is not the last communication point")
        if c.stop is not None and t + h > c.stop + TIME_TOLERANCE * max(1.0, abs(c.stop)):
            return self._reject("past the stop time")
        if not self._inputs_accepted():
            return self._reject("an input value is not accepted")
        if not self.contract.time_ok(c.step_size, t, h):
            return self._reject("the component refuses a step at t")
        named = {v.name: c.values[v.vr] for v in self.fmu.variables if v.vr in c.values}
        expect = self._ok(WARNING if self.contract.warns(named, c.step_size, h) else OK)
        step = (_key(t), _key(h), tuple(_key(c.values[v.vr]) for v in self.inputs))
        c.time, c.outputs = t + h, None
        c.step_size = h if c.step_size is None else c.step_size
        c.lineage = None if c.lineage is None else (*c.lineage, step)
        return expect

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
        """What a get returns (None: not predicted — an output not read since it changed, or
        a value reference the get is refused for)."""
        out = []
        for vr in vrs:
            v = self.fmu.var(vr)
            if v is None or v.type != kind:
                out.append(None)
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
            if not v.settable_in(c.state):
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
        """setFMUstate: `saved` None for a state the FMU must refuse (another FMU's)."""
        if saved is None:
            return self._refuse(why or "not a state of this FMU")
        expect = self._ok()
        self.core = copy.deepcopy(saved)
        return expect

    def deserialize(self, readable: bool, why: str = "") -> Expect:
        """deSerializeFMUstate: `readable` False for a blob that is no serialized state of
        this FMU (another FMU's, or bytes that are no state): refused there."""
        if not readable:
            return self._refuse(why or "not a serialized state of this FMU")
        return self._ok()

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
