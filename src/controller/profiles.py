"""Half-bump shift profiles (paper eqs 16–18, corrected as in PHYSICS.md section 3).

The half bump on the normalized stage time s = (t − t0)/t_stage:

    ψ(s) = 1                       s ≤ 0
    ψ(s) = e·exp(−1/(1 − s²))      0 < s < 1
    ψ(s) = 0                       s ≥ 1

ψ is C∞ and strictly decreasing on (0, 1), ψ(0) = 1 and ψ(1) = 0 with every derivative zero
at both ends. Its steepest slope is

    max |dψ/ds| = 2·s*·e·exp(−1/u*)/u*² = 2.170357…   at s* = 3^(−1/4) = 0.759836…, u* = 1 − s*²

(the root of 1 − 3 s⁴ = 0 from d²ψ/ds² = 0). The paper's eqs 16–17 miss the amplitude
factor e (ψ(0) must equal 1) and are not clamped: for |x| ≥ 1 the exponent −1/(1 − x²)
turns positive and the profile blows up; here s ≤ 0 and s ≥ 1 return the end values and the
exponent is clamped before exp, so no s gives NaN or an overflow.

Shift profiles built on it:

    torque release      T_ref = T0·ψ(s)                         (eq 16, A = e·T0)
    torque reinstate    T_ref = B·(1 − ψ(s))                    (eq 17, A = e·B)
    speed sync          ω1_ref = i_T·ω_f + Δω0·ψ(s)             (eq 18 corrected)
                        Δω0 = ω1(t0) − i_T·ω_f(t0)

Eq 18 as printed steps at stage entry and ends off target; the corrected form starts at the
measured motor speed and ends at the synchronous speed i_T·ω_f of the target gear.

Implementation: ``src/controller/native/profiles.c``, the functions the controller core
uses; these are their Python entry points (scalars; NaN refused here).
"""

from __future__ import annotations

import ctypes
import math

from . import _native

_psi = _native.psi
_psi_and_slope = _native.psi_and_slope
_c_double = ctypes.c_double
_byref = ctypes.byref


def psi(s: float) -> float:
    """Half bump ψ(s) [-] of the normalized stage time s [-]; 1 for s ≤ 0, 0 for s ≥ 1.

    Raises ValueError for s = NaN (a NaN time would otherwise leak into the torque command).
    """
    s = float(s)
    if s != s:
        raise ValueError("psi: the normalized stage time s is NaN")
    return _psi(s)


def psi_slope(s: float) -> float:
    """dψ/ds [-] = −2s/(1 − s²)²·ψ(s) for 0 < s < 1, 0 elsewhere (ψ is flat at both ends)."""
    return psi_and_slope(s)[1]


def psi_and_slope(s: float) -> tuple[float, float]:
    """(ψ(s), dψ/ds) with one exp() — the speed-sync stage needs both every sample."""
    s = float(s)
    if s != s:
        raise ValueError("psi_and_slope: the normalized stage time s is NaN")
    slope = _c_double()
    p = _psi_and_slope(s, _byref(slope))
    return p, slope.value


#: s at which |dψ/ds| is largest, 3^(−1/4).
PSI_STEEPEST_S = 3.0**-0.25
#: max |dψ/ds| on [0, 1]; a profile of duration t_stage has max slope PSI_MAX_SLOPE/t_stage
#: (the closed form of the module docstring; −psi_slope(PSI_STEEPEST_S) is within 1 ulp).
PSI_MAX_SLOPE = (2.0 * PSI_STEEPEST_S * math.e * math.exp(-1.0 / (1.0 - PSI_STEEPEST_S**2))) / (
    1.0 - PSI_STEEPEST_S**2
) ** 2


def torque_release(t: float, t0: float, duration: float, T0: float) -> float:
    """Torque-release reference T0·ψ((t − t0)/duration) [N·m] (eq 16 corrected).

    t, t0 and duration in s; T0 [N·m] is the torque reference at the start of the release.
    """
    return _native.torque_release(t, t0, duration, T0)


def torque_reinstate(t: float, t0: float, duration: float, B: float) -> float:
    """Torque-reinstatement reference B·(1 − ψ((t − t0)/duration)) [N·m] (eq 17 corrected).

    B [N·m] is the torque to reach at the end (the driver's demand).
    """
    return _native.torque_reinstate(t, t0, duration, B)


def speed_reference(
    t: float, t0: float, duration: float, i_T: float, wheel_speed_filtered: float, dw0: float
) -> tuple[float, float]:
    """Speed-sync reference (eq 18 corrected): (ω1_ref [rad/s], d(Δω0·ψ)/dt [rad/s²]).

    ω1_ref = i_T·ω_f + Δω0·ψ(s) with s = (t − t0)/duration, i_T the total ratio of the
    target gear, ω_f the filtered wheel speed [rad/s] and Δω0 = ω1(t0) − i_T·ω_f(t0)
    [rad/s]. The second value is the profile part of dω1_ref/dt, Δω0·ψ'(s)/duration, used
    as the speed loop's acceleration feed-forward.
    """
    rate = _c_double()
    ref = _native.speed_reference(t, t0, duration, i_T, wheel_speed_filtered, dw0, _byref(rate))
    return ref, rate.value
