"""Shift-quality metrics per requested shift, from a full-rate trace (SI units; PHYSICS.md §8).

A shift is a run of `shift_stage` ≠ 0 (stages 1 release … 5 reinstatement, −1 fault). Its
**window** runs from the request (the communication point at which the controller first sees
the gear request it acts on) to the end of reinstatement plus the settling: until the 10 Hz
low-passed jerk stays below 5 % of its peak over the window, and at least 0.3 s (PHYSICS.md
§8: ringing after the last stage belongs to the shift). The window stops early at the next
request or the end of the run (then ``settled`` is false). Every figure is taken over the
window:

* ``duration`` [s]: request → end of reinstatement (the shift time); ``settling_time`` [s]:
  end of reinstatement → end of the window; ``stages`` {name: duration [s]};
* ``peak_jerk`` [m/s³]: max |jerk| of the plant's analytic jerk; ``peak_jerk_lp10``: the same
  after a causal 2nd-order Butterworth low-pass at 10 Hz (what an accelerometer shows; its
  group delay is √2/(2π·10 Hz) ≈ 22.5 ms); ``exceeds_jerk_bar``: peak_jerk_lp10 > 10 m/s³, the
  common objective bar of a smooth shift;
* ``min_acceleration``, ``max_acceleration`` [m/s²];
* comfort (camt.orchestration.metrics.comfort, ISO 2631-1 W_d): ``a_w_rms`` [m/s²], ``vdv``
[m/s^1.75],
  ``mtvv`` [m/s²];
* ``torque_hole_impulse`` [N·s] = ∫ s·(T_d·i_ref − T_m·i_eng)/r_t dt: the tractive impulse
  lost against the demand T_d delivered through the old gear until the end of reinstatement
  and through the new gear after it (i_eng = 0 while no dog teeth carry torque; s = sign of
  the demand at the request, so that a regenerative or reverse shift's hole is positive too);
  ``torque_hole_duration`` [s]: the time the delivered wheel torque s·T_m·i_eng is below 90 %
  of |T_d|·min(i_A, i_B);
* ``sync_friction_energy`` [J]: the cone's friction work over the window, the difference of
  a plant's exact cumulative account `energy_cone_slip` when it has one; ``peak_slip_power``
  [W]: the largest step mean of the cone slip power, Δ`energy_cone_slip`/h (exact per step;
  a cone event inside one step is in it); ``lock_energy`` [J]: the ΔE_lock and ΔE_impact
  booked in the window (Δ`energy_lock`). For the project's plant these cumulative accounts
  come from replaying its core on the recorded inputs (camt.orchestration.metrics.replay, checked
  bit
  for bit against its recorded outputs); a plant without them and without the outputs gets
  both sampled from |cone_torque·sync_slip_speed| at the trace's rate, said so under
  ``approximate`` (a cone event shorter than a step is missed), and no ``lock_energy``;
* ``impact_energy`` [J] (Δ`energy_impact`, dog-flank impacts), ``blocked_time`` [s] (time
  with `engagement_state` = 1, tooth-on-tooth), ``second_bump_time`` [s] (time with
  `engagement_state` = 2: the chamfers indexing the gear into the entry window, the "second
  bump") and ``dog_contact_slip`` [rad/s] (|sync slip| at the last sample before the first
  flank impact of the window, i.e. before Δ`energy_impact` > 0: the closing speed the flanks
  meet with, motor side): from the plant's force engagement model (PHYSICS.md §7),
  unavailable without those optional outputs (and dog_contact_slip without an impact);
* ``engagement_slip`` [rad/s]: |sync slip| at the last point before the sleeve reaches the
  cone (free_fly_gap on its way from neutral): what the cone must remove; ``t_cone_contact``;
* ``voltage_limit_hit``, ``current_limit_hit``: the controller's own saturation: its voltage
  command at ±V_dc, its torque reference (after the current limit) at ±KT·I_max — the clamps
  of controller/loops, which return the limit exactly.

A requested shift that does not complete is a row too, with ``outcome`` (``fault``,
``timed_out``: the run ended inside the shift, ``run_failed``: a slave failed inside it,
``refused``: no shift started on the request, ``not_triggered``: the request never came) and
``reason`` (the controller's event when known). ``to_gear`` is always the requested gear,
``reached_gear`` the gear engaged at the end. A figure that cannot be computed is null, with
the reason under ``unavailable`` (e.g. an optional plant output the FMU does not have).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from camt.orchestration.metrics.comfort import MIN_RATE, comfort_figures, weighted_acceleration

STAGE_NAMES = {
    1: "release",
    2: "disengage",
    3: "speed_sync",
    4: "engage",
    5: "reinstate",
    -1: "fault",
}
#: settling: the low-passed jerk below this fraction of its peak ...
SETTLE_FRACTION = 0.05
#: ... and the window at least this long after the end of reinstatement [s]
SETTLE_MIN = 0.3
#: the objective bar of a smooth shift [m/s³] (PHYSICS.md §8)
JERK_BAR = 10.0
#: the torque hole lasts while the delivered wheel torque is below this fraction
HOLE_FRACTION = 0.9
#: the plant's `engagement_state` while the sleeve is blocked tooth-on-tooth (PHYSICS.md §7)
BLOCKED = 1
#: ... and while the chamfers index the gear into the entry window (the second bump)
INDEXING = 2
#: the causal 10 Hz Butterworth's group delay at low frequency, √2/(2π f_c) [s]
LOWPASS_LAG = math.sqrt(2.0) / (2 * math.pi * 10.0)

UNITS = {
    "t_start": "s", "t_end": "s", "window_end": "s", "duration": "s", "settling_time": "s",
    "stages": "s", "peak_jerk": "m/s3", "t_peak_jerk": "s", "peak_jerk_lp10": "m/s3",
    "min_acceleration": "m/s2", "max_acceleration": "m/s2", "a_w_rms": "m/s2",
    "vdv": "m/s1.75", "mtvv": "m/s2", "torque_hole_impulse": "N.s",
    "torque_hole_duration": "s", "sync_friction_energy": "J", "peak_slip_power": "W",
    "lock_energy": "J", "impact_energy": "J", "blocked_time": "s", "second_bump_time": "s",
    "dog_contact_slip": "rad/s",
    "engagement_slip": "rad/s", "t_cone_contact": "s",
    "jerk_bar": "m/s3",
}  # fmt: skip
#: the numeric figures of a row (null when not computed)
FIGURES = (
    "duration", "settling_time", "peak_jerk", "t_peak_jerk", "peak_jerk_lp10",
    "min_acceleration", "max_acceleration", "a_w_rms", "vdv", "mtvv", "torque_hole_impulse",
    "torque_hole_duration", "sync_friction_energy", "peak_slip_power", "lock_energy",
    "impact_energy", "blocked_time", "second_bump_time", "dog_contact_slip", "engagement_slip",
    "t_cone_contact",
)  # fmt: skip


def lowpass_10hz(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Causal 2nd-order Butterworth low-pass at 10 Hz on a uniformly sampled signal."""
    from scipy.signal import butter, lfilter, lfilter_zi

    if len(x) < 3:
        return x.copy()
    dt = float(t[1] - t[0])
    b, a = butter(2, 10.0, fs=1.0 / dt)
    return lfilter(b, a, x, zi=lfilter_zi(b, a) * x[0])[0]


