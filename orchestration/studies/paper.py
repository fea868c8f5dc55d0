"""`make paper`: the source paper's study (Figures 5–7 and its three conclusions) and its report.

    python -m camt.orchestration.studies.paper --out report [--backend fmu|monolithic] [SCENARIO
    ...]

Runs the paper's scenarios (default: every ``scenarios/paper_*.yaml``) through the
co-simulation of the two FMUs and writes into the output folder:

* ``runs/NAME/`` — what ``camt run`` writes for each scenario (traces, metrics, run manifest);
* ``NAME.png`` — each scenario in the paper's (a) speeds / (b) acceleration / (c) jerk layout;
* ``comparison.png`` — peak jerk and shift duration against t_D (and against the release /
  reinstatement duration and the speed-phase duration of the controlled experiments);
* ``README.md`` — a table of the per-shift metrics per scenario, PHYSICS.md §6 invariants 10–14
  (and the synchronizer friction energy) checked on the runs, the engagement per shift
  (disengage time, second bump, blocked time, impact energy, dog speed difference at contact),
  what the force engagement model (PHYSICS.md §7, the default) changed against the kinematic
  model the study was first made with (each scenario rerun in-process with
  ``KINEMATIC_REFERENCE``: ``runs_kinematic/NAME/``), and one section per paper conclusion:
  what the simulation shows, and where and why it differs from the paper.

Scenarios are recognized by file name: ``paper_figN_tdMS`` (a paper figure: up- and
down-shifts at one t_D), ``paper_release_MSms`` (only t_release = t_reinstate varied) and
``paper_speedphase_MSms`` (only t_speed varied); the stage durations used are read from the
scenario itself, not from the name. Other scenarios only get their table and figure.
"""

from __future__ import annotations

import argparse
import itertools
import math
import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from camt import paths
from camt.orchestration.cosim import master
from camt.orchestration.metrics.shift import STAGE_NAMES
from camt.orchestration.running.runner import contract_plant_parameters, run_scenario
from camt.orchestration.scenario.language import ScenarioError, load

DEFAULT_SCENARIOS = sorted(paths.scenarios_dir().glob("paper_*.yaml"))

_FIGURE = re.compile(r"paper_fig(\d+)_td\d+$")
_RELEASE = re.compile(r"paper_release_\d+ms$")
_SPEED = re.compile(r"paper_speedphase_\d+ms$")

#: The study's first model, for the comparison: the kinematic engagement model (PHYSICS.md
#: §3) and none of the controller policies that came with the force model (issue 15) — what
#: tests/golden pins the scenarios to.
KINEMATIC_REFERENCE = {
    "plant": {"engagement_model": 0},
    "controller": {"anti_jerk_gain": 0.0, "disengage_torque": 0.0, "block_detect_time": 0.0,
                   "engage_slip": 0.0},
}  # fmt: skip

# PHYSICS.md §6 tolerances (not to be loosened here)
INV10_LOW, INV10_HIGH = -0.05, 0.30
INV12_JERK_REL, INV12_TIME_ABS = 0.01, 0.020
INV13_RANGE = (15.0, 60.0)
INV14_MAX = 1.0


@dataclass
class StudyRun:
    """One scenario of the study, run."""

    name: str
    kind: str  # "figure" | "release" | "speed" | "other"
    figure: int | None
    t_release: float
    t_speed: float
    t_reinstate: float
    torque: float
    shifts: list[dict]
    exit_code: int
    failures: list[str]
    error: str | None
    wall_s: float
    steps: int
    png: Path
    plant_params: object
    #: the shifts of the same scenario with KINEMATIC_REFERENCE (None: not run)
    kinematic: list[dict] | None = None


def classify(stem: str) -> tuple[str, int | None]:
    m = _FIGURE.match(stem)
    if m:
        return "figure", int(m.group(1))
    if _RELEASE.match(stem):
        return "release", None
    if _SPEED.match(stem):
        return "speed", None
    return "other", None


def stage_durations(scenario) -> tuple[float, float, float]:
    from camt.controller.parameters import ControllerParameters

    p = ControllerParameters.from_mapping(dict(scenario.controller.parameters))
    return p.t_release, p.t_speed, p.t_reinstate


def slow_release_jerk(plant_params, gear: int, t_stage: float, torque: float) -> float:
    """PHYSICS.md §6 invariant 10: 2.17·T0·i/(t_D·r_t·M_eff), M_eff the inertia seen at the
    wheel with gear `gear` engaged: [i²(J1+J2) + Jeq + 2J4 + 2J5]/r_t²."""
    from camt.controller.profiles import PSI_MAX_SLOPE

    p = plant_params
    i = p.total_ratio(gear)
    m_eff = (i * i * (p.J1 + p.J2) + p.Jeq + p.J4 + p.J6 + p.J5 + p.J7) / p.r_t**2
    return PSI_MAX_SLOPE * torque * i / (t_stage * p.r_t * m_eff)


def kinematic_shifts(path: Path, out_dir: Path) -> list[dict] | None:
    """The scenario's shift metrics with KINEMATIC_REFERENCE (in-process, no plot)."""
    import dataclasses

    s = load(path)
    plant = dataclasses.replace(
        s.plant, parameters={**s.plant.parameters, **KINEMATIC_REFERENCE["plant"]}
    )
    ctl = dataclasses.replace(
        s.controller, parameters={**s.controller.parameters, **KINEMATIC_REFERENCE["controller"]}
    )
    s = dataclasses.replace(s, plant=plant, controller=ctl)
    outcome = run_scenario(s, out_dir / "runs_kinematic" / s.name, "monolithic", True, False)
    return outcome.metrics["shifts"] if outcome.exit_code == 0 else None


