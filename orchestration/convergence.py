"""`camt convergence SCENARIO`: co-simulation at h, h/2, h/4 against a fine reference.

The co-simulation (the FMUs, the scenario's coupling) runs at h, h/2, h/4; the reference is
the monolithic backend at h/16 (or `--fine`). Errors are the maximum absolute deviation on
the coarse grid t = k·h, per signal; the observed order is log2(e(h)/e(h/2)) and
log2(e(h/2)/e(h/4)). The controller is discrete-time at the communication step, so what
converges is the sampled closed loop toward its continuous-time limit: expect order ≈ 1
(one step of loop delay, zero-order hold), with event timing (stage switches on thresholds)
adding O(h) jumps.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from . import master
from .runner import ensure_default_fmus, make_slaves
from .scenario import Scenario

SIGNALS = ("vehicle_speed", "vehicle_acceleration", "vehicle_jerk", "motor_speed", "motor_current")


def _run(scenario: Scenario, h: float, backend: str) -> dict[str, np.ndarray]:
    n = round(scenario.stop_time / h)
    s = dataclasses.replace(scenario, step=h, n_steps=n, record_every=1)
    plant, controller = make_slaves(s, backend)
    result = master.run(s, plant, controller)
    if result.error is not None:
        raise RuntimeError(f"run at h = {h:g} s failed: {result.error}")
    return {name: result.trace[:, k] for k, name in enumerate(master.SIGNALS)}


def study(scenario: Scenario, levels: int = 3, fine: int = 16) -> dict:
    """Errors per signal and level, and the observed orders."""
    ensure_default_fmus(scenario, quiet=True)
    h = scenario.step
    ref = _run(scenario, h / fine, "monolithic")
    steps = [h / 2**k for k in range(levels)]
    errors: dict[str, list[float]] = {s: [] for s in SIGNALS}
    for hk in steps:
        run = _run(scenario, hk, "fmu")
        stride_run = round(h / hk)
        stride_ref = round(h / (h / fine))
        for name in SIGNALS:
            a = run[name][::stride_run]
            b = ref[name][::stride_ref]
            m = min(len(a), len(b))
            errors[name].append(float(np.max(np.abs(a[:m] - b[:m]))))
    orders = {
        name: [
            math.log2(e[k] / e[k + 1]) if e[k + 1] > 0 and e[k] > 0 else math.nan
            for k in range(len(e) - 1)
        ]
        for name, e in errors.items()
    }
    return {"steps": steps, "fine_step": h / fine, "errors": errors, "orders": orders}


def report(result: dict) -> str:
    steps = result["steps"]
    head = f"{'signal':<22}" + "".join(
        f" {'e(h=' + format(h * 1e3, 'g') + 'ms)':>16}" for h in steps
    )
    head += "".join(f" {'order':>7}" for _ in steps[1:])
    lines = [head]
    for name, e in result["errors"].items():
        line = f"{name:<22}" + "".join(f" {x:16.4e}" for x in e)
        line += "".join(f" {o:7.2f}" for o in result["orders"][name])
        lines.append(line)
    return "\n".join(lines)


def plot(result: dict, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5))
    h = np.array(result["steps"])
    for name, e in result["errors"].items():
        ax.loglog(h * 1e3, e, "o-", label=name)
    ax.loglog(h * 1e3, h / h[0] * max(max(e) for e in result["errors"].values()), "k--", lw=0.8,
              label="order 1")  # fmt: skip
    ax.set_xlabel("communication step h [ms]")
    ax.set_ylabel("max |error| vs fine reference (SI units)")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write(result: dict, out: Path, title: str) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "convergence.json").write_text(json.dumps(result, indent=2) + "\n")
    plot(result, out / "convergence.png", title)
