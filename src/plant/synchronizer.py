"""Synchronizer: sleeve travel, cone friction, lock test and dog clutch (paper §2.3, eq 14).

Sleeve (PHYSICS.md section 3). The paper models free fly, ring release and hub engagement as
spring–damper delays; here each is a critically damped second-order servo of the shift
actuator, x'' = ω²(x_ref − x) − 2ω x', tuned so that

* free fly: from neutral at rest toward full travel, cone contact (free_fly_gap) at t_free_fly;
* ring release + hub engagement (after the cone locked): 95 % of the remaining travel in t_hub;
* return to neutral: 95 % of the travel in t_disengage.

The sleeve is blocked at the cone (x = free_fly_gap) while the cone slips: the blocker ring
only lets it pass once the speeds are synchronized and the cone holds them. The dog teeth
carry torque from mesh_position on. They cannot be pulled out under load: while
|λ| > dog_release_torque the sleeve stays in gear (PHYSICS.md section 2). The neutral detent
catches the returning sleeve at neutral_tolerance. With the actuator off (sleeve_force = 0)
the sleeve holds its position.

Cone (eq 14 with a direction). Pressed with axial force P the cone transmits
T_SYN = T_c·sgn(ω2 − i_T ω3), T_c = μ_D R_C P / sin α, so that the slip power is ≥ 0. It locks
when the slip reaches zero and the torque that holds zero slip (the coupling torque λ of
:func:`camt.plant.driveline.coupling_torque`) is within the static capacity μ_S R_C P / sin α.

The plant steps the sleeve in its native core (``src/plant/native/plant.c``: the same servos,
regimes, selections and events, with the closed-form motion and event location); this
module states the rules for the independent continuous reference
(:mod:`camt.plant.continuous_reference`), which integrates the servo as an ODE.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from typing import NamedTuple

from .parameters import PlantParameters

#: y with 1 − (1 + y)e^(−y) = 0.95: a critically damped servo covers 95 % of a step in y/ω_n
Y95 = 4.743864518390813


class Regime(IntEnum):
    """What the sleeve does over a (sub)step."""

    NEUTRAL = 0  # no gear selected: held at neutral by the return servo
    FREE_FLY = 1  # moving from neutral toward the cone
    BLOCKED = 2  # at the cone, pressing it; the cone slips
    HUB = 3  # cone locked or teeth meshed: moving on to full travel
    HELD = 4  # asked out of gear, held by the dog-clutch torque
    RETURN = 5  # moving back to neutral
    FROZEN = 6  # actuator off: the sleeve holds its position


class SleeveState(NamedTuple):
    """Sleeve position x [m] (0 = neutral, positive toward gear `side`), velocity v [m/s],
    the gear it is toward (0 = none), and whether the cone is locked / the teeth meshed."""

    position: float = 0.0
    velocity: float = 0.0
    side: int = 0
    cone_locked: bool = False
    meshed: bool = False

    @property
    def coupled(self) -> bool:
        """Transmission closed in gear `side` (by the teeth or by the locked cone)."""
        return self.meshed or self.cone_locked


def free_fly_frequency(p: PlantParameters) -> float:
    """ω_n [rad/s] of the free-fly servo: from rest at 0 toward sleeve_travel, x = gap at t_ff."""
    fraction = p.free_fly_gap / p.sleeve_travel
    # solve 1 − (1 + y)e^(−y) = fraction for y > 0 (monotone in y), Newton from above
    y = 5.0
    for _ in range(100):
        f = 1.0 - (1.0 + y) * math.exp(-y) - fraction
        df = y * math.exp(-y)
        y_new = max(y - f / df, 0.5 * y)
        if abs(y_new - y) < 1e-15 * y:
            break
        y = y_new
    return y / p.t_free_fly


@dataclass(frozen=True)
class SleeveServo:
    """Critically damped sleeve motion toward x_ref with natural frequency ω [rad/s]."""

    target: float
    omega: float

    def advance(self, x0: float, v0: float, tau: float) -> tuple[float, float]:
        """(x, v) after τ [s] from (x0, v0), closed form."""
        w = self.omega
        e0 = x0 - self.target
        c = v0 + w * e0
        decay = math.exp(-w * tau)
        return self.target + (e0 + c * tau) * decay, (v0 - w * c * tau) * decay

    def crossing(self, x0: float, v0: float, level: float, tau_max: float) -> float | None:
        """First τ in (0, τ_max] with x(τ) = level, if x crosses it; None otherwise.

        Over one step the motion is monotone or turns once; a sign change of x − level at
        the ends is bracketed and bisected to machine precision.
        """
        g0 = x0 - level
        x1, _ = self.advance(x0, v0, tau_max)
        g1 = x1 - level
        if g0 == 0.0 or (g0 > 0.0) == (g1 > 0.0):
            return None
        lo, hi = 0.0, tau_max
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if mid in (lo, hi):
                break
            gm = self.advance(x0, v0, mid)[0] - level
            if (gm > 0.0) == (g0 > 0.0):
                lo = mid
            else:
                hi = mid
        return hi


class SleeveModel:
    """The sleeve servos and geometry of one parameter set."""

    def __init__(self, p: PlantParameters) -> None:
        self.p = p
        self.free_fly = SleeveServo(p.sleeve_travel, free_fly_frequency(p))
        self.hub = SleeveServo(p.sleeve_travel, Y95 / p.t_hub)
        self.ret = SleeveServo(0.0, Y95 / p.t_disengage)

    def regime(
        self, s: SleeveState, gear_select: int, sleeve_force: float, coupling_torque: float
    ) -> Regime:
        """The regime over the coming (sub)step. Assumes :meth:`select` has been applied."""
        if sleeve_force <= 0.0:
            return Regime.FROZEN
        if s.side == 0:
            return Regime.NEUTRAL
        if gear_select == s.side:
            if s.coupled:
                return Regime.HUB
            if s.position >= self.p.free_fly_gap:
                return Regime.BLOCKED
            return Regime.FREE_FLY
        if s.meshed and abs(coupling_torque) > self.p.dog_release_torque:
            return Regime.HELD
        return Regime.RETURN

    def select(self, s: SleeveState, gear_select: int) -> SleeveState:
        """Apply a gear selection at neutral; release a cone that is no longer wanted."""
        at_neutral = s.position <= self.p.neutral_tolerance and not s.coupled
        if s.side != 0 and gear_select != s.side and at_neutral:
            s = SleeveState(s.position, s.velocity, 0, False, False)
        if s.side == 0 and gear_select != 0:
            return SleeveState(s.position, s.velocity, gear_select, False, False)
        if s.cone_locked and not s.meshed and gear_select != s.side:
            return SleeveState(s.position, s.velocity, s.side, False, False)
        return s

    def servo(self, regime: Regime) -> SleeveServo | None:
        """The servo that moves the sleeve in `regime` (None: it stands still)."""
        if regime in (Regime.FREE_FLY,):
            return self.free_fly
        if regime is Regime.HUB:
            return self.hub
        if regime in (Regime.RETURN, Regime.NEUTRAL):
            return self.ret
        return None

    def apply_event(self, s: SleeveState, kind: str) -> SleeveState:
        """State right after a sleeve event (the sleeve is at the event level)."""
        p = self.p
        if kind == "contact":
            return SleeveState(p.free_fly_gap, 0.0, s.side, False, False)
        if kind == "mesh":
            # teeth take over from the cone: the coupling stays closed
            return SleeveState(p.mesh_position, s.velocity, s.side, False, True)
        if kind == "unmesh":
            return SleeveState(p.mesh_position, s.velocity, s.side, False, False)
        if kind == "neutral":
            return SleeveState(p.neutral_tolerance, 0.0, 0, False, False)
        raise ValueError(f"unknown sleeve event {kind!r}")
