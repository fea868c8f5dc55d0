"""What a user looks at after `camt sweep`, from DIR/results.csv (so a resumed sweep's report
covers every point): the Pareto front of the two Pareto metrics (default: peak jerk against
shift duration, both minimized) over the feasible points, as `pareto.png` (one panel per
varied parameter, coloured by it) and `pareto.csv`; the sensitivity of every metric to every
parameter as `sensitivity.csv`; and `summary.md` with both tables.

Sensitivity is Spearman's rank correlation ρ between a parameter and a metric over the points
that ran: the shift metrics depend on the stage durations monotonically but far from linearly
(jerk grows roughly with 1/t²), ranks measure any monotone influence, are free of units and
scales (parameters in seconds, newton-metres and kilograms compare directly) and are not
dominated by a few extreme points; they need no model fit, and on a grid or Latin-hypercube
sample the parameters are (nearly) uncorrelated with each other, so each ρ is that
parameter's own effect. A gear pair enters by its position in the `values` list (an ordinal).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from camt.orchestration.studies.sweep_results import read_results

if TYPE_CHECKING:  # sweep imports this module to write its report: no import back at load
    from camt.orchestration.studies.sweep import Sweep


def _float(text: str) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        return math.nan


#: two values within this relative difference are a tie: neither is a distinct optimum
PARETO_RTOL = 5e-3


def pareto_front(x: np.ndarray, y: np.ndarray, rtol: float = PARETO_RTOL) -> np.ndarray:
    """Indices of the non-dominated points when minimizing both x and y (sorted by x), with
    ties within `rtol` not counted as distinct optima: a point is on the front only if its y
    is lower than every point left of it by more than rtol·|y|, and of two front points
    whose x are within rtol the one with the lower y stays (the other is no real trade-off:
    about as fast and worse)."""
    order = np.lexsort((y, x))
    front: list[int] = []
    best = math.inf
    for i in order:
        if front and not y[i] < best - rtol * abs(best):
            continue
        while front and abs(x[i] - x[front[-1]]) <= rtol * abs(x[front[-1]]):
            front.pop()  # a tie in x with a clearly lower y: this one dominates it
        front.append(int(i))
        best = y[i]
    return np.array(front, dtype=int)


def ranks(a: np.ndarray) -> np.ndarray:
    """Ranks 1..n with ties given their average rank."""
    order = np.argsort(a, kind="mergesort")
    r = np.empty(len(a))
    sorted_a = a[order]
    i = 0
    while i < len(a):
        j = i
        while j + 1 < len(a) and sorted_a[j + 1] == sorted_a[i]:
            j += 1
        r[order[i : j + 1]] = 0.5 * (i + j) + 1.0
        i = j + 1
    return r


def spearman(x: np.ndarray, y: np.ndarray) -> float:
    """Spearman's ρ over the pairs where both are finite (nan if under 3 or one is constant)."""
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if len(x) < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return math.nan
    rx, ry = ranks(x), ranks(y)
    rx -= rx.mean()
    ry -= ry.mean()
    return float((rx @ ry) / math.sqrt((rx @ rx) * (ry @ ry)))


def _param_column(sweep: Sweep, address: str, rows: list[dict]) -> np.ndarray:
    p = next(q for q in sweep.parameters if q.address == address)
    if p.numeric:
        return np.array([_float(r[address]) for r in rows])
    labels = [f"{a}-{b}" for a, b in p.values]
    return np.array([float(labels.index(r[address])) if r[address] in labels else math.nan
                     for r in rows])  # fmt: skip


def analyse(sweep: Sweep, rows: list[dict]) -> dict:
    ok = [r for r in rows if r["status"] == "ok"]
    feasible = [r for r in ok if r["feasible"] == "true"]
    x = np.array([_float(r[sweep.pareto_x]) for r in feasible])
    y = np.array([_float(r[sweep.pareto_y]) for r in feasible])
    finite = np.isfinite(x) & np.isfinite(y)
    idx = np.flatnonzero(finite)
    front = [feasible[idx[i]] for i in pareto_front(x[finite], y[finite])] if len(idx) else []
    sens = {
        p.address: {
            m: spearman(_param_column(sweep, p.address, ok), np.array([_float(r[m]) for r in ok]))
            for m in sweep.metrics
        }
        for p in sweep.parameters
    }
    return {"ok": ok, "feasible": feasible, "front": front, "sensitivity": sens}


