"""The run plot: the paper's layout (Figures 5–7) — (a) system speeds, (b) acceleration,
(c) jerk — and, under it by default, (d) the torques (motor torque, the controller's torque
reference, the dog-teeth torque) and (e) a strip with the engaged gear, the gear selected and
the sleeve travel, so that the torque hole is read off torques rather than inferred from the
acceleration. `layout="paper"` draws only (a)–(c).

Shift stages are shaded in five colours of distinct hue (colour-blind safe, Okabe–Ito), with
a legend under the figure; every legend stands outside the data, right of its panel. The
10 Hz low-pass of the jerk is causal (what an accelerometer shows) and lags the raw jerk by
its group delay, ≈ 22.5 ms (camt.orchestration.metrics.shift.LOWPASS_LAG): noted in its label.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from camt.orchestration.metrics.shift import LOWPASS_LAG, STAGE_NAMES, lowpass_10hz

# Okabe–Ito hues, lightened for a background: orange, vermillion, sky blue, bluish green,
# reddish purple; grey for a fault
_COLORS = {1: "#f7c873", 2: "#f0a58c", 3: "#a6d4f2", 4: "#8fd6bd", 5: "#dcb0cf", -1: "#d4d4d4"}
_LEGEND = {"loc": "upper left", "bbox_to_anchor": (1.01, 1.0), "fontsize": 7, "frameon": False}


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


def _has(columns: dict, name: str) -> bool:
    col = columns.get(name)
    return col is not None and bool(np.isfinite(col).any())


def speeds_accel_jerk(
    columns: dict, plant_params, path: Path, title: str, layout: str = "full"
) -> Path:
    """Draw the run plot of trace `columns` into `path` (PNG). `layout`: "full" (five
    panels) or "paper" (the paper's three)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    if layout not in ("full", "paper"):
        raise ValueError(f"layout: 'full' or 'paper', got {layout!r}")
    t = columns["time"]
    stage = np.nan_to_num(columns["shift_stage"]).astype(int)
    full = layout == "full"
    heights = [3, 2, 2, 2, 1.2] if full else [3, 2, 2]
    fig, ax = plt.subplots(
        len(heights), 1, figsize=(11.5, 12.5 if full else 8.5), sharex=True,
        gridspec_kw={"height_ratios": heights},
    )  # fmt: skip
    ax[0].plot(t, columns["motor_speed"], color="k", label="motor ω1", lw=1.2)
    wheel = columns["wheel_speed"]
    for g in range(1, plant_params.n_gears + 1):
        ax[0].plot(t, plant_params.total_ratio(g) * wheel, lw=0.8, ls="--",
                   label=f"synchronous, gear {g}")  # fmt: skip
    ax[0].set_ylabel("speed at the motor [rad/s]")
    ax[0].set_title("(a) system speeds", loc="left", fontsize=10)
    ax[1].plot(t, columns["vehicle_acceleration"], color="k", lw=1.0, label="vehicle")
    ax[1].set_ylabel("acceleration [m/s²]")
    ax[1].set_title("(b) vehicle longitudinal acceleration", loc="left", fontsize=10)
    ax[2].plot(t, columns["vehicle_jerk"], lw=0.7, color="0.45", label="raw (analytic)")
    ax[2].plot(t, lowpass_10hz(t, columns["vehicle_jerk"]), lw=1.3, color="#0072b2",
               label=f"10 Hz low-pass (causal,\nlags ≈ {1e3 * LOWPASS_LAG:.1f} ms)")  # fmt: skip
    ax[2].set_ylabel("jerk [m/s³]")
    ax[2].set_title("(c) vehicle longitudinal jerk", loc="left", fontsize=10)
    if full:
        _torques(ax[3], columns)
        _gear_strip(ax[4], columns, plant_params)
    ax[-1].set_xlabel("time [s]")
    for k, a in enumerate(ax):
        _shade(a, t, stage)
        a.grid(True, alpha=0.3)
        if a.get_legend_handles_labels()[0] and not (full and k == 4):  # (e) has its own
            a.legend(**_LEGEND)
    present = sorted({int(s) for s in np.unique(stage)} - {0}, key=lambda c: (c < 0, c))
    handles = [Patch(color=_COLORS[c], label=f"{c}: {STAGE_NAMES[c]}" if c > 0 else "fault")
               for c in present]  # fmt: skip
    if handles:
        fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8,
                   title="shift stage (shaded)", title_fontsize=8, frameon=False)  # fmt: skip
    fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0.04 if handles else 0, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _torques(ax, columns: dict) -> None:
    t = columns["time"]
    ax.plot(t, columns["motor_torque"], color="k", lw=1.1, label="motor torque KT·I")
    missing = []
    for name, style, label in (
        ("torque_reference", {"color": "#d55e00", "ls": "--", "lw": 1.0}, "torque reference"),
        ("dog_torque", {"color": "#009e73", "lw": 0.9}, "dog-teeth torque λ"),
    ):
        if _has(columns, name):
            ax.plot(t, columns[name], label=label, **style)
        else:
            missing.append(name)
    ax.set_ylabel("torque [N·m]")
    note = f" ({', '.join(missing)}: absent)" if missing else ""
    ax.set_title(f"(d) torques: motor, its reference, dog teeth{note}", loc="left", fontsize=10)


def _gear_strip(ax, columns: dict, plant_params) -> None:
    t = columns["time"]
    ax.step(t, columns["engaged_gear"], where="post", color="k", lw=1.2, label="engaged gear")
    ax.step(t, columns["gear_select"], where="post", color="#cc79a7", lw=0.9, ls="--",
            label="gear selected")  # fmt: skip
    ax.set_ylim(-0.3, plant_params.n_gears + 0.3)
    ax.set_yticks(range(plant_params.n_gears + 1))
    ax.set_ylabel("gear")
    ax.set_title("(e) gears and sleeve", loc="left", fontsize=10)
    right = ax.twinx()
    right.plot(t, 1e3 * columns["sleeve_position"], color="#0072b2", lw=0.9,
               label="sleeve travel")  # fmt: skip
    right.set_ylabel("sleeve [mm]", color="#0072b2")
    right.set_ylim(-0.5, 1e3 * plant_params.sleeve_travel + 0.5)
    lines, labels = ax.get_legend_handles_labels()
    more, more_labels = right.get_legend_handles_labels()
    ax.legend(lines + more, labels + more_labels, **{**_LEGEND, "bbox_to_anchor": (1.07, 1.0)})
