"""Co-simulation cost per communication step, against the floor, in one process run.

* floor: the project's master driving two trivial pythonfmu FMUs with the same ports;
* co-simulation: the nominal FMUs on the 1→2 upshift scenario, h = 0.1 ms, Gauss–Seidel;
* monolithic: the same scenario with the in-process components (no FMI).

The master's own overhead is the wall time minus the time inside calls into the slaves.
"""

from __future__ import annotations

import dataclasses
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from orchestration import master
from orchestration.runner import ensure_default_fmus, make_slaves
from orchestration.scenario import REPO, load
from orchestration.slaves import FmuSlave

SCENARIO = REPO / "scenarios" / "upshift_1_2.yaml"


def _median_run(make, scenario, repetitions=3):
    totals, overheads = [], []
    for _ in range(repetitions):
        plant, controller = make()
        r = master.run(scenario, plant, controller, timed=True)
        if r.error is not None:
            raise r.error
        totals.append(1e6 * r.wall_s / r.steps_done)
        overheads.append(1e6 * (r.wall_s - r.time_in_slaves_s) / r.steps_done)
    return statistics.median(totals), min(totals), max(totals), statistics.median(overheads)


def run() -> list[tuple[str, float, str]]:
    scenario = load(SCENARIO)
    ensure_default_fmus(scenario, quiet=True)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        subprocess.run([sys.executable, "-m", "bench.floor_fmus", str(out)], check=True,
                       capture_output=True)  # fmt: skip
        floor_scenario = dataclasses.replace(scenario, shifts=())

        def floor():
            plant = FmuSlave(out / "FloorPlant.fmu", "plant", {}, {}, "floor plant")
            ctl = FmuSlave(out / "FloorController.fmu", "controller", {}, {}, "floor controller")
            return plant, ctl

        f = _median_run(floor, floor_scenario)
        c = _median_run(lambda: make_slaves(scenario, "fmu"), scenario)
        m = _median_run(lambda: make_slaves(scenario, "monolithic"), scenario)

    def row(name, x):
        return (name, x[0], f"us/step median (min {x[1]:.1f}, max {x[2]:.1f})")

    return [
        row("floor (2 trivial FMUs, same ports)", f),
        row("co-simulation (h=0.1 ms, gauss-seidel)", c),
        row("monolithic reference", m),
        ("master overhead, co-simulation", c[3], "us/step median"),
        ("master overhead, floor", f[3], "us/step median"),
        ("co-simulation / floor", c[0] / f[0], "x"),
        ("co-simulation / monolithic", c[0] / m[0], "x"),
        ("real-time factor, co-simulation", scenario.step * 1e6 / c[0], "x real time"),
    ]