def _present(columns: dict, name: str) -> bool:
    """A signal is there when the trace has it with a value (an absent optional output is a
    column of NaN)."""
    col = columns.get(name)
    return col is not None and len(col) > 0 and bool(np.isfinite(col).any())


def _event_fields(e) -> tuple[float, int, int, str]:
    return float(e[0]), int(e[1]), int(e[2]), str(e[3])


class _Trace:
    """The columns a shift's figures are computed from, with what is missing."""

    def __init__(self, columns: dict, plant_params, controller_params) -> None:
        from camt.controller import ControllerParameters

        self.c = columns
        self.p = plant_params
        self.q = controller_params if controller_params is not None else ControllerParameters()
        self.t = columns["time"]
        self.n = len(self.t)
        self.dt = float(self.t[1] - self.t[0]) if self.n > 1 else 0.0
        self.stage = np.nan_to_num(columns["shift_stage"]).astype(int)
        self.gear = np.nan_to_num(columns["engaged_gear"]).astype(int)
        self.request = np.nan_to_num(columns["gear_request"]).astype(int)
        self.ratios = np.array(
            [0.0] + [plant_params.total_ratio(g) for g in range(1, plant_params.n_gears + 1)]
        )
        jerk = columns["vehicle_jerk"]
        self.jerk_lp = lowpass_10hz(self.t, jerk) if self.n > 2 else jerk.copy()
        acc = columns["vehicle_acceleration"]
        self.comfort_why = None
        if self.n < 3 or self.dt <= 0 or 1.0 / self.dt < MIN_RATE:
            self.comfort_why = (
                f"the trace's rate {1.0 / self.dt if self.dt else 0:.0f} Hz is below "
                f"{MIN_RATE:.0f} Hz (the W_d band limit is 100 Hz)"
            )
            self.a_w = None
        else:
            self.a_w = weighted_acceleration(self.t, acc)

    def missing(self, *names: str) -> str | None:
        gone = [n for n in names if not _present(self.c, n)]
        if not gone:
            return None
        return f"needs the output{'s' if len(gone) > 1 else ''} {', '.join(gone)}, absent here"


