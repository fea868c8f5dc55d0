"""The five-stage shift controller of a clutchless AMT (paper section 3, PHYSICS.md §3).

One stateful object, :class:`ShiftController`, stepped at the co-simulation communication
step h: ``step(t, h, inputs) -> outputs``. The outputs are computed from the measurements at
t and are applied by the plant over [t, t + h]. Each step

1. validates t, h and the inputs (a rejected step changes nothing),
2. filters the wheel speed, ω_f += α·(wheel_speed − ω_f), α = 1 − exp(−h/τ_f),
3. handles a shift request (an edge of ``gear_request``, or the automatic schedule),
4. evaluates the current stage's exit condition and timeout (at most one stage change),
5. computes the torque reference of the (new) stage, the synchronizer command and, through
   the current loop, the motor voltage.

Stages and exit conditions (s = (t − t0)/t_stage, t0 = stage entry time):

    stage              command                       exit when
    1 torque release   T_ref = T0·ψ(s)               s >= 1 and |KT·I| <= release tolerance
    2 disengage        T_ref = 0, sleeve -> neutral  engaged_gear = 0, sleeve <= neutral pos.
    3 speed sync       speed loop on                 s >= 1 and |ω1 − i_T·ω_f| < slip tolerance
                       ω1_ref = i_T ω_f + Δω0 ψ(s)
    4 engage           T_ref = 0, sleeve -> gear T   engaged_gear = T, sleeve >= engaged pos.
    5 reinstatement    T_ref = B·(1 − ψ(s))          s >= 1, then driving in gear T

T0 is the torque reference applied when the shift starts and B the driver's torque demand
(tracked live, so that the hand-over to driving is continuous). Torque references are
continuous at every stage border except 3 -> 4, where the speed loop's holding torque
(≈ c_m·ω1, ~1 N·m on the free motor in neutral, no path to the wheels) steps to the 0 of
the engage stage: PHYSICS.md's table prescribes T_ref = 0 while the cone synchronizes, and
any motor torque there would only load the cone.

Every stage has a timeout (parameters ``*_timeout*``) and stages 1, 3, 4, 5 also check the
engaged gear (a gear lost or a wrong gear engaged); either leads to the **fault** stage
(code −1): T_ref = 0, gear_select = 0 with the actuator force on (pull to neutral), reason in
:attr:`ShiftController.events`. The controller stays in fault until :meth:`reset`.

Shift requests (``gear_request`` input, integer): a *change* of its value to g >= 1 requests
gear g; 0 means no request (so holding a value is not a new request). Rules:

* a gear that does not exist (g < 0 or g > n_gears): rejected, logged;
* in fault: rejected, logged (call :meth:`reset` first);
* while driving, g = engaged gear: ignored, logged;
* while driving, a shift whose synchronous motor speed i_g·ω_f exceeds max_motor_speed:
  rejected, logged;
* during a shift: **queued**, one slot, the latest request wins (logged); it is evaluated by
  the rules above in the sample after the shift completes. A request for the gear the
  running shift already targets cancels a queued one;
* from neutral (driving with engaged_gear = 0, e.g. after a fault and reset) the shift
  starts at stage 3: there is no torque to release and no gear to pull out.

The automatic schedule (``auto_shift``, off by default) requests gears only while driving in
gear with nothing queued; an explicit request edge in the same sample takes precedence.
"""

from __future__ import annotations

import math
import numbers
import warnings
from collections.abc import Sequence
from typing import Any

from .errors import ControllerInputError, SampleRateWarning
from .loops import CurrentLoop, SpeedLoop
from .parameters import ControllerParameters
from .ports import INPUT_PORTS, ControllerOutputs
from .profiles import psi, psi_and_slope
from .schedule import scheduled_gear
from .stages import (
    DISENGAGE,
    DRIVING,
    ENGAGE,
    FAULT,
    REINSTATE,
    RELEASE,
    SPEED_SYNC,
    STAGE_NAMES,
    ControllerEvent,
)

