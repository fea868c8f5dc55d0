"""`camt convergence SCENARIO`: the co-simulation's error as the plant's step is refined.

Set-up. The controller is a discrete-time controller: its sample period is part of the
design, not a discretization error (re-discretizing it at each step changes the closed loop
itself, so such a study converges to nothing and shows orders ≈ 0). Here its sample period
is held at H = the scenario's step while the plant's (communication) step is refined:
h = H, H/2, H/4, … — the master steps the controller every k-th plant step with step k·h = H
(camt.orchestration.cosim.master, `controller_every`). The reference is the monolithic backend with
the same controller at H and the plant at H/`fine`. What is left to converge is the
co-simulation and plant error: the road load's first-order hold over a plant step, the
external inputs (grade) sampled at the plant steps, event location (cone lock, mesh) and
the transport of values through FMI.

An order-p error against a reference that has its own (h_ref = H/fine) reads as
log2((h^p − h_ref^p)/((h/2)^p − h_ref^p)), more than p; the report prints these values for
p = 1 and 2 next to the observed ones. Errors are the maximum absolute deviation from the
reference on the controller's grid t = m·H, per signal (SI units); the observed order
between two levels is log2(e(h)/e(h/2)). The plant integrates each mode exactly for held
inputs, so errors at round-off level (≲1e-11 of a signal's scale) mean there is nothing
left to converge: their "order" is noise and is shown as such (`round_off`). With constant
inputs that is what a scenario shows; a grade or demand table (an input held over each
plant step) shows order 1.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from camt.orchestration.cosim import master
from camt.orchestration.running.runner import ensure_default_fmus, make_slaves
from camt.orchestration.scenario.language import Scenario

SIGNALS = ("vehicle_speed", "vehicle_acceleration", "vehicle_jerk", "motor_speed", "motor_current")
#: an error below this fraction of the signal's scale is round-off (no order to read)
ROUND_OFF = 1e-11

SETUP = (
    "controller sample period held at H = {H:g} ms; plant/communication step h = H/k "
    "(controller every k-th plant step); reference: monolithic, plant at H/{fine}; error = "
    "max |deviation| on the grid t = m*H"
)


def _run(scenario: Scenario, h: float, every: int, backend: str) -> dict[str, np.ndarray]:
    n = round(scenario.stop_time / h)
    s = dataclasses.replace(scenario, step=h, n_steps=n, record_every=1, controller_every=every)
    plant, controller = make_slaves(s, backend)
    result = master.run(s, plant, controller)
    if result.error is not None:
        raise RuntimeError(f"run at h = {h:g} s failed: {result.error}")
    return {name: result.trace[::every, k] for k, name in enumerate(master.SIGNALS)}


def study(scenario: Scenario, levels: int = 3, fine: int = 16) -> dict:
    """Errors per signal and level, the observed orders and the set-up."""
    ensure_default_fmus(scenario, quiet=True)
    H = scenario.step
    ref = _run(scenario, H / fine, fine, "monolithic")
    ks = [2**j for j in range(levels)]
    steps = [H / k for k in ks]
    errors: dict[str, list[float]] = {s: [] for s in SIGNALS}
    scales = {name: max(float(np.max(np.abs(ref[name]))), 1e-300) for name in SIGNALS}
    for hk, k in zip(steps, ks, strict=True):
        run = _run(scenario, hk, k, "fmu")
        for name in SIGNALS:
            a, b = run[name], ref[name]
            m = min(len(a), len(b))
            errors[name].append(float(np.max(np.abs(a[:m] - b[:m]))))
    orders, round_off = {}, {}
    for name, e in errors.items():
        floor = ROUND_OFF * scales[name]
        round_off[name] = [x <= floor for x in e]
        orders[name] = [
            math.log2(e[j] / e[j + 1]) if e[j + 1] > floor and e[j] > floor else math.nan
            for j in range(len(e) - 1)
        ]
    # what an error of order p reads as against a reference that has an error of its own:
    # e(h) ∝ h^p − h_ref^p, so log2((h^p − h_ref^p) / ((h/2)^p − h_ref^p))
    h_ref = H / fine
    expected = {
        str(p): [
            math.log2((steps[j] ** p - h_ref**p) / (steps[j + 1] ** p - h_ref**p))
            for j in range(len(steps) - 1)
        ]
        for p in (1, 2)
    }
    return {
        "setup": SETUP.format(H=H * 1e3, fine=fine),
        "expected_orders": expected,
        "controller_period": H,
        "plant_steps": steps,
        "steps": steps,
        "controller_every": ks,
        "fine_step": H / fine,
        "scales": scales,
        "errors": errors,
        "orders": orders,
        "round_off": round_off,
    }


def report(result: dict) -> str:
    steps = result["steps"]
    lines = [result["setup"]]
    head = f"{'signal':<22}" + "".join(
        f" {'e(h=' + format(h * 1e3, 'g') + 'ms)':>16}" for h in steps
    )
    head += "".join(f" {'order':>7}" for _ in steps[1:])
    lines.append(head)
    for name, e in result["errors"].items():
        line = f"{name:<22}" + "".join(f" {x:16.4e}" for x in e)
        line += "".join(
            f" {'r.o.':>7}" if math.isnan(o) else f" {o:7.2f}" for o in result["orders"][name]
        )
        lines.append(line)
    for p, values in result.get("expected_orders", {}).items():
        shown = " ".join(f"{v:.2f}" for v in values)
        lines.append(f"an error of order {p} reads as: {shown} (against this reference)")
    lines.append(
        f"(r.o.: round-off, an error below {ROUND_OFF:g} of the signal's scale: nothing left to "
        "converge)"
    )
    return "\n".join(lines)


def plot(result: dict, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FixedLocator, NullFormatter, NullLocator

    fig, ax = plt.subplots(figsize=(8.5, 5.2))
    h = np.array(result["steps"])
    for name, e in result["errors"].items():
        rel = np.maximum(np.array(e) / result["scales"][name], 1e-17)
        ax.loglog(h * 1e3, rel, "o-", label=name)
    ref = max(max(np.array(e) / result["scales"][n]) for n, e in result["errors"].items())
    for order, style in ((1, "k--"), (2, "k:")):
        ax.loglog(h * 1e3, ref * (h / h[0]) ** order, style, lw=0.8, label=f"order {order}")
    ax.axhline(ROUND_OFF, color="0.5", lw=0.8)
    ax.text(h[0] * 1e3, ROUND_OFF / 1.3, f"round-off level ({ROUND_OFF:g} of the scale)",
            fontsize=8, color="0.4", ha="right", va="top")  # fmt: skip
    ax.xaxis.set_major_locator(FixedLocator(h * 1e3))
    ax.xaxis.set_major_formatter(plt.FuncFormatter(lambda x, _pos: f"{x:g}"))
    ax.xaxis.set_minor_locator(NullLocator())
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("plant (communication) step h [ms]")
    ax.set_ylabel("max |error| / signal's max |value|")
    H = result["controller_period"]
    fine = round(H / result["fine_step"])
    ax.set_title(
        f"{title}\ncontroller sample period fixed at H = {H * 1e3:g} ms; "
        f"reference: monolithic, plant at H/{fine}",
        fontsize=9,
    )
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.01, 0.5))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write(result: dict, out: Path, title: str) -> None:
    from camt.orchestration.metrics.shift import jsonable

    out.mkdir(parents=True, exist_ok=True)
    text = json.dumps(jsonable(result), indent=2, allow_nan=False)
    (out / "convergence.json").write_text(text + "\n")
    plot(result, out / "convergence.png", title)