def _segments(stage: np.ndarray) -> list[tuple[int, int]]:
    """(first index, first index after) of every run of stage != 0."""
    active = stage != 0
    edges = np.flatnonzero(np.diff(np.concatenate([[0], active.astype(np.int8), [0]])))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _request_changes(request: np.ndarray) -> list[tuple[int, int]]:
    """(index, gear) where the gear request changes to a gear >= 1."""
    changed = np.flatnonzero(np.diff(request) != 0) + 1
    out = [(int(j), int(request[j])) for j in changed if request[j] >= 1]
    if len(request) and request[0] >= 1:
        out.insert(0, (0, int(request[0])))
    return out


def shift_metrics(
    columns: dict[str, np.ndarray],
    plant_params,
    controller_params=None,
    *,
    events: Sequence | None = None,
    requests: Sequence | None = None,
    run_failed: bool = False,
) -> dict:
    """{"shifts": [...], "summary": {...}, "units": {...}} from full-rate trace columns.

    `events`: the controller's events (time, from_stage, to_stage, reason), for the reasons
    of shifts that did not complete; `requests`: the scenario's shift requests
    (camt.orchestration.scenario.language.ShiftRequest), to list those that never came;
    `run_failed`: the
    run stopped on a slave failure (a shift it cuts is ``run_failed``, not ``timed_out``).
    """
    tr = _Trace(columns, plant_params, controller_params)
    evs = [_event_fields(e) for e in (events or ())]
    segments = _segments(tr.stage)
    changes = _request_changes(tr.request)
    rows: list[dict] = []
    used: set[int] = set()
    for k, (start, end) in enumerate(segments):
        prev_start = segments[k - 1][0] if k else -1
        # the request it acts on: the latest change since the previous shift began
        mine = [c for c in changes if prev_start < c[0] <= start]
        if mine:
            r, target = mine[-1]
            used.update(c[0] for c in mine)
            # a change before `mine[-1]` in the same interval was overridden by it
        else:  # the controller's automatic schedule (or a request it queued)
            r, target = start, None
        limit = segments[k + 1][0] - 1 if k + 1 < len(segments) else tr.n - 1
        nxt = [c[0] for c in changes if c[0] > start]
        if nxt:
            limit = min(limit, nxt[0] - 1)
        rows.append(_shift_row(tr, r, start, end, limit, target, evs, run_failed))
    for j, gear in changes:
        if j in used:
            continue  # acted on (also a request queued during a shift: the next one's)
        rows.append(_refused_row(tr, j, gear, evs))
    for req in requests or ():
        if _never_came(tr, req):
            rows.append(_not_triggered_row(tr, req, run_failed))
    rows.sort(key=lambda s: (s["t_start"] is None, s["t_start"] or 0.0))
    return {"shifts": rows, "summary": _summary(rows), "units": UNITS}


def _base_row(tr: _Trace, from_gear: int, to_gear: int, t_start) -> dict:
    row = {
        "from_gear": from_gear,
        "to_gear": to_gear,
        "reached_gear": None,
        "outcome": None,
        "reason": None,
        "completed": False,
        "fault": False,
        "t_start": t_start,
        "t_end": None,
        "window_end": None,
        "settled": None,
        "stages": {},
    }
    row.update(dict.fromkeys(FIGURES))
    row.update(voltage_limit_hit=None, current_limit_hit=None, exceeds_jerk_bar=None)
    row["jerk_bar"] = JERK_BAR
    row["unavailable"] = {}
    row["approximate"] = {}
    return row