def write_report(sweep: Sweep, out: Path) -> dict:
    header, rows = read_results(out / "results.csv")
    a = analyse(sweep, rows)
    with open(out / "pareto.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for r in a["front"]:
            w.writerow([r[c] for c in header])
    with open(out / "sensitivity.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["parameter", *sweep.metrics])
        for p, by_metric in a["sensitivity"].items():
            w.writerow([p, *(f"{by_metric[m]:.4f}" for m in sweep.metrics)])
    (out / "summary.md").write_text(summary_markdown(sweep, rows, a))
    if a["ok"]:
        plot_pareto(sweep, a, out / "pareto.png")
    return a


def _fmt(text: str) -> str:
    v = _float(text)
    return text if math.isnan(v) else f"{v:.4g}"


def summary_markdown(sweep: Sweep, rows: list[dict], a: dict) -> str:
    n_failed = sum(r["status"] == "failed" for r in rows)
    n_timeout = sum(r["status"] == "timeout" for r in rows)
    lines = [
        f"# Sweep `{sweep.name}`",
        "",
        f"{sweep.description}".strip(),
        "",
        f"Base scenario `{sweep.base.path}`; {sweep.method} sample of {len(sweep.points)} "
        f"points" + (f" (seed {sweep.seed})" if sweep.seed is not None else "") + ".",
        f"In results.csv: {len(rows)} points — {len(a['ok'])} ran, {n_failed} failed, "
        f"{n_timeout} timed out; {len(a['feasible'])} feasible"
        + (
            " (" + ", ".join(_constraint_text(c) for c in sweep.constraints) + ")"
            if sweep.constraints
            else ""
        )
        + ".",
        "",
        f"## Pareto-optimal points ({sweep.pareto_y} against {sweep.pareto_x}, both minimized)",
        "",
    ]
    cols = [*sweep.addresses, *sweep.metrics]
    if a["front"]:
        lines.append("| " + " | ".join(cols) + " |")
        lines.append("|" + "---|" * len(cols))
        for r in a["front"]:
            lines.append("| " + " | ".join(_fmt(r[c]) for c in cols) + " |")
    else:
        lines.append("No feasible point.")
    lines += [
        "",
        "## Sensitivity (Spearman rank correlation ρ over the points that ran)",
        "",
        "ρ = +1: the metric rises monotonically with the parameter; −1: falls; 0: no monotone "
        "influence. The strongest parameter per metric is in bold.",
        "",
        "| parameter | " + " | ".join(sweep.metrics) + " |",
        "|---|" + "---|" * len(sweep.metrics),
    ]
    sens = a["sensitivity"]
    strongest = {}
    for m in sweep.metrics:
        vals = {p: abs(sens[p][m]) for p in sens if math.isfinite(sens[p][m])}
        strongest[m] = max(vals, key=vals.get) if vals else None
    for p in sens:
        cells = []
        for m in sweep.metrics:
            v = sens[p][m]
            text = "—" if not math.isfinite(v) else f"{v:+.2f}"
            cells.append(f"**{text}**" if strongest[m] == p else text)
        lines.append(f"| {p} | " + " | ".join(cells) + " |")
    lines.append("")
    for m in sweep.metrics:
        if strongest[m] is not None:
            lines.append(f"- {m}: moved most by {strongest[m]} (ρ = {sens[strongest[m]][m]:+.2f})")
    lines.append("")
    return "\n".join(lines)


def _constraint_text(c) -> str:
    parts = []
    if c.minimum is not None:
        parts.append(f"{c.metric} ≥ {c.minimum:g}")
    if c.maximum is not None:
        parts.append(f"{c.metric} ≤ {c.maximum:g}")
    return " and ".join(parts)


def _label(metric: str) -> str:
    """A metric with its unit (camt.orchestration.metrics.shift.UNITS; stage durations in s)."""
    from camt.orchestration.metrics.shift import UNITS

    unit = "s" if metric.startswith("stage_") else UNITS.get(metric)
    if unit:  # display form of the FMI unit strings
        unit = unit.replace("s3", "s³").replace("s2", "s²").replace("N.", "N·")
    return f"{metric} [{unit}]" if unit else metric


def _parameter_label(address: str) -> str:
    """A sweep parameter's address with its unit (the port declarations, SI)."""
    from camt.controller.ports import PORTS as CONTROLLER_PORTS
    from camt.plant.ports import PORTS as PLANT_PORTS

    units = {"driver.torque_demand": "N.m", "road.grade": "rad",
             "initial.vehicle_speed": "m/s", "initial.motor_torque": "N.m",
             "controller.t_D": "s"}  # fmt: skip
    role, _, name = address.partition(".")
    ports = {"controller": CONTROLLER_PORTS, "plant": PLANT_PORTS}.get(role, ())
    unit = next((p.unit for p in ports if p.name == name), units.get(address))
    if address == "gears":
        return "gear pair (from→to)"
    return f"{address} [{unit}]" if unit else f"{address} [-]"


def plot_pareto(sweep: Sweep, a: dict, path: Path) -> None:
    """`pareto.y` against `pareto.x` per varied parameter (the colour, with its unit), the
    Pareto front of the feasible points, and each constraint's bound; a constraint on a
    metric that is on neither axis gets a panel of its own with that metric on the y axis
    and its bound drawn (e.g. the 10 Hz jerk while the front is over the raw jerk)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = a["ok"]
    params = list(sweep.addresses)
    extra = [c for c in sweep.constraints if c.metric not in (sweep.pareto_x, sweep.pareto_y)]
    extra_metrics = list(dict.fromkeys(c.metric for c in extra))
    panels = [(p, sweep.pareto_y) for p in params] + [(params[0], m) for m in extra_metrics]
    ncol = min(len(panels), 3)
    nrow = math.ceil(len(panels) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(5.6 * ncol, 4.4 * nrow), squeeze=False)
    x = np.array([_float(r[sweep.pareto_x]) for r in ok])
    feas = np.array([r["feasible"] == "true" for r in ok])
    fx = [_float(r[sweep.pareto_x]) for r in a["front"]]
    for k, (address, metric) in enumerate(panels):
        ax = axes[k // ncol][k % ncol]
        y = np.array([_float(r[metric]) for r in ok])
        c = _param_column(sweep, address, ok)
        lim = {"cmap": "viridis", "s": 28, "vmin": np.nanmin(c), "vmax": np.nanmax(c)}
        sc = ax.scatter(x[feas], y[feas], c=c[feas], label="feasible", **lim)
        if (~feas).any():
            ax.scatter(x[~feas], y[~feas], c=c[~feas], marker="x", label="infeasible", **lim)
        if fx and metric == sweep.pareto_y:
            fy = [_float(r[sweep.pareto_y]) for r in a["front"]]
            ax.step(fx, fy, where="post", color="tab:red", lw=1.2,
                    label=f"Pareto front (ties within {100 * PARETO_RTOL:g} % merged)")  # fmt: skip
            ax.scatter(fx, fy, facecolors="none", edgecolors="tab:red", s=70)
        elif fx:  # the front's points in this metric
            fr = [_float(r[metric]) for r in a["front"]]
            ax.scatter(fx, fr, facecolors="none", edgecolors="tab:red", s=70,
                       label="Pareto-optimal points")  # fmt: skip
        for cst in sweep.constraints:
            for bound in (cst.minimum, cst.maximum):
                if bound is None:
                    continue
                what = f"bound: {cst.metric} {'≥' if bound == cst.minimum else '≤'} {bound:g}"
                if cst.metric == metric:
                    ax.axhline(bound, color="k", ls="--", lw=1.0, label=what)
                elif cst.metric == sweep.pareto_x:
                    ax.axvline(bound, color="k", ls="--", lw=1.0, label=what)
        cb = fig.colorbar(sc, ax=ax)
        cb.set_label(_parameter_label(address))
        p = next(q for q in sweep.parameters if q.address == address)
        if not p.numeric:
            cb.set_ticks(range(len(p.values)))
            cb.set_ticklabels([f"{g0}→{g1}" for g0, g1 in p.values])
        ax.set_xlabel(_label(sweep.pareto_x))
        ax.set_ylabel(_label(metric))
        ax.grid(alpha=0.3)
        if k == 0 or metric != sweep.pareto_y:
            ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2,
                      frameon=False)  # fmt: skip
    for k in range(len(panels), nrow * ncol):
        axes[k // ncol][k % ncol].set_visible(False)
    fig.suptitle(f"{sweep.name}: {len(ok)} points, {len(a['front'])} Pareto-optimal "
                 f"({sweep.pareto_y} against {sweep.pareto_x}, both minimized)")  # fmt: skip
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