_new_tuple = tuple.__new__
_INPUT_NAMES = tuple(p.name for p in INPUT_PORTS)
_REAL_INPUTS = tuple(p.name for p in INPUT_PORTS if p.type == "Real")
# Relative round-off allowed when checking that a step starts where the previous one ended.
_TIME_RTOL = 1e-9


class ShiftController:
    """Discrete-time shift controller; see the module docstring for stages and rules.

    ``ShiftController(params)`` with :class:`ControllerParameters` (defaults if omitted).
    Deterministic: the same sequence of (t, h, inputs) gives bit-identical outputs.
    """

    def __init__(self, params: ControllerParameters | None = None) -> None:
        p = params if params is not None else ControllerParameters()
        if not isinstance(p, ControllerParameters):
            raise TypeError(f"params must be ControllerParameters, got {type(p).__name__}")
        self.params = p
        #: event log: (time, from_stage, to_stage, reason) records, oldest first
        self.events: list[ControllerEvent] = []
        self._ratios = tuple(r * p.final_drive for r in p.gear_ratios)
        self._n_gears = len(self._ratios)
        self._T_max = p.max_torque
        self._KT = p.KT
        self._F_cmd = p.sleeve_force_command
        self._current = CurrentLoop(p)
        self._speed = SpeedLoop(p)
        self._h = math.nan  # sample period the h-dependent constants were computed for
        self._alpha = 1.0
        self._init_state()

    def _init_state(self) -> None:
        self._started = False
        self._t_min = -math.inf  # earliest t accepted by the next step
        self._t_last = math.nan
        self._stage = DRIVING
        self._t0 = 0.0  # entry time of the current stage [s]
        self._shift_t0 = 0.0  # start time of the current shift [s]
        self._w_f = 0.0  # filtered wheel speed ω_f [rad/s]
        self._T_prev = 0.0  # torque reference of the previous sample [N·m]
        self._T0 = 0.0  # torque at the start of the release [N·m]
        self._gear_from = 0
        self._target = 0
        self._i_T = 0.0  # total ratio of the target gear
        self._dw0 = 0.0  # Δω0 = ω1(t0) − i_T·ω_f(t0) [rad/s]
        self._queued = 0
        self._last_request = 0
        self._fault_reason = ""
        self.last_shift_duration = math.nan
        self._current.integral = 0.0
        self._current.saturation = 0
        self._speed.integral = 0.0
        self._speed.saturation = 0

    # ----------------------------------------------------------------- public state
    @property
    def stage(self) -> int:
        """Current stage code (see :mod:`controller.stages`)."""
        return self._stage

    @property
    def target_gear(self) -> int:
        """Target gear of the running (or last) shift, 0 before the first shift."""
        return self._target

    @property
    def queued_gear(self) -> int:
        """Gear of the queued request, 0 if none."""
        return self._queued

    @property
    def fault_reason(self) -> str:
        """Why the controller is in fault ("" if it is not)."""
        return self._fault_reason if self._stage == FAULT else ""

    @property
    def filtered_wheel_speed(self) -> float:
        """ω_f [rad/s] after the last step."""
        return self._w_f

    def reset(self) -> None:
        """Back to the state of a new controller (driving, loops re-initialized at the next
        step, no queued request, no time history); the only way out of the fault stage.
        The event log is kept and records the reset."""
        t = self._t_last
        stage = self._stage
        self._init_state()
        self.events.append(ControllerEvent(t, stage, DRIVING, "reset"))

    #: every attribute that changes while the controller runs (its complete state)
    _STATE_FIELDS = (
        "_started", "_t_min", "_t_last", "_stage", "_t0", "_shift_t0", "_w_f", "_T_prev",
        "_T0", "_gear_from", "_target", "_i_T", "_dw0", "_queued", "_last_request",
        "_fault_reason", "last_shift_duration", "_h", "_alpha",
    )  # fmt: skip

    def get_state(self) -> dict[str, Any]:
        """The complete internal state, JSON-serializable (non-finite floats as strings).

        Saved and restored with :meth:`set_state`, the controller continues bit for bit.
        """
        values = {name: _encode(getattr(self, name)) for name in self._STATE_FIELDS}
        values["current_loop"] = [self._current.integral, self._current.saturation]
        values["speed_loop"] = [self._speed.integral, self._speed.error, self._speed.saturation]
        values["n_events"] = len(self.events)
        return values

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state from :meth:`get_state`; events logged after it are dropped."""
        try:
            decoded = {name: _decode(state[name]) for name in self._STATE_FIELDS}
            ci, cs = state["current_loop"]
            si, se, ss = state["speed_loop"]
            n_events = int(state["n_events"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ControllerInputError(f"not a controller state: {exc!r}") from None
        for name, value in decoded.items():
            setattr(self, name, value)
        self._current.integral, self._current.saturation = float(ci), int(cs)
        self._speed.integral, self._speed.error, self._speed.saturation = (
            float(si),
            float(se),
            int(ss),
        )
        del self.events[n_events:]

    # ----------------------------------------------------------------- the step
    def step(self, t: float, h: float, inputs: Sequence[Any]) -> ControllerOutputs:
        """One sample: outputs for [t, t + h] from the measurements `inputs` at t.

        t [s] and h [s] > 0; t must not be earlier than the end of the previous step.
        `inputs` is a :class:`ControllerInputs` (or any 8-sequence in its field order); the
        Real ports take any finite real number, the Integer ports an integral value.
        Raises :class:`ControllerInputError` (state unchanged) on invalid t, h or inputs.
        """
        # ---- validation (fast path: one sum catches every NaN/inf among the reals) ----
        try:
            w1, i_m, ww, w3, eg, xs, Td, req = inputs
            total = t + h + w1 + i_m + ww + w3 + xs + Td
        except (TypeError, ValueError):
            total = math.nan
        if (
            total - total != 0.0
            or not h > 0.0
            or t < self._t_min
            or type(eg) is not int
            or type(req) is not int
            or eg < 0
            or eg > self._n_gears
        ):
            t, h, (w1, i_m, ww, w3, eg, xs, Td, req) = self._validate_slow(t, h, inputs)
        if h != self._h:
            self._set_sample_period(h)

        # ---- validated: the state changes from here on ----
        if not self._started:
            self._start(t, i_m, ww)
        wf = self._w_f + self._alpha * (ww - self._w_f)
        self._w_f = wf
        if req != self._last_request:
            self._last_request = req
            if req != 0:
                self._request(t, req, eg)

        stage = self._stage
        if stage == DRIVING:
            if self._queued or self.params.auto_shift:
                stage = self._drive_requests(t, eg, wf, w1)
        elif stage != FAULT:
            stage = self._advance(t, eg, xs, w1, i_m, wf)

        # ---- references and commands of the stage ----
        wref = w1
        if stage == DRIVING:
            tq = Td if eg else 0.0  # in neutral a torque demand would only race the motor
            gsel = eg
            F = 0.0
        elif stage == SPEED_SYNC:
            t_spd = self.params.t_speed
            p, dp = psi_and_slope((t - self._t0) / t_spd)
            dw0 = self._dw0
            wref = self._i_T * wf + dw0 * p
            tq = self._speed.torque(wref, dw0 * dp / t_spd, w1)
            gsel = 0
            F = self._F_cmd
        elif stage == RELEASE:
            tq = self._T0 * psi((t - self._t0) / self.params.t_release)
            gsel = self._gear_from
            F = 0.0
        elif stage == REINSTATE:
            tq = Td * (1.0 - psi((t - self._t0) / self.params.t_reinstate))
            gsel = self._target
            F = self._F_cmd
        elif stage == ENGAGE:
            tq = 0.0
            gsel = self._target
            F = self._F_cmd
        else:  # DISENGAGE and FAULT: no torque, pull the sleeve to neutral
            tq = 0.0
            gsel = 0
            F = self._F_cmd

        limit = self._T_max
        if tq > limit:
            tq = limit
        elif tq < -limit:
            tq = -limit
        current = self._current
        V = current.voltage(tq, i_m, w1, h)
        if stage == SPEED_SYNC:
            self._speed.integrate(h, current.saturation)

        self._T_prev = tq
        self._t_last = t
        self._t_min = t + h - _TIME_RTOL * (abs(t) + h)
        return _new_tuple(ControllerOutputs, (V, gsel, F, stage, tq, wref))

    # ----------------------------------------------------------------- validation
    def _validate_slow(self, t: Any, h: Any, inputs: Any) -> tuple[float, float, tuple]:
        """Name the first invalid value and raise, or return the normalized values."""
        try:
            values = tuple(inputs)
        except TypeError:
            values = None
        if values is None or len(values) != len(_INPUT_NAMES):
            raise ControllerInputError(
                f"inputs must be a ControllerInputs (or a sequence of {len(_INPUT_NAMES)} values: "
                f"{', '.join(_INPUT_NAMES)}), got {inputs!r}"
            )
        named = dict(zip(_INPUT_NAMES, values, strict=True))
        t = _real("t", t, "s")
        h = _real("h", h, "s")
        if not h > 0.0:
            raise ControllerInputError(f"step size h = {h!r} s must be > 0")
        if t < self._t_min:
            t_end = self._t_last + self._h
            raise ControllerInputError(
                f"t = {t!r} s is before the end of the previous step (t = {self._t_last!r} s "
                f"+ h = {self._h!r} s = {t_end!r} s): time must not go backwards"
            )
        units = {port.name: port.unit for port in INPUT_PORTS}
        for name in _REAL_INPUTS:
            named[name] = _real(name, named[name], units[name])
        eg = _integer("engaged_gear", named["engaged_gear"])
        if not 0 <= eg <= self._n_gears:
            raise ControllerInputError(
                f"input 'engaged_gear' = {eg!r} is out of range: allowed 0 (none) .. "
                f"{self._n_gears}"
            )
        named["engaged_gear"] = eg
        named["gear_request"] = _integer("gear_request", named["gear_request"])
        return t, h, tuple(named[name] for name in _INPUT_NAMES)

    def _set_sample_period(self, h: float) -> None:
        """Recompute the h-dependent constants; warn if ω_c·h exceeds max_omega_c_h."""
        p = self.params
        wch = p.omega_c * h
        if wch > p.max_omega_c_h:
            warnings.warn(
                SampleRateWarning(
                    f"controller stepped with h = {h!r} s: omega_c*h = {wch:.3g} exceeds "
                    f"max_omega_c_h = {p.max_omega_c_h:g} (omega_c = {p.omega_c:g} rad/s); the "
                    "discrete current loop with one sample of delay loses its damping and goes "
                    f"unstable near omega_c*h = 1. Use h <= {p.max_omega_c_h / p.omega_c:.3g} s."
                ),
                stacklevel=3,
            )
        tau = p.wheel_filter_time_constant
        self._alpha = 1.0 - math.exp(-h / tau) if tau > 0.0 else 1.0
        self._h = h

    # ----------------------------------------------------------------- stage machine
    def _start(self, t: float, current: float, wheel_speed: float) -> None:
        """First sample: no startup transient from a consistent initial state."""
        self._started = True
        self._w_f = wheel_speed
        self._current.start(current)
        self._T_prev = self._KT * current
        self._t0 = t

    def _enter(self, t: float, stage: int, reason: str) -> int:
        self.events.append(ControllerEvent(t, self._stage, stage, reason))
        self._stage = stage
        self._t0 = t
        return stage

    def _fault(self, t: float, reason: str) -> int:
        self._queued = 0
        self._fault_reason = f"{STAGE_NAMES[self._stage]}: {reason}"
        return self._enter(t, FAULT, self._fault_reason)

    def _log(self, t: float, reason: str) -> None:
        self.events.append(ControllerEvent(t, self._stage, self._stage, reason))

    def _request(self, t: float, gear: int, engaged: int) -> None:
        """Apply the request rules (module docstring) to a new gear_request value."""
        n = self._n_gears
        if not 1 <= gear <= n:
            self._log(t, f"request for gear {gear} rejected: no such gear (1..{n})")
        elif self._stage == FAULT:
            self._log(t, f"request for gear {gear} rejected: in fault, reset() first")
        elif self._stage == DRIVING:
            if gear == engaged:
                self._log(t, f"request for gear {gear} ignored: already engaged")
            else:
                self._queued = gear  # started by _drive_requests in this same sample
        elif gear == self._target:
            cancelled = (
                f"; queued request for gear {self._queued} cancelled" if self._queued else ""
            )
            self._queued = 0
            self._log(t, f"request for gear {gear}: the running shift targets it{cancelled}")
        else:
            replaced = f" (replaces gear {self._queued})" if self._queued else ""
            self._queued = gear
            self._log(
                t,
                f"request for gear {gear} queued{replaced} until the shift to gear "
                f"{self._target} completes",
            )

    def _drive_requests(self, t: float, engaged: int, wf: float, w1: float) -> int:
        """While driving: start the queued shift, or ask the automatic schedule."""
        p = self.params
        gear = self._queued
        self._queued = 0
        if not gear:
            gear = scheduled_gear(engaged, wf, p.upshift_wheel_speeds, p.downshift_wheel_speeds)
            if not gear or self._ratios[gear - 1] * wf > p.max_motor_speed:
                return DRIVING
            self._log(t, f"automatic schedule requests gear {gear} at wheel speed {wf:.4g} rad/s")
        if gear == engaged:
            self._log(t, f"request for gear {gear} ignored: already engaged")
            return DRIVING
        i_T = self._ratios[gear - 1]
        if i_T * wf > p.max_motor_speed:
            self._log(
                t,
                f"request for gear {gear} rejected: synchronous motor speed {i_T * wf:.4g} rad/s "
                f"exceeds max_motor_speed = {p.max_motor_speed:g} rad/s",
            )
            return DRIVING
        self._gear_from = engaged
        self._target = gear
        self._i_T = i_T
        self._shift_t0 = t
        if engaged == 0:
            return self._enter_speed_sync(t, w1, wf, f"shift 0->{gear} from neutral")
        self._T0 = self._T_prev
        return self._enter(t, RELEASE, f"shift {engaged}->{gear} started")

    def _enter_speed_sync(self, t: float, w1: float, wf: float, reason: str) -> int:
        # Δω0 makes the reference start at the measured motor speed (eq 18 corrected);
        # ψ'(0) = 0, so the first reference rate is 0 and the loop starts bumplessly.
        self._dw0 = w1 - self._i_T * wf
        self._speed.start(self._T_prev, self._i_T * wf + self._dw0, 0.0, w1)
        return self._enter(t, SPEED_SYNC, reason)

    def _advance(self, t: float, eg: int, xs: float, w1: float, i_m: float, wf: float) -> int:
        """Exit condition, gear check and timeout of the current shift stage."""
        p = self.params
        stage = self._stage
        elapsed = t - self._t0
        if stage == RELEASE:
            if eg != self._gear_from:
                return self._fault(t, f"gear {self._gear_from} lost (engaged_gear = {eg})")
            if elapsed / p.t_release >= 1.0 and abs(self._KT * i_m) <= p.release_torque_tolerance:
                return self._enter(t, DISENGAGE, "torque released")
            if elapsed > p.t_release + p.release_timeout_margin:
                return self._fault(
                    t,
                    f"timeout after {elapsed:.4g} s: motor torque KT*I = {self._KT * i_m:.4g} N.m "
                    f"did not fall below {p.release_torque_tolerance:g} N.m",
                )
        elif stage == DISENGAGE:
            if eg == 0 and xs <= p.sleeve_neutral_position:
                return self._enter_speed_sync(t, w1, wf, "sleeve in neutral")
            if elapsed > p.disengage_timeout:
                return self._fault(
                    t,
                    f"timeout after {elapsed:.4g} s: sleeve did not reach neutral "
                    f"(engaged_gear = {eg}, sleeve_position = {xs:.4g} m)",
                )
        elif stage == SPEED_SYNC:
            slip = w1 - self._i_T * wf
            if eg != 0:
                return self._fault(t, f"gear {eg} engaged during speed sync")
            if elapsed / p.t_speed >= 1.0 and abs(slip) < p.sync_slip_tolerance:
                return self._enter(t, ENGAGE, f"speeds synchronized (slip {slip:.3g} rad/s)")
            if elapsed > p.t_speed + p.speed_sync_timeout_margin:
                return self._fault(
                    t,
                    f"timeout after {elapsed:.4g} s: slip {slip:.4g} rad/s not within "
                    f"{p.sync_slip_tolerance:g} rad/s",
                )
        elif stage == ENGAGE:
            target = self._target
            if eg == target and xs >= p.sleeve_engaged_position:
                return self._enter(t, REINSTATE, f"gear {target} engaged")
            if eg not in (0, target):
                return self._fault(t, f"wrong gear {eg} engaged (target {target})")
            if elapsed > p.engage_timeout:
                return self._fault(
                    t,
                    f"timeout after {elapsed:.4g} s: gear {target} not engaged "
                    f"(engaged_gear = {eg}, sleeve_position = {xs:.4g} m)",
                )
        elif stage == REINSTATE:
            if eg != self._target:
                return self._fault(t, f"gear {self._target} lost (engaged_gear = {eg})")
            if elapsed / p.t_reinstate >= 1.0:
                self.last_shift_duration = t - self._shift_t0
                return self._enter(
                    t,
                    DRIVING,
                    f"shift {self._gear_from}->{self._target} complete in "
                    f"{self.last_shift_duration:.4g} s",
                )
            if elapsed > p.t_reinstate + p.reinstate_timeout_margin:  # pragma: no cover
                return self._fault(t, f"watchdog: stage lasted {elapsed:.4g} s")
        return stage


def _real(name: str, value: Any, unit: str) -> float:
    # Any real number (int, float, numpy scalar) is accepted, as on the fast path.
    if not isinstance(value, numbers.Real):
        raise ControllerInputError(
            f"input {name!r} must be a real number in {unit}, got {value!r} of type "
            f"{type(value).__name__}"
        )
    value = float(value)
    if not math.isfinite(value):
        raise ControllerInputError(f"input {name!r} = {value!r} {unit} is not finite")
    return value


def _integer(name: str, value: Any) -> int:
    if isinstance(value, bool):
        raise ControllerInputError(f"input {name!r} must be an integer, got {value!r}")
    try:
        as_int = int(value)
        exact = as_int == value
    except (TypeError, ValueError, OverflowError):
        exact = False
    if not exact:
        raise ControllerInputError(f"input {name!r} must be an integer, got {value!r}")
    return as_int


def initial_outputs(params: ControllerParameters, inputs: Sequence[Any]) -> ControllerOutputs:
    """The command before the first sample: hold the measured current (bumpless start).

    A co-simulation master needs the controller's outputs at t0, before any step: V =
    Ke·ω1 + R·I keeps dI/dt = 0 (the plant's consistent initial state), the gear stays
    selected, the actuator is off. Pure: the controller's state is not touched.
    """
    w1, i_m, _ww, _w3, eg, _xs, _Td, _req = inputs
    v = params.Ke * w1 + params.R * i_m
    v = max(-params.V_dc, min(params.V_dc, v))
    return ControllerOutputs(v, int(eg), 0.0, DRIVING, params.KT * i_m, w1)


def _encode(value: Any) -> Any:
    """JSON-safe value: non-finite floats become the strings 'nan', 'inf', '-inf'."""
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    return value


def _decode(value: Any) -> Any:
    if isinstance(value, str) and value in ("nan", "inf", "-inf"):
        return float(value)
    return value