def _shift_row(
    tr: _Trace, r: int, start: int, end: int, limit: int, target, evs, run_failed: bool
) -> dict:
    t, stage, gear = tr.t, tr.stage, tr.gear
    from_gear = int(gear[r - 1]) if r > 0 else int(gear[r])
    ended = end < tr.n
    reached = int(gear[end]) if ended else int(gear[-1])
    to_gear = target if target is not None else reached
    row = _base_row(tr, from_gear, int(to_gear), float(t[r]))
    row["reached_gear"] = reached
    for code, name in STAGE_NAMES.items():
        count = int(np.count_nonzero(stage[start:end] == code))
        if count:
            row["stages"][name] = count * tr.dt
    fault = bool((stage[start:end] == -1).any())
    row["fault"] = fault
    if fault:
        row["outcome"] = "fault"
        k = start + int(np.argmax(stage[start:end] == -1))
        row["reason"] = _fault_reason(tr, k, evs)
    elif not ended:
        row["outcome"] = "run_failed" if run_failed else "timed_out"
        name = STAGE_NAMES.get(int(stage[-1]), str(stage[-1]))
        row["reason"] = (
            f"the run {'failed' if run_failed else 'ended'} at t = {t[-1]:.6g} s in stage "
            f"{name}, before the shift completed"
        )
    elif reached != to_gear:
        row["outcome"] = "wrong_gear"
        row["reason"] = f"gear {reached} engaged at the end, gear {to_gear} was requested"
    else:
        row["outcome"] = "completed"
        row["completed"] = True
    if row["completed"]:
        row["t_end"] = float(t[end])
        row["duration"] = float(t[end] - t[r])
        i1, settled = _settle(tr, r, end, limit)
        row["settled"] = settled
        row["window_end"] = float(t[i1])
        row["settling_time"] = float(t[i1] - t[end])
        if not settled:
            row["unavailable"]["settling_time"] = (
                "the window was cut at the next request or the end of the run before the "
                f"low-passed jerk settled below {100 * SETTLE_FRACTION:g} % of its peak for "
                f"{SETTLE_MIN:g} s; the figures cover the window up to there"
            )
        switch = end
    else:  # the figures over what was recorded of the shift
        i1 = min(end, tr.n - 1)
        switch = i1 + 1
        row["unavailable"]["duration"] = f"the shift did not complete ({row['outcome']})"
    _figures(tr, row, r, i1, switch, from_gear, int(to_gear))
    return row


def _settle(tr: _Trace, r: int, end: int, limit: int) -> tuple[int, bool]:
    """Last index of the window and whether the settling criterion was met before `limit`."""
    t, lp = tr.t, np.abs(tr.jerk_lp)
    limit = max(limit, end)
    min_end = int(np.searchsorted(t, t[end] + SETTLE_MIN - 1e-9 * max(1.0, t[end])))
    i1 = end
    peak = float(np.max(lp[r : end + 1]))
    for _ in range(8):  # the peak can grow with the window (ringing after the shift)
        above = np.flatnonzero(lp[end : limit + 1] >= SETTLE_FRACTION * peak)
        settle = end + int(above[-1]) + 1 if above.size else end
        i1 = max(settle, min_end)
        new_peak = float(np.max(lp[r : min(i1, limit) + 1]))
        if new_peak <= peak:
            break
        peak = new_peak
    settled = i1 <= limit and (above.size == 0 or end + int(above[-1]) < limit)
    return min(i1, limit), bool(settled)


def _figures(tr: _Trace, row: dict, i0: int, i1: int, switch: int, a: int, b: int) -> None:
    """The figures over samples i0..i1; `switch`: where the reference gear of the torque hole
    changes from the old to the new gear."""
    c, t, un = tr.c, tr.t, row["unavailable"]
    sl = slice(i0, i1 + 1)
    jerk = np.abs(c["vehicle_jerk"][sl])
    k = int(np.argmax(jerk))
    row["peak_jerk"] = float(jerk[k])
    row["t_peak_jerk"] = float(t[i0 + k])
    row["peak_jerk_lp10"] = float(np.max(np.abs(tr.jerk_lp[sl])))
    row["exceeds_jerk_bar"] = bool(row["peak_jerk_lp10"] > JERK_BAR)
    acc = c["vehicle_acceleration"][sl]
    row["min_acceleration"] = float(np.min(acc))
    row["max_acceleration"] = float(np.max(acc))
    if tr.a_w is not None and i1 > i0:
        row.update(comfort_figures(t, tr.a_w, i0, i1))
    else:
        for name in ("a_w_rms", "vdv", "mtvv"):
            un[name] = tr.comfort_why or "the window has a single point"
    _torque_hole(tr, row, i0, i1, switch, a, b)
    _energies(tr, row, i0, i1)
    _engagement(tr, row, i0, i1)
    _limits(tr, row, sl)


