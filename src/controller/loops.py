"""Motor control loops: current (torque) PI and cascaded speed PI, discrete time.

Current loop (the torque loop, T = KT·I; PHYSICS.md §3, the paper's inner loop):

    I_ref = T_ref/KT,   |I_ref| <= I_max
    V     = L·ω_c·(I_ref − I) + R·ω_c·∫(I_ref − I) dt + Ke·ω1,   |V| <= V_dc

The PI zero R/L cancels the RL pole of eq 1 (L dI/dt = V − R I − Ke ω1) and Ke·ω1 cancels the
back-EMF, so that I/I_ref = ω_c/(s + ω_c).

Speed loop (stage 3, cascaded on the current loop):

    T_ref = J_m·ω_ref' + c_m·ω1 + Kp·e + Ki·∫e dt,   e = ω_ref − ω1,   |T_ref| <= KT·I_max
    Kp = 2ζω_s·J_m,   Ki = ω_s²·J_m

With an ideal torque loop on J_m ω1' = T − c_m ω1 the error obeys
e'' + 2ζω_s e' + ω_s² e = 0 (the feed-forward J_m ω_ref' + c_m ω1 removes the reference and
the drag from it).

Discretization: each loop is evaluated once per sample from the measurements at t; the
output is held over [t, t + h] (zero-order hold). The integrals are forward-Euler sums,
x(t + h) = x(t) + Ki·h·e(t), so the output at t uses the errors up to t − h plus the
proportional term of e(t). At the nominal ω_c·h = 0.2 the discrete current loop has its pole
at z ≈ 1 − ω_c·h (the continuous design's e^(−ω_c·h) to first order).

Anti-windup: conditional integration (clamping). A loop's integral is frozen in a sample in
which its output is at a limit *and* its error has the sign that pushes further into that
limit, so it never winds up and recovers without overshoot as soon as the error reverses.
The speed loop also freezes when the current loop is voltage-limited in the same direction
(more torque is not available faster), which keeps the cascade from winding up through the
inner loop. Bumpless transfer into the speed loop: :meth:`SpeedLoop.start` sets the integral
so that the first T_ref equals the torque reference applied before the switch.

Implementation: ``src/controller/native/loops.c`` (the loops the controller core runs);
these classes hold the gains and the loop state in the core's structs and call it, so that
the loops can be used and tested on their own. Inside a :class:`ShiftController` they are
views of the core's loop state (``ShiftController._current`` / ``_speed``).
"""

from __future__ import annotations

import ctypes

from . import _native
from .parameters import ControllerParameters


def _gains(params, struct, fill):
    """The gains struct of `params` (ControllerParameters, or the core's params struct)."""
    if isinstance(params, ControllerParameters):
        params = _native.param_struct(params)
    elif not isinstance(params, _native.Params):
        raise TypeError(f"params must be ControllerParameters, got {type(params).__name__}")
    gains = struct()
    fill(ctypes.byref(params), ctypes.byref(gains))
    return gains


def _gain(name: str) -> property:
    """A read-only view of one member of the loop's gains struct."""
    return property(lambda self: getattr(self._gains, name))


def _state_member(name: str) -> property:
    """A read-write view of one member of the loop's state struct (in the core when the loop
    is a controller's)."""
    return property(
        lambda self: getattr(self._state, name),
        lambda self, value: setattr(self._state, name, value),
    )


class _Loop:
    """A loop on the core's gains and state structs (subclasses name the structs)."""

    __slots__ = ("_gains", "_owner", "_state")
    _GAINS: type
    _FILL_GAINS: object
    _STATE: type

    def __init__(self, params: ControllerParameters) -> None:
        self._gains = _gains(params, self._GAINS, self._FILL_GAINS)
        self._state = self._STATE()
        self._owner = None

    @classmethod
    def _view(cls, owner, state):
        """A loop on the state struct `state` that lives in `owner` (a controller core)."""
        loop = cls(owner.params)
        loop._state, loop._owner = state, owner
        return loop


