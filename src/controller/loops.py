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
"""

from __future__ import annotations

from .parameters import ControllerParameters


class CurrentLoop:
    """Current PI with back-EMF feed-forward and voltage/current limits (units: V, A, rad/s).

    Attributes after :meth:`voltage`: ``integral`` [V] (the R·ω_c·∫e term) and
    ``saturation`` (+1 at +V_dc, −1 at −V_dc, 0 otherwise).
    """

    __slots__ = ("I_max", "KT", "Ke", "Ki", "Kp", "R", "V_max", "integral", "saturation")

    def __init__(self, params: ControllerParameters) -> None:
        self.Kp, self.Ki = params.current_gains
        self.R = params.R
        self.Ke = params.Ke
        self.KT = params.KT
        self.V_max = params.V_dc
        self.I_max = params.I_max
        self.integral = 0.0
        self.saturation = 0

    def start(self, current: float) -> None:
        """Set the integral to R·I [V], the voltage that holds `current` [A] in steady state.

        Used at the first sample, so that a plant started in a consistent state (dI/dt = 0,
        V = R·I + Ke·ω1) sees exactly its holding voltage and no startup transient.
        """
        self.integral = self.R * current
        self.saturation = 0

    def voltage(self, torque_reference: float, current: float, speed: float, h: float) -> float:
        """Voltage command [V] for a torque reference [N·m] (already within ±KT·I_max).

        `current` I [A] and `speed` ω1 [rad/s] are the measurements at t; h [s] is the sample
        period over which the voltage is held. Advances the integral by one sample.
        """
        e = torque_reference / self.KT - current
        v = self.Kp * e + self.integral + self.Ke * speed
        V_max = self.V_max
        if v > V_max:
            self.saturation = 1
            if e < 0.0:
                self.integral += self.Ki * h * e
            return V_max
        if v < -V_max:
            self.saturation = -1
            if e > 0.0:
                self.integral += self.Ki * h * e
            return -V_max
        self.saturation = 0
        self.integral += self.Ki * h * e
        return v


class SpeedLoop:
    """Speed PI with acceleration and drag feed-forward and the torque limit (N·m, rad/s).

    Use: :meth:`start` at the switch into speed control, then per sample :meth:`torque`
    (computes T_ref from the measurement at t) followed by :meth:`integrate` (advances the
    integral once the current loop has reported whether it is voltage-limited).
    """

    __slots__ = ("J_m", "Ki", "Kp", "T_max", "c_m", "error", "integral", "saturation")

    def __init__(self, params: ControllerParameters) -> None:
        self.Kp, self.Ki = params.speed_gains
        self.J_m = params.J_m
        self.c_m = params.c_m
        self.T_max = params.max_torque
        self.integral = 0.0
        self.error = 0.0
        self.saturation = 0

    def start(
        self, torque_now: float, reference: float, reference_rate: float, speed: float
    ) -> None:
        """Bumpless transfer: choose the integral [N·m] so that the first T_ref = `torque_now`.

        `reference` ω_ref [rad/s], `reference_rate` ω_ref' [rad/s²] and `speed` ω1 [rad/s] are
        the values of the first speed-loop sample.
        """
        e = reference - speed
        self.integral = torque_now - (self.J_m * reference_rate + self.c_m * speed + self.Kp * e)
        self.error = e
        self.saturation = 0

    def torque(self, reference: float, reference_rate: float, speed: float) -> float:
        """T_ref [N·m] = J_m·ω_ref' + c_m·ω1 + Kp·e + ∫Ki·e, limited to ±KT·I_max."""
        e = reference - speed
        self.error = e
        torque = self.J_m * reference_rate + self.c_m * speed + self.Kp * e + self.integral
        limit = self.T_max
        if torque > limit:
            self.saturation = 1
            return limit
        if torque < -limit:
            self.saturation = -1
            return -limit
        self.saturation = 0
        return torque

    def integrate(self, h: float, inner_saturation: int) -> None:
        """Advance the integral over h [s]; frozen while pushing into the torque limit or into
        the current loop's voltage limit (`inner_saturation` = +1/−1/0)."""
        e = self.error
        if e > 0.0:
            if self.saturation > 0 or inner_saturation > 0:
                return
        elif e < 0.0 and (self.saturation < 0 or inner_saturation < 0):
            return
        self.integral += self.Ki * h * e