def _torque_hole(tr: _Trace, row: dict, i0: int, i1: int, switch: int, a: int, b: int) -> None:
    c, un = tr.c, row["unavailable"]
    why = tr.missing("torque_demand", "motor_torque")
    if why:
        un["torque_hole_impulse"] = un["torque_hole_duration"] = why
        return
    demand = c["torque_demand"]
    s = float(np.sign(demand[i0]))
    if s == 0.0:
        un["torque_hole_impulse"] = un["torque_hole_duration"] = (
            "no torque demand at the request: there is no torque to lose"
        )
        return
    i_b = tr.ratios[b]
    i_a = tr.ratios[a] if a else i_b  # from neutral: the demand is owed through the new gear
    sl = slice(i0, i1 + 1)
    idx = np.arange(i0, i1 + 1)
    i_ref = np.where(idx < switch, i_a, i_b)
    i_eng = tr.ratios[tr.gear[sl]]
    wheel_demand = s * demand[sl] * i_ref
    delivered = s * c["motor_torque"][sl] * i_eng
    lost = (wheel_demand - delivered) / tr.p.r_t
    t = tr.t[sl]
    row["torque_hole_impulse"] = float(np.trapezoid(lost, t))
    floor = HOLE_FRACTION * np.abs(demand[sl]) * min(i_a, i_b)
    row["torque_hole_duration"] = float(np.count_nonzero(delivered < floor) * tr.dt)


def _energies(tr: _Trace, row: dict, i0: int, i1: int) -> None:
    c, un = tr.c, row["unavailable"]
    why = tr.missing("energy_cone_slip")
    sampled = tr.missing("cone_torque", "sync_slip_speed")
    if why and sampled:
        un["sync_friction_energy"] = un["peak_slip_power"] = (
            f"{why}: the exact cumulative account of the cone's friction work; {sampled}"
        )
    elif why:  # the trace's samples: a cone event shorter than a step is missed
        power = np.abs(c["cone_torque"][i0 : i1 + 1] * c["sync_slip_speed"][i0 : i1 + 1])
        row["sync_friction_energy"] = float(np.trapezoid(power, tr.t[i0 : i1 + 1]))
        row["peak_slip_power"] = float(np.max(power))
        note = (
            f"sampled from cone_torque·sync_slip_speed at the trace's {tr.dt * 1e3:g} ms: a cone "
            f"event shorter than a step is missed ({why}: the exact account)"
        )
        row["approximate"]["sync_friction_energy"] = row["approximate"]["peak_slip_power"] = note
    else:
        e = c["energy_cone_slip"]
        row["sync_friction_energy"] = float(e[i1] - e[i0])
        steps = np.diff(e[i0 : i1 + 1])
        row["peak_slip_power"] = float(np.max(steps) / tr.dt) if steps.size else 0.0
    why = tr.missing("energy_lock")
    if why:
        un["lock_energy"] = f"{why}: the account of ΔE_lock and ΔE_impact"
    else:
        row["lock_energy"] = float(c["energy_lock"][i1] - c["energy_lock"][i0])
    # the force engagement model's (PHYSICS.md §7): dog-flank impacts, tooth-on-tooth blocking
    why = tr.missing("energy_impact")
    if why:
        un["impact_energy"] = why
    else:
        row["impact_energy"] = float(c["energy_impact"][i1] - c["energy_impact"][i0])
    why = tr.missing("engagement_state")
    if why:
        un["blocked_time"] = un["second_bump_time"] = why
    else:
        state = c["engagement_state"][i0 : i1 + 1]
        row["blocked_time"] = float(np.count_nonzero(state == BLOCKED) * tr.dt)
        row["second_bump_time"] = float(np.count_nonzero(state == INDEXING) * tr.dt)
    why = tr.missing("energy_impact", "sync_slip_speed")
    if why:
        un["dog_contact_slip"] = why
    else:
        hits = np.flatnonzero(np.diff(c["energy_impact"][i0 : i1 + 1]) > 0.0)
        if hits.size == 0:
            un["dog_contact_slip"] = "no flank impact in the window"
        else:
            row["dog_contact_slip"] = float(abs(c["sync_slip_speed"][i0 + int(hits[0])]))


