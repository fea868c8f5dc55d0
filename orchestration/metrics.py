"""Shift-quality metrics per shift, from a recorded trace (SI units).

A shift is a run of `shift_stage` ≠ 0 (stages 1 release … 5 reinstatement, −1 fault). Per
shift:

* `t_start`, `t_end`, `duration` [s] and `stages` {name: duration [s]};
* `peak_jerk` [m/s³] (max |jerk| of the plant's analytic jerk) and `peak_jerk_lp10`: the same
  after a causal 2nd-order Butterworth low-pass at 10 Hz (the hub modes pass straight to the
  lumped body, PHYSICS.md §6; a causal filter is what an accelerometer shows);
* `min_acceleration`, `max_acceleration` [m/s²];
* `torque_hole_impulse` [N·s]: ∫ (T_d·i_A − T_m·i_eng(t)) / r_t dt over the shift — the
  tractive impulse lost against delivering the demanded torque through the old gear
  throughout (i_eng = 0 while no dog teeth carry torque);
* `sync_friction_energy` [J]: ∫ cone_torque · sync_slip_speed dt;
* `engagement_slip` [rad/s]: |sync slip| when the engage stage begins (what the cone must
  remove);
* `voltage_limit_hit`, `current_limit_hit`: |V| reached V_dc or |I| reached I_max.
"""

from __future__ import annotations

import math

import numpy as np

STAGE_NAMES = {
    1: "release",
    2: "disengage",
    3: "speed_sync",
    4: "engage",
    5: "reinstate",
    -1: "fault",
}


def lowpass_10hz(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Causal 2nd-order Butterworth low-pass at 10 Hz on a uniformly sampled signal."""
    from scipy.signal import butter, lfilter, lfilter_zi

    if len(x) < 3:
        return x.copy()
    dt = float(t[1] - t[0])
    b, a = butter(2, 10.0, fs=1.0 / dt)
    return lfilter(b, a, x, zi=lfilter_zi(b, a) * x[0])[0]


def shift_metrics(columns: dict[str, np.ndarray], plant_params, controller_params=None) -> dict:
    """{"shifts": [...], "summary": {...}} from trace columns (name → array)."""
    t = columns["time"]
    stage = columns["shift_stage"].astype(int)
    jerk = columns["vehicle_jerk"]
    jerk_lp = lowpass_10hz(t, jerk)
    acc = columns["vehicle_acceleration"]
    gear = columns["engaged_gear"].astype(int)
    ratios = np.array(
        [0.0] + [plant_params.total_ratio(g) for g in range(1, plant_params.n_gears + 1)]
    )
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.0  # the record interval (uniform)
    active = stage != 0
    shifts = []
    k = 0
    n = len(t)
    while k < n:
        if not active[k]:
            k += 1
            continue
        start = k
        while k < n and active[k]:
            k += 1
        end = k  # first index after the shift (or n)
        sl = slice(start, min(end + 1, n))
        from_gear = int(gear[start - 1]) if start > 0 else int(gear[start])
        to_gear = int(gear[min(end, n - 1)])
        stages = {}
        for code, name in STAGE_NAMES.items():
            count = int(np.count_nonzero(stage[start:end] == code))
            if count:
                stages[name] = count * dt
        i_a = ratios[from_gear] if from_gear else 0.0
        i_eng = ratios[gear[sl]]
        lost = (
            columns["torque_demand"][sl] * i_a - columns["motor_torque"][sl] * i_eng
        ) / plant_params.r_t
        engage_idx = np.flatnonzero(stage[start:end] == 4)
        slip_at_engage = (
            abs(float(columns["sync_slip_speed"][start + engage_idx[0]]))
            if len(engage_idx)
            else math.nan
        )
        v_max = np.max(np.abs(columns["motor_voltage"][sl]))
        i_max = np.max(np.abs(columns["motor_current"][sl]))
        shifts.append(
            {
                "from_gear": from_gear,
                "to_gear": to_gear,
                "completed": bool(end < n and stage[end - 1] != -1),
                "fault": bool((stage[start:end] == -1).any()),
                "t_start": float(t[start - 1]) if start > 0 else float(t[start]),
                "t_end": float(t[min(end, n - 1)]),
                "duration": float(t[min(end, n - 1)] - (t[start - 1] if start > 0 else t[start])),
                "stages": stages,
                "peak_jerk": float(np.max(np.abs(jerk[sl]))),
                "peak_jerk_lp10": float(np.max(np.abs(jerk_lp[sl]))),
                "min_acceleration": float(np.min(acc[sl])),
                "max_acceleration": float(np.max(acc[sl])),
                "torque_hole_impulse": float(np.trapezoid(lost, t[sl])),
                "sync_friction_energy": float(
                    np.trapezoid(columns["cone_torque"][sl] * columns["sync_slip_speed"][sl], t[sl])
                ),
                "engagement_slip": slip_at_engage,
                "voltage_limit_hit": bool(v_max >= plant_params.V_dc * (1 - 1e-9)),
                "current_limit_hit": bool(i_max >= plant_params.I_max * (1 - 1e-9)),
            }
        )
    summary = {
        "n_shifts": len(shifts),
        "peak_jerk": max((s["peak_jerk"] for s in shifts), default=0.0),
        "peak_jerk_lp10": max((s["peak_jerk_lp10"] for s in shifts), default=0.0),
        "longest_shift": max((s["duration"] for s in shifts), default=0.0),
        "faults": sum(s["fault"] for s in shifts),
    }
    return {"shifts": shifts, "summary": summary}


def table(metrics: dict) -> str:
    """The per-shift metrics as a fixed-width text table."""
    head = (
        f"{'shift':>7} {'start':>7} {'dur':>6} {'rel':>5} {'dis':>5} {'spd':>5} {'eng':>5} "
        f"{'rei':>5} {'jerk':>7} {'jerk10':>7} {'a_min':>6} {'a_max':>6} "
        f"{'hole':>7} {'sync':>6}"
    )
    units = (
        f"{'':>7} {'[s]':>7} {'[s]':>6} {'[ms]':>5} {'[ms]':>5} {'[ms]':>5} {'[ms]':>5} "
        f"{'[ms]':>5} {'[m/s3]':>7} {'[m/s3]':>7} {'[m/s2]':>6} {'[m/s2]':>6} "
        f"{'[N.s]':>7} {'[J]':>6}"
    )
    lines = [head, units]
    for s in metrics["shifts"]:
        st = s["stages"]

        def ms(name: str, st=st) -> str:
            return f"{1e3 * st.get(name, 0.0):5.0f}"

        label = f"{s['from_gear']}->{s['to_gear']}" + ("!" if s["fault"] else "")
        lines.append(
            f"{label:>7} {s['t_start']:7.3f} {s['duration']:6.3f} "
            f"{ms('release')} {ms('disengage')} "
            f"{ms('speed_sync')} {ms('engage')} {ms('reinstate')} {s['peak_jerk']:7.1f} "
            f"{s['peak_jerk_lp10']:7.1f} {s['min_acceleration']:6.2f} "
            f"{s['max_acceleration']:6.2f} "
            f"{s['torque_hole_impulse']:7.0f} {s['sync_friction_energy']:6.3f}"
        )
    return "\n".join(lines)
