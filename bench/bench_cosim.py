"""Co-simulation cost per communication step, against the floor, in one process run.

* floor: the project's master driving two trivial pythonfmu FMUs with the same ports;
* co-simulation: the nominal FMUs on the 1→2 upshift scenario, h = 0.1 ms, Gauss–Seidel;
* monolithic: the same scenario with the in-process components (no FMI);
* Ecos and libcosim: the same FMUs and scenario under those masters (Jacobi), compared with
  this project's Jacobi co-simulation (their stepping only, no per-step reads).

The master's own overhead is the wall time minus the time inside calls into the slaves.
"""

from __future__ import annotations

import dataclasses
import math
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from orchestration import master
from orchestration.runner import ensure_default_fmus, make_slaves
from orchestration.scenario import REPO, load
from orchestration.slaves import FmuSlave

SCENARIO = REPO / "scenarios" / "paper_release_200ms.yaml"  # a paper scenario: one 1→2 upshift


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


#: machine-readable figures of the last run(), merged into bench/results.json by bench.run
SUMMARY: dict = {}


def _external(runner, scenario, repetitions=3):
    samples = []
    for _ in range(repetitions):
        r = runner(scenario, record=False)
        samples.append(1e6 * float(r["stepping_s"]) / scenario.n_steps)
    return statistics.median(samples), min(samples), max(samples), math.nan


def run() -> list[tuple[str, float, str]]:
    from orchestration import external_masters

    scenario = load(SCENARIO)
    ensure_default_fmus(scenario, quiet=True)
    jacobi = dataclasses.replace(scenario, coupling="jacobi")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        subprocess.run(
            [sys.executable, "-m", "bench.floor_fmus", str(out)], check=True, capture_output=True
        )
        floor_scenario = dataclasses.replace(scenario, shifts=())

        def floor():
            plant = FmuSlave(out / "FloorPlant.fmu", "plant", {}, {}, "floor plant")
            ctl = FmuSlave(out / "FloorController.fmu", "controller", {}, {}, "floor controller")
            return plant, ctl

        f = _median_run(floor, floor_scenario)
        c = _median_run(lambda: make_slaves(scenario, "fmu"), scenario)
        cj = _median_run(lambda: make_slaves(jacobi, "fmu"), jacobi)
        m = _median_run(lambda: make_slaves(scenario, "monolithic"), scenario)
        e = _external(external_masters.run_ecos, jacobi)
        lc = _external(external_masters.run_libcosim, jacobi)
    # breakdown of the co-simulation step: the components' own work is what the monolithic
    # run spends inside them; the rest of the time inside the slaves is the FMI boundary
    components = m[0] - m[3]
    fmi = (c[0] - c[3]) - components
    SUMMARY.clear()
    SUMMARY.update(
        us_per_step={
            "floor": f[0],
            "cosim": c[0],
            "cosim_jacobi": cj[0],
            "ecos": e[0],
            "libcosim": lc[0],
            "monolithic": m[0],
        },
        breakdown_us={
            "components (plant + controller)": components,
            "fmi_boundary": fmi,
            "master": c[3],
        },
        ratios={
            "cosim/floor": c[0] / f[0],
            "cosim/monolithic": c[0] / m[0],
            "ecos/cosim_jacobi": e[0] / cj[0],
            "libcosim/cosim_jacobi": lc[0] / cj[0],
        },
        scenario=str(SCENARIO.name),
    )

    def row(name, x):
        return (name, x[0], f"us/step median (min {x[1]:.1f}, max {x[2]:.1f})")

    return [
        row("floor (2 trivial FMUs, same ports)", f),
        row("co-simulation (h=0.1 ms, gauss-seidel)", c),
        row("co-simulation (h=0.1 ms, jacobi)", cj),
        row("monolithic reference", m),
        row("Ecos (ecospy, jacobi, same FMUs)", e),
        row("libcosim (libcosimpy, jacobi, same FMUs)", lc),
        ("  breakdown: plant + controller work", components, "us/step"),
        ("  breakdown: FMI boundary (pythonfmu + ctypes)", fmi, "us/step"),
        ("  breakdown: master overhead", c[3], "us/step median (goal <= 10)"),
        ("master overhead, floor", f[3], "us/step median"),
        ("co-simulation / floor", c[0] / f[0], "x (goal <= 2.5)"),
        ("co-simulation / monolithic", c[0] / m[0], "x"),
        ("Ecos / co-simulation (jacobi)", e[0] / cj[0], "x (goal >= 3)"),
        ("libcosim / co-simulation (jacobi)", lc[0] / cj[0], "x (goal >= 3)"),
        ("real-time factor, co-simulation", scenario.step * 1e6 / c[0], "x real time"),
    ]