def _engagement(tr: _Trace, row: dict, i0: int, i1: int) -> None:
    c, un = tr.c, row["unavailable"]
    why = tr.missing("sleeve_position", "sync_slip_speed")
    if why:
        un["engagement_slip"] = un["t_cone_contact"] = why
        return
    x = c["sleeve_position"][i0 : i1 + 1]
    gap = tr.p.free_fly_gap
    neutral = np.flatnonzero(x < gap)
    if neutral.size == 0:
        un["engagement_slip"] = un["t_cone_contact"] = "the sleeve never left its gear"
        return
    after = np.flatnonzero(x[neutral[0] :] >= gap * (1 - 1e-9))
    if after.size == 0:
        un["engagement_slip"] = un["t_cone_contact"] = "the sleeve never reached the cone"
        return
    contact = i0 + int(neutral[0]) + int(after[0])
    row["t_cone_contact"] = float(tr.t[contact])
    row["engagement_slip"] = float(abs(c["sync_slip_speed"][max(contact - 1, 0)]))


def _limits(tr: _Trace, row: dict, sl: slice) -> None:
    c, q, un = tr.c, tr.q, row["unavailable"]
    rtol = 1e-12  # the clamps return the limit itself; round-off only through FMI transport
    why = tr.missing("motor_voltage")
    if why:
        un["voltage_limit_hit"] = why
    else:
        v = np.abs(c["motor_voltage"][sl])
        row["voltage_limit_hit"] = bool(np.any(v >= q.V_dc * (1 - rtol)))
    why = tr.missing("torque_reference")
    if why:
        un["current_limit_hit"] = f"{why} (the controller's torque reference after its limit)"
    else:
        tq = np.abs(c["torque_reference"][sl])
        row["current_limit_hit"] = bool(np.any(tq >= q.KT * q.I_max * (1 - rtol)))


def _fault_reason(tr: _Trace, k: int, evs) -> str:
    """The controller's own reason for the fault that shows at sample k: its event into the
    fault stage nearest in time (the row's time and the event's may differ by a step)."""
    t_fault = float(tr.t[k])
    faults = [(abs(time - t_fault), reason) for time, _f, to, reason in evs if to == -1]
    if faults:
        return min(faults)[1]
    return (
        f"the controller entered its fault stage at t = {t_fault:.6g} s; its reason is not "
        "visible to the master (no controller events)"
    )


def _refused_row(tr: _Trace, j: int, gear: int, evs) -> dict:
    row = _base_row(tr, int(tr.gear[j]), gear, float(tr.t[j]))
    row["reached_gear"] = int(tr.gear[j])
    row["outcome"] = "refused"
    tol = 1.5 * tr.dt + 1e-12
    said = [
        reason
        for time, f, to, reason in evs
        if f == to and abs(time - tr.t[j]) <= tol and f"gear {gear}" in reason
    ]
    row["reason"] = said[0] if said else "no shift started on the request"
    row["unavailable"]["duration"] = "no shift started"
    return row


def _never_came(tr: _Trace, req) -> bool:
    t_last = float(tr.t[-1])
    if req.at is not None:
        return not req.at <= t_last + 1e-12
    col = tr.c.get(req.signal)
    if col is None:
        return False
    v = col[np.isfinite(col)]
    return not bool(np.any(v > req.threshold) if req.above else np.any(v < req.threshold))


def _not_triggered_row(tr: _Trace, req, run_failed: bool) -> dict:
    row = _base_row(tr, int(tr.gear[-1]), req.gear, req.at)
    row["outcome"] = "not_triggered"
    if req.at is not None:
        end = "stopped" if run_failed else "ended"
        row["reason"] = f"the run {end} at t = {tr.t[-1]:.6g} s, before the request at {req.at} s"
    else:
        way = "above" if req.above else "below"
        col = tr.c[req.signal]
        seen = np.nanmax(col) if req.above else np.nanmin(col)
        row["reason"] = (
            f"{req.signal} never went {way} {req.threshold:g} "
            f"({'max' if req.above else 'min'} {seen:.6g})"
        )
    row["unavailable"]["duration"] = "the request never came"
    return row


