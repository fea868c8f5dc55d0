"""Ride-comfort figures of a shift (PHYSICS.md §8, after ISO 2631-1:1997, seated, x-axis).

The longitudinal acceleration a(t) [m/s²] is frequency-weighted with W_d (ISO 2631-1 Annex A,
Table A.2): the band limit (2nd-order Butterworth high-pass at f1 = 0.4 Hz and low-pass at
f2 = 100 Hz, Q = 1/√2) times the acceleration–velocity transition

    H_t(s) = (s + ω3) ω4² / ((s² + s ω4/Q4 + ω4²) ω3),   f3 = f4 = 2 Hz, Q4 = 0.63

(no upward step for W_d). The filter is the bilinear transform of these poles and zeros,
frequency-prewarped at 2 Hz, run causally over the whole trace from the steady state of its
first sample (a constant acceleration gives a_w = 0: W_d has no gain at 0 Hz).

Over a window [t_a, t_b]:

* ``a_w_rms`` [m/s²] = sqrt(1/T ∫ a_w² dt) (ISO 2631-1 eq. 1);
* ``vdv`` [m/s^1.75] = (∫ a_w⁴ dt)^¼ (the fourth-power vibration dose value, eq. 5);
* ``mtvv`` [m/s²] = the largest 1 s running rms a_w(t0) = sqrt(∫_{t0−1 s}^{t0} a_w² dt / 1 s)
  for t0 in the window (eq. 3, linear integration, τ = 1 s; before the start of the trace
  a_w counts as 0, the steady driving it starts from).

Integrals are trapezoidal on the trace's uniform grid.
"""

from __future__ import annotations

import math

import numpy as np

F1, F2, F3, F4, Q4 = 0.4, 100.0, 2.0, 2.0, 0.63  # [Hz], W_d (ISO 2631-1 Table A.2)
_Q1 = 1.0 / math.sqrt(2.0)
#: the running-rms integration time of the MTVV [s]
MTVV_TAU = 1.0
#: the record rate below which the 100 Hz band limit cannot be represented [Hz]
MIN_RATE = 4.0 * F2


def wd_analog_response(f: np.ndarray) -> np.ndarray:
    """|W_d(j 2π f)| of the analog weighting (the Annex A formula), f [Hz]."""
    s = 2j * np.pi * np.asarray(f, dtype=float)
    w1, w2, w3, w4 = (2 * np.pi * x for x in (F1, F2, F3, F4))
    high = s * s / (s * s + s * w1 / _Q1 + w1 * w1)
    low = w2 * w2 / (s * s + s * w2 / _Q1 + w2 * w2)
    transition = (s + w3) * w4 * w4 / ((s * s + s * w4 / Q4 + w4 * w4) * w3)
    return np.abs(high * low * transition)


def _analog_zpk() -> tuple[np.ndarray, np.ndarray, float]:
    """Zeros, poles [rad/s] and gain of W_d(s)."""
    w1, w2, w3, w4 = (2 * np.pi * x for x in (F1, F2, F3, F4))

    def quadratic(w: float, q: float) -> np.ndarray:
        return np.roots([1.0, w / q, w * w])

    zeros = np.array([0.0, 0.0, -w3])
    poles = np.concatenate([quadratic(w1, _Q1), quadratic(w2, _Q1), quadratic(w4, Q4)])
    gain = w2 * w2 * w4 * w4 / w3
    return zeros, poles, gain


def wd_sos(fs: float) -> np.ndarray:
    """Second-order sections of the digital W_d at the sample rate fs [Hz]."""
    from scipy.signal import bilinear_zpk, zpk2sos

    z, p, k = _analog_zpk()
    # prewarp so that the digital filter matches the analog one exactly at 2 Hz, where W_d
    # peaks; the bilinear map's warping elsewhere is below 0.3 % up to 100 Hz at 10 kHz
    w = 2 * np.pi * F3
    fs_warped = w / (2.0 * math.tan(w / (2.0 * fs)))
    zd, pd, kd = bilinear_zpk(z, p, k, fs_warped)
    return zpk2sos(zd, pd, kd)


def weighted_acceleration(t: np.ndarray, a: np.ndarray) -> np.ndarray:
    """a_w [m/s²]: a [m/s²] on the uniform grid t [s] through W_d, causally."""
    from scipy.signal import sosfilt, sosfilt_zi

    dt = float(t[1] - t[0])
    sos = wd_sos(1.0 / dt)
    return sosfilt(sos, a, zi=sosfilt_zi(sos) * a[0])[0]


def comfort_figures(t: np.ndarray, a_w: np.ndarray, i0: int, i1: int) -> dict[str, float]:
    """a_w_rms [m/s²], vdv [m/s^1.75] and mtvv [m/s²] of a_w over samples i0..i1 (inclusive)."""
    dt = float(t[1] - t[0])
    seg = a_w[i0 : i1 + 1]
    duration = float(t[i1] - t[i0])
    sq = seg * seg
    rms = math.sqrt(float(np.trapezoid(sq, dx=dt)) / duration) if duration > 0 else math.nan
    vdv = float(np.trapezoid(sq * sq, dx=dt)) ** 0.25
    # running rms: cumulative trapezoid of a_w² over the whole trace, differenced over τ
    whole = a_w * a_w
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (whole[1:] + whole[:-1]) * dt)])
    lag = round(MTVV_TAU / dt)
    ends = np.arange(i0, i1 + 1)
    starts = np.maximum(ends - lag, 0)
    running = np.sqrt((cum[ends] - cum[starts]) / MTVV_TAU)
    mtvv = float(np.max(running))
    return {"a_w_rms": rms, "vdv": vdv, "mtvv": mtvv}
