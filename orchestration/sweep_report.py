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

import numpy as np

from .sweep import Sweep, read_results


def _float(text: str) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        return math.nan


def pareto_front(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Indices of the non-dominated points when minimizing both x and y (sorted by x)."""
    order = np.lexsort((y, x))
    front = []
    best = math.inf
    for i in order:
        if y[i] < best:
            front.append(i)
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


def plot_pareto(sweep: Sweep, a: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = a["ok"]
    params = list(sweep.addresses)
    ncol = min(len(params), 3)
    nrow = math.ceil(len(params) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(5.2 * ncol, 4.2 * nrow), squeeze=False)
    x = np.array([_float(r[sweep.pareto_x]) for r in ok])
    y = np.array([_float(r[sweep.pareto_y]) for r in ok])
    feas = np.array([r["feasible"] == "true" for r in ok])
    fx = [_float(r[sweep.pareto_x]) for r in a["front"]]
    fy = [_float(r[sweep.pareto_y]) for r in a["front"]]
    for k, address in enumerate(params):
        ax = axes[k // ncol][k % ncol]
        c = _param_column(sweep, address, ok)
        sc = ax.scatter(x[feas], y[feas], c=c[feas], cmap="viridis", s=28,
                        vmin=np.nanmin(c), vmax=np.nanmax(c), label="feasible")  # fmt: skip
        if (~feas).any():
            ax.scatter(x[~feas], y[~feas], c=c[~feas], cmap="viridis", s=28, marker="x",
                       vmin=np.nanmin(c), vmax=np.nanmax(c), label="infeasible")  # fmt: skip
        if fx:
            ax.step(fx, fy, where="post", color="tab:red", lw=1.2, label="Pareto front")
            ax.scatter(fx, fy, facecolors="none", edgecolors="tab:red", s=70)
        for cst in sweep.constraints:
            for bound in (cst.minimum, cst.maximum):
                if bound is None:
                    continue
                if cst.metric == sweep.pareto_y:
                    ax.axhline(bound, color="grey", ls="--", lw=0.8)
                elif cst.metric == sweep.pareto_x:
                    ax.axvline(bound, color="grey", ls="--", lw=0.8)
        cb = fig.colorbar(sc, ax=ax)
        cb.set_label(address)
        p = next(q for q in sweep.parameters if q.address == address)
        if not p.numeric:
            cb.set_ticks(range(len(p.values)))
            cb.set_ticklabels([f"{g0}→{g1}" for g0, g1 in p.values])
        ax.set_xlabel(f"{sweep.pareto_x} [s]" if sweep.pareto_x == "duration" else sweep.pareto_x)
        ax.set_ylabel(f"{sweep.pareto_y} [m/s³]" if "jerk" in sweep.pareto_y else sweep.pareto_y)
        ax.grid(alpha=0.3)
        if k == 0:
            ax.legend(fontsize=8)
    for k in range(len(params), nrow * ncol):
        axes[k // ncol][k % ncol].set_visible(False)
    fig.suptitle(f"{sweep.name}: {len(ok)} points, {len(a['front'])} Pareto-optimal")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
