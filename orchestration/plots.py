"""Plots in the paper's layout (Figures 5–7): (a) system speeds, (b) acceleration, (c) jerk."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .metrics import STAGE_NAMES, lowpass_10hz

_COLORS = {1: "#fde0c5", 2: "#facba6", 3: "#c6dbef", 4: "#d9f0d3", 5: "#e5d8f0", -1: "#f4a582"}


def _shade(ax, t, stage):
    k, n = 0, len(t)
    while k < n:
        code = stage[k]
        j = k
        while j < n and stage[j] == code:
            j += 1
        if code != 0:
            ax.axvspan(t[k], t[min(j, n - 1)], color=_COLORS.get(code, "#eeeeee"), lw=0, zorder=0)
        k = j


def speeds_accel_jerk(columns: dict, plant_params, path: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    t = columns["time"]
    stage = columns["shift_stage"].astype(int)
    fig, ax = plt.subplots(3, 1, figsize=(10, 8.5), sharex=True)
    ax[0].plot(t, columns["motor_speed"], label="motor ω1", lw=1.2)
    wheel = columns["wheel_speed"]
    for g in range(1, plant_params.n_gears + 1):
        ax[0].plot(t, plant_params.total_ratio(g) * wheel, lw=0.7, ls="--",
                   label=f"synchronous, gear {g}")  # fmt: skip
    ax[0].set_ylabel("speed at the motor [rad/s]")
    ax[0].legend(loc="upper right", fontsize=7, ncol=2)
    ax[0].set_title("(a) system speeds")
    ax[1].plot(t, columns["vehicle_acceleration"], lw=1.0)
    ax[1].set_ylabel("acceleration [m/s²]")
    ax[1].set_title("(b) vehicle longitudinal acceleration")
    ax[2].plot(t, columns["vehicle_jerk"], lw=0.8, label="raw")
    ax[2].plot(t, lowpass_10hz(t, columns["vehicle_jerk"]), lw=1.2, label="10 Hz low-pass")
    ax[2].set_ylabel("jerk [m/s³]")
    ax[2].set_xlabel("time [s]")
    ax[2].set_title("(c) vehicle longitudinal jerk")
    ax[2].legend(loc="upper right", fontsize=7)
    for a in ax:
        _shade(a, t, stage)
        a.grid(True, alpha=0.3)
    present = sorted({int(s) for s in np.unique(stage)} - {0})
    handles = [Patch(color=_COLORS[c], label=STAGE_NAMES[c]) for c in present]
    if handles:
        fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8)
    fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