def run_one(path: Path, out_dir: Path, backend: str, index: str) -> StudyRun:
    from camt.orchestration.running.plots import speeds_accel_jerk
    from camt.plant.ports import parameters_from_ports

    scenario = load(path)
    kind, figure = classify(path.stem)
    t_rel, t_spd, t_rei = stage_durations(scenario)
    print(f"{index} {scenario.name} ({backend}): {scenario.n_steps} steps ...", flush=True)
    t0 = time.perf_counter()
    outcome = run_scenario(scenario, out_dir / "runs" / scenario.name, backend, True, False)
    r = outcome.result
    plant_params = parameters_from_ports(contract_plant_parameters(scenario))
    columns = {n: r.trace[:, k] for k, n in enumerate(master.SIGNALS)}
    label = f"Figure {figure}: " if figure else ""
    title = (
        f"{label}{scenario.name} — t_release {1e3 * t_rel:g} ms, t_speed {1e3 * t_spd:g} ms, "
        f"t_reinstate {1e3 * t_rei:g} ms ({backend})"
    )
    png = out_dir / f"{scenario.name}.png"
    if len(r.trace) > 1:
        speeds_accel_jerk(columns, plant_params, png, title)
    shifts = outcome.metrics["shifts"]
    for s in shifts:  # the wheel speed at the start (for the unsynchronized-engagement energy)
        k = int(np.searchsorted(columns["time"], s["t_start"]))
        s["_wheel_speed"] = float(columns["wheel_speed"][min(k, len(columns["time"]) - 1)])
        end = s.get("window_end") or s.get("t_end")  # the metrics' window: shift + settling
        if end is None:
            continue
        inside = np.flatnonzero((columns["time"] >= s["t_start"]) & (columns["time"] <= end))
        if len(inside):  # the stage in which the peak jerk occurs ("driving": the settling)
            peak = inside[np.argmax(np.abs(columns["vehicle_jerk"][inside]))]
            s["_peak_stage"] = STAGE_NAMES.get(int(columns["shift_stage"][peak]), "driving")
    d = scenario.torque_demand
    torque = d if isinstance(d, float) else d(0.0)
    wall = time.perf_counter() - t0
    jerks = ", ".join(f"{s['peak_jerk']:.1f}" for s in shifts)
    status = "ok" if outcome.exit_code == 0 else f"FAILED ({r.error or outcome.failures})"
    print(
        f"{index} {scenario.name}: {len(shifts)} shifts, peak jerk [{jerks}] m/s³, "
        f"{r.wall_s:.1f} s simulation, {wall:.1f} s in all: {status}",
        flush=True,
    )
    return StudyRun(
        scenario.name, kind, figure, t_rel, t_spd, t_rei, torque, shifts, outcome.exit_code,
        outcome.failures, None if r.error is None else str(r.error), wall, r.steps_done, png,
        plant_params, kinematic_shifts(path, out_dir),
    )  # fmt: skip


# --- invariant checks on the runs ---------------------------------------------------------


@dataclass
class Check:
    name: str
    ok: bool | None  # None: not checkable with the scenarios given
    detail: str


def _first(run: StudyRun, from_gear: int = 1, to_gear: int = 2) -> dict | None:
    for s in run.shifts:
        if s["from_gear"] == from_gear and s["to_gear"] == to_gear:
            return s
    return None


def _alignment(shift: dict) -> float:
    """The time the engagement teeth took to align [s]: the second bump (chamfer indexing) and
    tooth-on-tooth blocking (0 when the plant does not report them)."""
    return (shift.get("second_bump_time") or 0.0) + (shift.get("blocked_time") or 0.0)


def net_duration(shift: dict) -> float:
    """The shift time less the teeth's alignment [s] (invariant 12's figure)."""
    return shift["duration"] - _alignment(shift)


