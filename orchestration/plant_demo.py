"""`make demo` (until the orchestrator lands): the plant alone through scripted shifts.

Runs the plant at h = 0.1 ms through up-shifts 1→2→3→4 and down-shifts 4→3→2→1 driven by
the small scripted driver of :mod:`plant.scripted_shift` (not the shift controller), and
writes to the output folder:

* `plant_shift.png`: (a) speeds, (b) vehicle acceleration, (c) vehicle jerk — the layout of
  the paper's Figures 5–7;
* `plant_shift.csv`: the trace, one row per millisecond;
* `summary.json`: the event list and the energy account.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

from plant import Plant, PlantParameters, consistent_initial_state
from plant.scripted_shift import ScriptedShifts

H = 1e-4
RECORD_EVERY = 10  # steps (1 ms)
COLUMNS = (
    "time",
    "motor_speed",
    "sync_speed",
    "output_speed",
    "wheel_speed",
    "vehicle_speed",
    "vehicle_acceleration",
    "vehicle_jerk",
    "motor_torque",
    "engaged_gear",
    "sleeve_position",
    "dog_torque",
)


def run(out_dir: Path, gears=(2, 3, 4, 3, 2, 1), interval: float = 0.8) -> dict:
    p = PlantParameters()
    init = consistent_initial_state(p, 1, 8.0, 200.0)
    plant = Plant(p, init)
    driver = ScriptedShifts(p, gears=tuple(gears), interval=interval, ramp=0.2)
    stop = driver.first_shift + len(gears) * interval
    steps = round(stop / H)
    rows = []
    y = plant.outputs
    t_wall = time.perf_counter()
    for k in range(steps):
        y = plant.step(k * H, H, driver.inputs(k * H, y))
        if (k + 1) % RECORD_EVERY == 0:
            rows.append([getattr(y, c) for c in COLUMNS])
        if (k + 1) % (steps // 10) == 0:
            print(f"  {100 * (k + 1) // steps:3d} %  t = {y.time:5.2f} s", flush=True)
    wall = time.perf_counter() - t_wall
    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / "plant_shift.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        w.writerows(rows)
    energy = plant.energy
    summary = {
        "simulated_s": stop,
        "wall_s": wall,
        "us_per_step": wall / steps * 1e6,
        "events": [
            {"time": e.time, "kind": e.kind, "gear": e.gear, "detail": float(e.detail)}
            for e in plant.events
        ],
        "energy": energy.as_dict(),
        "energy_relative_residual": energy.relative_residual,
        "peak_abs_jerk": max(abs(r[COLUMNS.index("vehicle_jerk")]) for r in rows),
    }
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    _plot(rows, out_dir / "plant_shift.png")
    return summary


def _plot(rows, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    col = {c: [r[i] for r in rows] for i, c in enumerate(COLUMNS)}
    t = col["time"]
    fig, ax = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    ax[0].plot(t, col["motor_speed"], label="motor ω1")
    ax[0].plot(t, col["sync_speed"], "--", label="synchronizer ω2")
    ax[0].plot(t, [10 * w for w in col["wheel_speed"]], label="wheel ×10")
    ax[0].set_ylabel("speed [rad/s]")
    ax[0].legend(loc="upper right")
    ax[0].set_title("(a) system speeds")
    ax[1].plot(t, col["vehicle_acceleration"])
    ax[1].set_ylabel("acceleration [m/s²]")
    ax[1].set_title("(b) vehicle longitudinal acceleration")
    ax[2].plot(t, col["vehicle_jerk"])
    ax[2].set_ylabel("jerk [m/s³]")
    ax[2].set_xlabel("time [s]")
    ax[2].set_title("(c) vehicle longitudinal jerk")
    for a in ax:
        a.grid(True, alpha=0.3)
    fig.suptitle("Plant alone, scripted shifts 1→2→3→4→3→2→1 at 200 N·m (200 ms ramps)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/demo"), help="output folder")
    args = parser.parse_args(argv)
    print(f"plant demo: scripted shifts at h = {H * 1e3:g} ms → {args.out}/")
    s = run(args.out)
    print(
        f"done: {s['simulated_s']:.1f} s simulated in {s['wall_s']:.1f} s "
        f"({s['us_per_step']:.1f} us/step), {len(s['events'])} synchronizer events, "
        f"peak |jerk| {s['peak_abs_jerk']:.1f} m/s³, "
        f"energy balance residual {s['energy_relative_residual']:.1e} (relative)"
    )
    print(f"wrote {args.out / 'plant_shift.png'}, plant_shift.csv, summary.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