def _summary(rows: list[dict]) -> dict:
    done = [s for s in rows if s["completed"]]
    return {
        "n_shifts": len(rows),
        "n_completed": len(done),
        "peak_jerk": max((s["peak_jerk"] for s in done), default=0.0),
        "peak_jerk_lp10": max((s["peak_jerk_lp10"] for s in done), default=0.0),
        "longest_shift": max((s["duration"] for s in done), default=0.0),
        "faults": sum(s["fault"] for s in rows),
        "not_completed": [
            {key: s[key] for key in ("from_gear", "to_gear", "outcome", "reason")} | {"shift": k}
            for k, s in enumerate(rows)
            if not s["completed"]
        ],
    }


def jsonable(value):
    """`value` with every non-finite float as None and numpy scalars as Python ones, so that
    json.dumps(..., allow_nan=False) writes valid JSON (NaN is not JSON)."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


# ---------------------------------------------------------------------- the printed table
_COLUMNS = (
    # (header, unit, width, how to format a row)
    ("shift", "", 6, None),
    ("start", "[s]", 7, lambda s: _num(s["t_start"], 7, 3)),
    ("dur", "[s]", 6, lambda s: _num(s["duration"], 6, 3)),
    ("rel", "[ms]", 5, lambda s: _ms(s, "release")),
    ("dis", "[ms]", 5, lambda s: _ms(s, "disengage")),
    ("spd", "[ms]", 5, lambda s: _ms(s, "speed_sync")),
    ("eng", "[ms]", 5, lambda s: _ms(s, "engage")),
    ("rei", "[ms]", 5, lambda s: _ms(s, "reinstate")),
    ("settle", "[s]", 6, lambda s: _num(s["settling_time"], 6, 3)),
    ("jerk", "[m/s3]", 7, lambda s: _num(s["peak_jerk"], 7, 1)),
    ("jerk10", "[m/s3]", 7, lambda s: _num(s["peak_jerk_lp10"], 7, 1)),
    ("a_w", "[m/s2]", 6, lambda s: _num(s["a_w_rms"], 6, 3)),
    ("VDV", "[m/s^1.75]", 10, lambda s: _num(s["vdv"], 10, 3)),
    ("MTVV", "[m/s2]", 6, lambda s: _num(s["mtvv"], 6, 3)),
    ("hole", "[N.s]", 7, lambda s: _num(s["torque_hole_impulse"], 7, 0)),
    ("hole_t", "[s]", 6, lambda s: _num(s["torque_hole_duration"], 6, 3)),
    ("sync", "[J]", 8, lambda s: _sci(s["sync_friction_energy"], 8)),
    ("slip", "[rad/s]", 7, lambda s: _num(s["engagement_slip"], 7, 1)),
    ("lim", "", 3, lambda s: _limits_text(s)),
)


def _num(x, width: int, digits: int) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return f"{'-':>{width}}"
    return f"{x:{width}.{digits}f}"


def _sci(x, width: int) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return f"{'-':>{width}}"
    return f"{x:{width}.2e}"


def _ms(s: dict, name: str) -> str:
    return f"{1e3 * s['stages'].get(name, 0.0):5.0f}" if s["stages"] else f"{'-':>5}"


def _limits_text(s: dict) -> str:
    flags = ("V" if s["voltage_limit_hit"] else "") + ("I" if s["current_limit_hit"] else "")
    return f"{flags or '-':>3}"


def table(metrics: dict) -> str:
    """The per-shift metrics as a fixed-width text table; a shift that did not complete
    shows its outcome and reason after its row (columns: README "Running scenarios")."""
    head = " ".join(f"{h:>{w}}" for h, _u, w, _f in _COLUMNS)
    units = " ".join(f"{u:>{w}}" for _h, u, w, _f in _COLUMNS)
    lines = [head, units]
    for s in metrics["shifts"]:
        label = f"{s['from_gear']}->{s['to_gear']}"
        cells = [f"{label:>6}"] + [f(s) for _h, _u, _w, f in _COLUMNS[1:]]
        line = " ".join(cells)
        if not s.get("completed", True):
            line += f"  {str(s.get('outcome', 'not completed')).upper()}: {s.get('reason')}"
        lines.append(line)
    return "\n".join(lines)