def checks(runs: list[StudyRun]) -> list[Check]:
    out = []
    figures = sorted((r for r in runs if r.kind == "figure"), key=lambda r: r.t_release)
    release = sorted((r for r in runs if r.kind == "release"), key=lambda r: r.t_release)
    speed = sorted((r for r in runs if r.kind == "speed"), key=lambda r: r.t_speed)

    # 10: slow releases, 1→2 upshift at the longest release available
    slow = [r for r in release + figures if r.t_release >= 0.2 and _first(r)]
    if slow:
        lines, ok = [], True
        for r in sorted(slow, key=lambda r: (r.t_release, r.name)):
            s = _first(r)
            pred = slow_release_jerk(r.plant_params, 1, r.t_release, r.torque)
            dev = s["peak_jerk"] / pred - 1
            good = INV10_LOW <= dev <= INV10_HIGH
            ok &= good
            lines.append(
                f"{r.name} (t_release {1e3 * r.t_release:g} ms): 1→2 peak jerk "
                f"{s['peak_jerk']:.1f} vs predicted {pred:.1f} m/s³ ({100 * dev:+.1f} %)"
            )
        out.append(Check("10 slow releases: peak jerk ≈ 2.17·T0·i_A/(t_D r_t M_eff), −5 %/+30 %",
                         ok, "; ".join(lines)))  # fmt: skip
    else:
        out.append(Check("10 slow-release peak jerk", None, "no 1→2 run with t_release ≥ 0.2 s"))

    # 11: monotone in release duration (the release experiment; else the figures' 1→2)
    series = release if len(release) >= 2 else figures
    pts = [(r.t_release, _first(r)["peak_jerk"]) for r in series if _first(r)]
    if len(pts) >= 2:
        ok = all(b[1] < a[1] for a, b in itertools.pairwise(pts))
        detail = ", ".join(f"{1e3 * t:g} ms → {j:.1f}" for t, j in pts)
        out.append(Check("11 peak jerk strictly decreases as release/reinstatement grows",
                         ok, f"1→2 peak jerk [m/s³]: {detail}"))  # fmt: skip
    else:
        out.append(Check("11 monotone peak jerk", None, "fewer than two release durations"))

    # 12: speed phase only moves the shift time (net of the teeth's alignment: the second
    # bump and a block last 0 to tens of ms depending on where the teeth meet, PHYSICS.md §7)
    pts = [(r.t_speed, _first(r)) for r in speed if _first(r)]
    if len(pts) >= 2:
        t_ref, s_ref = pts[len(pts) // 2]
        lines, ok = [], True
        for t, s in pts:
            dj = s["peak_jerk"] / s_ref["peak_jerk"] - 1
            dt = (net_duration(s) - net_duration(s_ref)) - (t - t_ref)
            good = abs(dj) < INV12_JERK_REL and abs(dt) <= INV12_TIME_ABS
            ok &= good
            lines.append(
                f"t_speed {1e3 * t:g} ms: jerk {s['peak_jerk']:.2f} m/s³ ({100 * dj:+.2f} %), "
                f"duration {s['duration']:.3f} s, {1e3 * _alignment(s):.1f} ms of it the teeth's "
                f"alignment (off the expected shift by {1e3 * dt:+.1f} ms)"
            )
        out.append(Check("12 speed-phase duration: jerk within 1 %, shift time net of the "
                         "teeth's alignment moves by the change ± 20 ms", ok,
                         "; ".join(lines)))  # fmt: skip
    else:
        out.append(Check("12 speed phase", None, "fewer than two speed-phase durations"))

    # 13: magnitude at t_D = 0.4 s (all three stages)
    td400 = [r for r in figures if math.isclose(r.t_release, 0.4) and _first(r)]
    if td400:
        j = _first(td400[0])["peak_jerk"]
        ok = INV13_RANGE[0] <= j <= INV13_RANGE[1]
        out.append(Check("13 1→2 upshift at t_D = 0.4 s: peak jerk in [15, 60] m/s³ (paper ≈ 30)",
                         ok, f"{td400[0].name}: {j:.1f} m/s³"))  # fmt: skip
    else:
        out.append(Check("13 magnitude at t_D = 0.4 s", None, "no t_D = 0.4 s figure run"))

    # 14: every shift at t_D = 0.2 s under 1 s
    td200 = [
        r
        for r in runs
        if all(math.isclose(x, 0.2) for x in (r.t_release, r.t_speed, r.t_reinstate))
    ]
    shifts = [(r.name, s) for r in td200 for s in r.shifts]
    if shifts:
        longest = max(s["duration"] for _, s in shifts)
        ok = all(s["completed"] and s["duration"] < INV14_MAX for _, s in shifts)
        out.append(
            Check(
                "14 t_D = 0.2 s: every shift completes in under 1 s",
                ok,
                f"{len(shifts)} shifts in {len(td200)} runs, longest {longest:.3f} s",
            )
        )
    else:
        out.append(Check("14 t_D = 0.2 s shift time", None, "no t_D = 0.2 s run"))

    # conclusion 3: synchronizer friction energy
    allshifts = [(r, s) for r in runs for s in r.shifts]
    if allshifts:
        r, s = max(allshifts, key=lambda rs: rs[1]["sync_friction_energy"])
        p = r.plant_params
        bound = sync_energy_bound(p)
        worst_unsync = max(unsynchronized_energy(p, s2) for _, s2 in allshifts)
        out.append(Check(
            "synchronizer friction energy ≤ ½(J1+J2)·(|s*| + w)² (speed-synchronized engagement)",
            s["sync_friction_energy"] <= bound,
            f"largest {s['sync_friction_energy']:.4f} J ({r.name}, {s['from_gear']}→"
            f"{s['to_gear']}); bound {bound:.3f} J; an engagement without speed control would "
            f"have to dissipate up to {worst_unsync:.0f} J",
        ))  # fmt: skip
    return out


def sync_energy_bound(plant_params) -> float:
    """Friction work of the cone when it removes a motor-side slip of at most the edge of the
    controller's stage-3 exit window, |s*| + its half width (the engagement slip s* and
    min(tolerance, s*); s* = 0: the tolerance) (vehicle side ≈ infinitely stiff and heavy):
    ½ (J1+J2) (|s*| + w)²."""
    from camt.controller.parameters import ControllerParameters

    q = ControllerParameters()
    s = q.engage_slip
    w = min(q.sync_slip_tolerance, s) if s > 0 else q.sync_slip_tolerance
    return 0.5 * (plant_params.J1 + plant_params.J2) * (s + w) ** 2


def unsynchronized_energy(plant_params, shift: dict) -> float:
    """½ (J1+J2) Δω²: what the cone would dissipate if it had to make the whole motor speed
    change of this shift (synchronous speed of the old gear → of the new gear) itself."""
    p = plant_params
    if not shift["from_gear"] or not shift["to_gear"]:
        return 0.0
    w = shift.get("_wheel_speed", 0.0)
    dw = abs(p.total_ratio(shift["from_gear"]) - p.total_ratio(shift["to_gear"])) * w
    return 0.5 * (p.J1 + p.J2) * dw * dw


# --- figures ------------------------------------------------------------------------------


def comparison_figure(runs: list[StudyRun], path: Path) -> Path | None:
    """Peak jerk and shift duration against the stage durations. Each shift has its own
    marker and line style, and its points are dodged sideways by a few per cent (noted on
    the axis) so that equal values stay visible; the legends stand right of the panels."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    figures = sorted((r for r in runs if r.kind == "figure"), key=lambda r: r.t_release)
    release = sorted((r for r in runs if r.kind == "release"), key=lambda r: r.t_release)
    speed = sorted((r for r in runs if r.kind == "speed"), key=lambda r: r.t_speed)
    if not (figures or release or speed):
        return None
    fig, ax = plt.subplots(2, 2, figsize=(13, 8.5))
    labels = []
    for r in figures:
        for s in r.shifts:
            lab = f"{s['from_gear']}→{s['to_gear']}"
            if s.get("completed", True) and lab not in labels:
                labels.append(lab)
    markers = "osv^DPX*"
    dodge = 0.03  # the relative sideways shift between neighbouring shifts' points
    for k, lab in enumerate(labels):
        xs, js, ds = [], [], []
        for r in figures:
            s = next((s for s in r.shifts if f"{s['from_gear']}→{s['to_gear']}" == lab), None)
            if s and s.get("completed", True):
                xs.append(1e3 * r.t_release * (1 + dodge * (k - (len(labels) - 1) / 2)))
                js.append(s["peak_jerk"])
                ds.append(s["duration"])
        style = {"marker": markers[k % len(markers)], "ms": 5, "lw": 1.1,
                 "ls": "-" if k < 3 else "--", "label": f"{lab} (t_D, Figs 5–7)"}  # fmt: skip
        ax[0, 0].plot(xs, js, **style)
        ax[0, 1].plot(xs, ds, **style)
    if release:
        pts = [(1e3 * r.t_release, _first(r)) for r in release if _first(r)]
        style = {"color": "k", "marker": "D", "lw": 2.2, "ms": 7, "mfc": "none",
                 "label": "1→2, only t_release = t_reinstate varied"}  # fmt: skip
        ax[0, 0].plot([x for x, _ in pts], [s["peak_jerk"] for _, s in pts], **style)
        ax[0, 1].plot([x for x, _ in pts], [s["duration"] for _, s in pts], **style)
    ref = (release or figures)[0] if (release or figures) else None
    if ref is not None:
        tt = np.linspace(0.1, 0.45, 50)
        pred = [slow_release_jerk(ref.plant_params, 1, t, ref.torque) for t in tt]
        ax[0, 0].plot(1e3 * tt, pred, color="0.35", ls=":", lw=1.6,
                      label="invariant 10 (1→2, slow release)")  # fmt: skip
    ax[0, 0].axhspan(*INV13_RANGE, color="#d9f0d3", alpha=0.5, lw=0,
                     label="15–60 m/s³ (invariant 13)")  # fmt: skip
    ax[0, 0].set_xscale("log")
    ax[0, 0].set_yscale("log")
    ax[0, 0].set_xticks([20, 50, 100, 200, 400])
    ax[0, 0].set_yticks([10, 20, 30, 50, 100, 200])
    for axis in (ax[0, 0].xaxis, ax[0, 0].yaxis):
        axis.set_major_formatter(ScalarFormatter())
        axis.set_minor_formatter(NullFormatter())
    ax[0, 1].set_xscale("log")
    ax[0, 1].set_xticks([20, 50, 100, 200, 400])
    ax[0, 1].xaxis.set_major_formatter(ScalarFormatter())
    ax[0, 1].xaxis.set_minor_formatter(NullFormatter())
    spread = 100 * dodge * (len(labels) - 1) / 2
    xlabel = f"t_D resp. t_release = t_reinstate [ms] (points dodged ±{spread:.1f} %)"
    ax[0, 0].set_xlabel(xlabel)
    ax[0, 0].set_ylabel("peak jerk (shift + settling) [m/s³]")
    ax[0, 0].set_title("peak jerk against torque release / reinstatement duration", fontsize=10)
    ax[0, 1].axhline(INV14_MAX, color="r", lw=0.9, ls=":", label="1 s (invariant 14)")
    ax[0, 1].set_xlabel(xlabel)
    ax[0, 1].set_ylabel("shift duration, request → end of reinstatement [s]")
    ax[0, 1].set_title("shift duration against stage duration", fontsize=10)
    if speed:
        pts = [(r.t_speed, _first(r)) for r in speed if _first(r)]
        xs = [1e3 * t for t, _ in pts]
        ax[1, 0].plot(xs, [s["peak_jerk"] for _, s in pts], "k-D", label="1→2 peak jerk")
        ax[1, 0].plot(xs, [s["peak_jerk_lp10"] for _, s in pts], "-o", color="#0072b2",
                      label="1→2 peak jerk, 10 Hz low-pass")  # fmt: skip
        ax[1, 0].set_ylim(0, 1.3 * max(s["peak_jerk"] for _, s in pts))
        t_ref, s_ref = pts[len(pts) // 2]
        tt = np.array([t for t, _ in pts])
        # the prediction underneath, wide and light, so that the data stay visible on it
        ax[1, 1].plot(xs, s_ref["duration"] + tt - t_ref, color="#d55e00", lw=6, alpha=0.35,
                      label="reference + Δt_speed")  # fmt: skip
        ax[1, 1].plot(xs, [s["duration"] for _, s in pts], "k-D", label="1→2 shift duration")
    ax[1, 0].set_xlabel("t_speed [ms] (t_release = t_reinstate fixed)")
    ax[1, 0].set_ylabel("peak jerk (shift + settling) [m/s³]")
    ax[1, 0].set_title("peak jerk against speed-phase duration", fontsize=10)
    ax[1, 1].set_xlabel("t_speed [ms] (t_release = t_reinstate fixed)")
    ax[1, 1].set_ylabel("shift duration [s]")
    ax[1, 1].set_title("shift duration against speed-phase duration", fontsize=10)
    for a in ax.flat:
        a.grid(True, alpha=0.3, which="both")
    for row in (0, 1):  # one legend per row, right of it (both panels share the entries)
        handles, names = [], []
        for a in ax[row]:
            for h, n in zip(*a.get_legend_handles_labels(), strict=True):
                if n not in names:
                    handles.append(h)
                    names.append(n)
        if handles:
            ax[row, 1].legend(handles, names, loc="upper left", bbox_to_anchor=(1.02, 1.0),
                              fontsize=7.5, frameon=False)  # fmt: skip
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# --- the report ---------------------------------------------------------------------------


def _shift_label(s: dict) -> str:
    return f"{s['from_gear']}→{s['to_gear']}" + (" (fault)" if s["fault"] else "")


def _cell(x, fmt: str) -> str:
    """A number for a table cell; a figure that was not computed (None) as a dash."""
    return "–" if x is None else format(x, fmt)


def metrics_table(run: StudyRun) -> list[str]:
    stages = [n for c, n in STAGE_NAMES.items() if c > 0]
    head = ["shift", "start [s]", "duration [s]", *(f"{n} [ms]" for n in stages),
            "settling [s]", "peak jerk [m/s³]", "peak in", "jerk 10 Hz [m/s³]", "a min [m/s²]",
            "a max [m/s²]", "a_w rms [m/s²]", "VDV [m/s^1.75]", "torque hole [N·s]",
            "sync energy [J]", "second bump [ms]", "blocked [ms]", "impact energy [J]",
            "dog slip at contact [rad/s]", "limits"]  # fmt: skip
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for s in run.shifts:
        limits = ", ".join(
            n for n, f in (("V", s["voltage_limit_hit"]), ("I", s["current_limit_hit"])) if f
        )
        row = [
            _shift_label(s) + ("" if s["completed"] else f" ({s.get('outcome', 'incomplete')})"),
            _cell(s["t_start"], ".3f"),
            _cell(s["duration"], ".3f"),
            *(f"{1e3 * s['stages'].get(n, 0.0):.0f}" for n in stages),
            _cell(s.get("settling_time"), ".3f"),
            _cell(s["peak_jerk"], ".1f"),
            s.get("_peak_stage", "?"),
            _cell(s["peak_jerk_lp10"], ".1f"),
            _cell(s["min_acceleration"], ".2f"),
            _cell(s["max_acceleration"], ".2f"),
            _cell(s.get("a_w_rms"), ".3f"),
            _cell(s.get("vdv"), ".3f"),
            _cell(s["torque_hole_impulse"], ".0f"),
            _cell(s["sync_friction_energy"], ".2e"),
            _cell(
                None if s.get("second_bump_time") is None else 1e3 * s["second_bump_time"], ".1f"
            ),
            _cell(None if s.get("blocked_time") is None else 1e3 * s["blocked_time"], ".1f"),
            _cell(s.get("impact_energy"), ".2e"),
            _cell(s.get("dog_contact_slip"), ".3f"),
            limits or "–",
        ]
        lines.append("| " + " | ".join(row) + " |")
    return lines


def _ms(x) -> str:
    return _cell(None if x is None else 1e3 * x, ".1f")


def engagement_table(runs: list[StudyRun]) -> list[str]:
    """Per shift of every run: the engagement figures of the force model (PHYSICS.md §8)."""
    head = ["scenario", "shift", "disengage [ms]", "second bump [ms]", "blocked [ms]",
            "impact energy [J]", "dog slip at contact [rad/s]", "sync energy [J]"]  # fmt: skip
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in runs:
        for s in r.shifts:
            lines.append("| " + " | ".join([
                r.name, _shift_label(s), _ms(s["stages"].get("disengage")),
                _ms(s.get("second_bump_time")), _ms(s.get("blocked_time")),
                _cell(s.get("impact_energy"), ".2e"), _cell(s.get("dog_contact_slip"), ".2f"),
                _cell(s.get("sync_friction_energy"), ".2e"),
            ]) + " |")  # fmt: skip
    return lines


def change_table(runs: list[StudyRun]) -> list[str]:
    """Per shift: the kinematic model's figures → the force model's (same scenario)."""
    head = ["scenario", "shift", "duration [s]", "disengage [ms]", "peak jerk [m/s³]",
            "peak in", "torque hole [N·s]"]  # fmt: skip
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in runs:
        if not r.kinematic:
            continue
        for s, k in zip(r.shifts, r.kinematic, strict=False):
            lines.append("| " + " | ".join([
                r.name, _shift_label(s),
                f"{_cell(k['duration'], '.3f')} → {_cell(s['duration'], '.3f')}",
                f"{_ms(k['stages'].get('disengage'))} → {_ms(s['stages'].get('disengage'))}",
                f"{_cell(k['peak_jerk'], '.1f')} → {_cell(s['peak_jerk'], '.1f')}",
                s.get("_peak_stage", "?"),
                f"{_cell(k['torque_hole_impulse'], '.0f')} → "
                f"{_cell(s['torque_hole_impulse'], '.0f')}",
            ]) + " |")  # fmt: skip
    return lines


def td_table(figures: list[StudyRun]) -> list[str]:
    """Peak jerk and shift duration per shift (rows) for each t_D (columns)."""
    if not figures:
        return []
    head = ["shift"]
    for r in figures:
        head += [
            f"jerk @ {1e3 * r.t_release:g} ms [m/s³]",
            f"duration @ {1e3 * r.t_release:g} ms [s]",
        ]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    n = max(len(r.shifts) for r in figures)
    for k in range(n):
        label = next((_shift_label(r.shifts[k]) for r in figures if k < len(r.shifts)), "?")
        row = [label]
        for r in figures:
            s = r.shifts[k] if k < len(r.shifts) else None
            row += [f"{s['peak_jerk']:.1f}", f"{s['duration']:.3f}"] if s else ["–", "–"]
        lines.append("| " + " | ".join(row) + " |")
    return lines


def _verdict(c: Check) -> str:
    return {True: "holds", False: "**does not hold**", None: "not checked"}[c.ok]


def conclusions(runs: list[StudyRun], found: list[Check]) -> list[str]:
    by = {c.name.split()[0]: c for c in found}
    figures = sorted((r for r in runs if r.kind == "figure"), key=lambda r: r.t_release)
    release = sorted((r for r in runs if r.kind == "release"), key=lambda r: r.t_release)
    speed = sorted((r for r in runs if r.kind == "speed"), key=lambda r: r.t_speed)
    out = ["## The paper's conclusions, on this model", ""]

    # conclusion 1
    out += [
        "### 1. The duration of torque release and reinstatement governs peak acceleration "
        "and jerk",
        "",
    ]
    series = release or figures
    pts = [(r.t_release, _first(r)) for r in series if _first(r)]
    if pts:
        txt = ", ".join(f"{s['peak_jerk']:.1f} m/s³ at {1e3 * t:g} ms" for t, s in pts)
        acc = ", ".join(f"{s['min_acceleration']:.2f} m/s²" for _, s in pts)
        out.append(
            f"**Shown.** 1→2 upshift at {series[0].torque:g} N·m: peak jerk {txt} "
            f"(invariant 11 {_verdict(by['11'])}); the deepest deceleration in the torque hole "
            f"is {acc} for the same durations. For slow releases the peak jerk follows the "
            "rigid-driveline estimate 2.17·T0·i_A/(t_D·r_t·M_eff) — the steepest slope of the "
            "bump profile ψ is 2.17/t_D, and the released torque decelerates the whole "
            f"vehicle-plus-driveline inertia (invariant 10 {_verdict(by['10'])}: "
            f"{by['10'].detail})." + _fast_release(series)
        )
    if figures:
        td400 = [r for r in figures if math.isclose(r.t_release, 0.4)]
        if td400 and _first(td400[0]):
            j = _first(td400[0])["peak_jerk"]
            out += [
                "",
                f"The paper gives ≈ 30 m/s³ at t_D = 400 ms; this model gives {j:.1f} m/s³ for "
                f"the 1→2 upshift (invariant 13 {_verdict(by['13'])}) and less in the higher "
                "gears (the same torque through a smaller ratio). " + _peak_stages(figures),
            ]
    out += [
        "",
        "**Differs / why.** The magnitudes depend on the vehicle and driveline parameters: the "
        "paper's Table 1 is lost, and PHYSICS.md §4 supplies engineering estimates [E] (mass, "
        "ratios, inertias, stiffnesses) — agreement with the paper's ≈ 30 m/s³ is a plausibility "
        "check on those estimates, not a reproduction." + _fast_disengage(figures),
        "",
    ]

    # conclusion 2
    out += [
        "### 2. The speed-phase duration only changes the gear-change time, not its quality",
        "",
    ]
    if speed:
        out.append(
            f"**Shown** (invariant 12 {_verdict(by['12'])}): {by['12'].detail}. During the "
            "speed phase the transmission is in neutral, so the motor's speed profile does not "
            "reach the wheels; the vehicle only feels the road load, and the peak jerk is set "
            "in the release and reinstatement stages."
        )
        holes = ", ".join(
            f"{_first(r)['torque_hole_impulse']:.0f} N·s at {1e3 * r.t_speed:g} ms"
            for r in speed
            if _first(r)
        )
        out += [
            "",
            "**Differs / nuance.** Jerk and acceleration peaks are unchanged, but a longer "
            "speed phase is a longer torque hole: the tractive impulse lost against the "
            f"demand grows ({holes}), which a driver feels as a longer loss of acceleration "
            "(the paper's 'longer periods of vehicle deceleration' at t_D = 400 ms). "
            "The speed phase cannot be made arbitrarily short either: the speed loop "
            "(ω_s = 150 rad/s) must bring the slip into the engagement window "
            f"(stage 3 lasted {_speed_sync_times(runs)}), and the motor's voltage and current "
            f"limits bound how fast the rotor can change speed ({_limits(runs)}). With the "
            "engagement teeth modelled the gear-change time also carries their alignment — "
            "the second bump and any block, "
            + ", ".join(
                f"{1e3 * _alignment(_first(r)):.1f} ms at {1e3 * r.t_speed:g} ms"
                for r in speed
                if _first(r)
            )
            + " — set by where the teeth happen to meet, not by the speed phase: invariant 12 "
            "compares the shift times net of it.",
        ]
    else:
        out.append("Not checked: no speed-phase experiment in this report.")
    out.append("")

    # conclusion 3
    out += [
        "### 3. Motor speed control can minimise the speed phase; friction elements may be "
        "removable",
        "",
    ]
    sync = next((c for c in found if c.name.startswith("synchronizer")), None)
    if sync:
        out.append(
            f"**Shown** ({_verdict(sync)}): {sync.detail}. The motor's speed loop brings the "
            "slip into the stage-3 exit window before the sleeve reaches the cone, so the "
            "cone has (almost) nothing left to do: its work is bounded by ½(J1+J2)·(|s*| + w)² "
            "(s* the engagement slip, w the window's half width), orders of magnitude below "
            "the kinetic-energy change the speed phase makes."
        )
    out += [
        "",
        "**Differs / caveat.** Unlike the paper, the force engagement model (PHYSICS.md §7) "
        "has dog-tooth angles: blocking on the flat tips, indexing on the chamfers, the "
        "flank impact. " + _engagement_summary(runs) + " The model has no speed-sensor "
        "noise or delay beyond one communication step, and the engagement slip window is a "
        "controller choice (`engage_slip`, `sync_slip_tolerance`). Removing the cone is "
        "therefore supported only as far as the motor can hold the slip that small in a real "
        "vehicle: the simulation shows that the friction work is negligible and that the "
        "teeth engage without a fault here, not that a dog clutch alone engages reliably.",
        "",
    ]
    return out


def _peak_stages(figures: list[StudyRun]) -> str:
    def stages(up: bool) -> set:
        return {
            s.get("_peak_stage", "?")
            for r in figures
            for s in r.shifts
            if (s["to_gear"] > s["from_gear"]) == up
        }

    ups, downs = stages(True), stages(False)
    text = (
        f"In Figures 5–7 the upshifts' peak jerk occurs in the {' / '.join(sorted(ups))} "
        f"stage, the downshifts' in the {' / '.join(sorted(downs))} stage"
    )
    if downs == {"reinstate"}:
        text += (
            ": a downshift's peak comes when the torque returns through the lower, "
            "higher-ratio target gear, so it matches the upshift between the same two gears "
            "(invariant 10 with i_A describes the release only)"
        )
    return text + "."


def _fast_release(series: list[StudyRun]) -> str:
    fast = [r for r in series if r.t_release < 0.1 and _first(r)]
    if not fast:
        return ""
    r = fast[0]
    pred = slow_release_jerk(r.plant_params, 1, r.t_release, r.torque)
    return (
        f" At t_release = {1e3 * r.t_release:g} ms the estimate gives {pred:.0f} m/s³ but the "
        f"model {_first(r)['peak_jerk']:.0f} m/s³: a release this fast is shorter than the "
        "period of the driveline's shuffle mode (5.8 Hz in gear 1, PHYSICS.md §4), the "
        "driveline's compliance filters the step and rings, and jerk no longer scales with "
        "1/t_D — shortening the release further buys little time and much oscillation."
    )


def _fast_disengage(figures: list[StudyRun]) -> str:
    fast = [r for r in figures if r.t_release < 0.1]
    if not fast:
        return ""
    r = fast[0]
    now = [s["stages"].get("disengage", 0.0) for s in r.shifts]
    then = [s["stages"].get("disengage", 0.0) for s in (r.kinematic or [])]
    text = (
        f" At t_D = {1e3 * r.t_release:g} ms the disengage stage takes "
        f"{1e3 * min(now):.0f}–{1e3 * max(now):.0f} ms here: with the force engagement model "
        "the sleeve leaves the dog teeth under load, once the controller's estimate of the "
        "dog torque is below `disengage_torque` (the pull-out itself needs only |λ| below "
        "F r/(μ_dog + tan β) ≈ 148 N·m)"
    )
    if then:
        text += (
            f"; the kinematic model, which holds the sleeve while |λ| > 5 N·m and so waits "
            f"for a zero crossing of the ringing hub torque, took "
            f"{1e3 * min(then):.0f}–{1e3 * max(then):.0f} ms"
        )
    return text + "."


def _engagement_summary(runs: list[StudyRun]) -> str:
    shifts = [s for r in runs for s in r.shifts if s.get("completed")]
    if not shifts or all(s.get("blocked_time") is None for s in shifts):
        return "These runs carry no engagement figures (a plant without the optional outputs)."

    def top(name):
        vals = [s[name] for s in shifts if s.get(name) is not None]
        return max(vals) if vals else None

    blocked = [s for s in shifts if (s.get("blocked_time") or 0.0) > 0.0]
    faults = sum(1 for r in runs for s in r.shifts if s.get("fault"))
    slip, energy, bump = top("dog_contact_slip"), top("impact_energy"), top("second_bump_time")
    return (
        f"Over these {len(shifts)} shifts the teeth met on a flat tip in {len(blocked)} of them "
        f"(blocked up to {1e3 * (top('blocked_time') or 0.0):.1f} ms), the chamfers indexed "
        f"for up to {1e3 * (bump or 0.0):.1f} ms (the second bump), the flanks met with up to "
        f"{_cell(slip, '.2f')} rad/s and dissipated up to {_cell(energy, '.2e')} J in the "
        f"impact; {faults} shift{'s' if faults != 1 else ''} ended in a fault."
    )


def _speed_sync_times(runs: list[StudyRun]) -> str:
    fast = [r for r in runs if r.t_speed < 0.05]
    vals = [s["stages"].get("speed_sync", 0.0) for r in fast for s in r.shifts]
    if not vals:
        return "as long as its profile in every run here"
    return (
        f"{1e3 * min(vals):.0f}–{1e3 * max(vals):.0f} ms for a {1e3 * fast[0].t_speed:g} ms profile"
    )


def _limits(runs: list[StudyRun]) -> str:
    hit = [
        f"{r.name} {s['from_gear']}→{s['to_gear']}"
        for r in runs
        for s in r.shifts
        if s["voltage_limit_hit"] or s["current_limit_hit"]
    ]
    return "reached in " + ", ".join(hit) if hit else "not reached in any run here"


def write_readme(runs: list[StudyRun], found: list[Check], out_dir: Path, backend: str,
                 comparison: Path | None, wall_s: float) -> Path:  # fmt: skip
    figures = sorted((r for r in runs if r.kind == "figure"), key=lambda r: r.t_release)
    how = (
        "co-simulation of CamtPlant.fmu and ShiftController.fmu"
        if backend == "fmu"
        else "in-process components, no FMI"
    )
    lines = [
        "# Reproducing *Dynamics and Control of Clutchless AMTs* (APVC 2015), Figures 5–7",
        "",
        "Written by `python -m camt.orchestration.studies.paper` (`make paper`), "
        f"backend `{backend}` "
        f"({how}), "
        f"{len(runs)} scenarios in {wall_s:.0f} s. Every scenario's traces, metrics.json and "
        "run.json are in `runs/NAME/`.",
        "",
        "**Parameters.** The paper's parameter table (Table 1) is lost. The plant uses the "
        "engineering estimates of PHYSICS.md §4 ([E]: 1500 kg, r_t = 0.30 m, gears "
        "3.0/2.0/1.4/1.0 × 4.2, …). Trends and magnitudes can be compared with the paper; "
        "its exact curves cannot.",
        "",
        "Every figure is taken over the shift's window (PHYSICS.md §8): from the request to "
        "the end of reinstatement plus the settling, until the 10 Hz low-passed jerk stays "
        "below 5 % of its peak (at least 0.3 s, cut at the next request); 'peak in' names the "
        "stage of the peak ('driving': the settling). Peak jerk is the maximum |jerk| of the "
        "plant's analytic jerk (raw); 'jerk 10 Hz' is the same after a causal 10 Hz low-pass "
        "(what an accelerometer shows, ~22.5 ms lag). a_w rms and VDV are the ISO 2631-1 W_d "
        "comfort figures. The torque hole is the tractive impulse lost against the demand "
        "through the old gear (the new one after the shift). The sync energy is the cone's "
        "exact friction work (the plant's cumulative account).",
        "",
    ]
    if figures:
        lines += ["## Peak jerk and shift duration per shift, per t_D (Figures 5–7)", ""]
        lines += td_table(figures)
        lines.append("")
    if comparison:
        lines += [f"![comparison]({comparison.name})", ""]
    lines += ["## PHYSICS.md §6 invariants on these runs", "", "| check | result | numbers |",
              "|---|---|---|"]  # fmt: skip
    for c in found:
        lines.append(f"| {c.name} | {_verdict(c)} | {c.detail} |")
    lines.append("")
    lines += [
        "## Engagement per shift (force engagement model, PHYSICS.md §7–8)",
        "",
        "Disengage: the time in stage 2 (sleeve pulled to neutral); second bump: the time the "
        "chamfers index the gear into the entry window (`engagement_state` 2); blocked: the "
        "time tooth-on-tooth on the flat tips (state 1); impact energy: ΔE_impact of the flank "
        "impacts; dog slip at contact: |ω2 − i·ω3| just before the first flank impact; sync "
        "energy: the cone's friction work.",
        "",
        *engagement_table(runs),
        "",
    ]
    if any(r.kinematic for r in runs):
        from camt.controller import ControllerParameters

        lines += [
            "## What the force engagement model changed",
            "",
            "The study was first made with the kinematic engagement model (timed servos, the "
            "dog held while |λ| > 5 N·m; PHYSICS.md §3) and without issue 15's controller "
            "policies. Each scenario rerun that way (in-process, `runs_kinematic/NAME/`) "
            "against this report's runs, kinematic → force: the sleeve now leaves the teeth "
            "under load once the estimated dog torque is below `disengage_torque` "
            f"({ControllerParameters().disengage_torque:g} N·m), "
            "the anti-jerk damps the shuffle mode while driving and in reinstatement (a stage "
            "2 that still holds the gear lets the shafts unwind undamped unless "
            "`disengage_damping` is on), stage 3 ends at a small slip of the demand's sign, "
            "and the teeth index, block and impact instead of meshing on a timed profile.",
            "",
            *change_table(runs),
            "",
        ]
    lines += conclusions(runs, found)
    lines += ["## Scenarios", ""]
    order = {"figure": 0, "release": 1, "speed": 2, "other": 3}
    for r in sorted(runs, key=lambda r: (order[r.kind], r.figure or 0, r.t_release, r.t_speed)):
        title = f"Figure {r.figure}: " if r.figure else ""
        lines += [
            f"### {title}{r.name}",
            "",
            f"t_release {1e3 * r.t_release:g} ms, t_speed {1e3 * r.t_speed:g} ms, t_reinstate "
            f"{1e3 * r.t_reinstate:g} ms, {r.torque:g} N·m; {r.steps} steps in {r.wall_s:.1f} s"
            + ("" if r.exit_code == 0 else f"; **run failed**: {r.error or r.failures}"),
            "",
            *metrics_table(r),
            "",
            f"![{r.name}]({r.png.name})",
            "",
        ]
    path = out_dir / "README.md"
    path.write_text("\n".join(lines))
    return path


def build_report(paths: list[Path], out_dir: Path, backend: str = "fmu") -> tuple[int, list]:
    """Run every scenario in `paths`, write the report into `out_dir`; (exit code, runs)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    runs = []
    for k, p in enumerate(paths, 1):
        run = run_one(Path(p), out_dir, backend, f"[{k}/{len(paths)}]")
        runs.append(run)
    found = checks(runs)
    comparison = comparison_figure(runs, out_dir / "comparison.png")
    readme = write_readme(runs, found, out_dir, backend, comparison, time.perf_counter() - t0)
    print(f"wrote {readme} ({time.perf_counter() - t0:.0f} s)")
    for c in found:
        print(f"  {_verdict(c):>18}: {c.name}")
    failed = any(r.exit_code for r in runs) or any(c.ok is False for c in found)
    return (1 if failed else 0), runs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m camt.orchestration.studies.paper", description=__doc__
    )
    ap.add_argument("scenarios", nargs="*", type=Path, help="default: scenarios/paper_*.yaml")
    ap.add_argument("--out", type=Path, default=Path("report"))
    ap.add_argument("--backend", choices=("fmu", "monolithic"), default="fmu")
    args = ap.parse_args(argv)
    try:
        code, _ = build_report(args.scenarios or DEFAULT_SCENARIOS, args.out, args.backend)
    except ScenarioError as exc:
        print(f"paper: {exc}", file=sys.stderr)
        return 2
    return code


if __name__ == "__main__":
    from camt.orchestration.cosim.slaves import exit_process

    exit_process(main())