class CurrentLoop(_Loop):
    """Current PI with back-EMF feed-forward and voltage/current limits (units: V, A, rad/s).

    Attributes after :meth:`voltage`: ``integral`` [V] (the R·ω_c·∫e term) and
    ``saturation`` (+1 at +V_dc, −1 at −V_dc, 0 otherwise); the gains ``Kp`` = L·ω_c,
    ``Ki`` = R·ω_c and the model values ``R``, ``Ke``, ``KT``, ``V_max``, ``I_max``.
    """

    __slots__ = ()
    _GAINS = _native.CurrentLoopGains
    _FILL_GAINS = staticmethod(_native.current_loop_gains)
    _STATE = _native.CurrentLoopState

    Kp, Ki, R, Ke, KT = _gain("Kp"), _gain("Ki"), _gain("R"), _gain("Ke"), _gain("KT")
    V_max, I_max = _gain("V_max"), _gain("I_max")
    integral, saturation = _state_member("integral"), _state_member("saturation")

    def start(self, current: float) -> None:
        """Set the integral to R·I [V], the voltage that holds `current` [A] in steady state.

        Used at the first sample, so that a plant started in a consistent state (dI/dt = 0,
        V = R·I + Ke·ω1) sees exactly its holding voltage and no startup transient.
        """
        _native.current_loop_start(self._gains, self._state, current)

    def voltage(self, torque_reference: float, current: float, speed: float, h: float) -> float:
        """Voltage command [V] for a torque reference [N·m] (already within ±KT·I_max).

        `current` I [A] and `speed` ω1 [rad/s] are the measurements at t; h [s] is the sample
        period over which the voltage is held. Advances the integral by one sample.
        """
        return _native.current_loop_voltage(
            self._gains, self._state, torque_reference, current, speed, h
        )


class SpeedLoop(_Loop):
    """Speed PI with acceleration and drag feed-forward and the torque limit (N·m, rad/s).

    Use: :meth:`start` at the switch into speed control, then per sample :meth:`torque`
    (computes T_ref from the measurement at t) followed by :meth:`integrate` (advances the
    integral once the current loop has reported whether it is voltage-limited). Attributes:
    ``integral`` [N·m], ``error`` [rad/s], ``saturation``; gains ``Kp`` = 2ζω_s·J_m,
    ``Ki`` = ω_s²·J_m, and ``J_m``, ``c_m``, ``T_max``.
    """

    __slots__ = ()
    _GAINS = _native.SpeedLoopGains
    _FILL_GAINS = staticmethod(_native.speed_loop_gains)
    _STATE = _native.SpeedLoopState

    Kp, Ki, J_m, c_m, T_max = _gain("Kp"), _gain("Ki"), _gain("J_m"), _gain("c_m"), _gain("T_max")
    integral, error = _state_member("integral"), _state_member("error")
    saturation = _state_member("saturation")

    def start(
        self, torque_now: float, reference: float, reference_rate: float, speed: float
    ) -> None:
        """Bumpless transfer: choose the integral [N·m] so that the first T_ref = `torque_now`.

        `reference` ω_ref [rad/s], `reference_rate` ω_ref' [rad/s²] and `speed` ω1 [rad/s] are
        the values of the first speed-loop sample.
        """
        _native.speed_loop_start(
            self._gains, self._state, torque_now, reference, reference_rate, speed
        )

    def torque(self, reference: float, reference_rate: float, speed: float) -> float:
        """T_ref [N·m] = J_m·ω_ref' + c_m·ω1 + Kp·e + ∫Ki·e, limited to ±KT·I_max."""
        return _native.speed_loop_torque(self._gains, self._state, reference, reference_rate, speed)

    def integrate(self, h: float, inner_saturation: int) -> None:
        """Advance the integral over h [s]; frozen while pushing into the torque limit or into
        the current loop's voltage limit (`inner_saturation` = +1/−1/0)."""
        _native.speed_loop_integrate(self._gains, self._state, h, inner_saturation)
