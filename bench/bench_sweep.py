"""`make bench-sweep`: sweep throughput with 1 and 2 Dask workers, FMUs in-process vs isolated,
and what isolation costs a point.

1. Per point, in one process, no Dask: the first POINTS points of the shipped example sweep
   (scenarios/sweeps/stage_durations_1_2_sweep.yaml, the 1→2 upshift, FMU backend) through
   `sweep.run_point` with `isolation` "none" (the FMUs in this process), "warm" (a warm
   child) and, for reference, "cold" (a fresh child per point), interleaved point by point so
   that a change of the machine's load hits all alike. Reported: the median wall time per
   point and isolation's cost, (warm - none) / none (goal ≤ 5 %).
2. The whole sweep (48 points) through `sweep.run_sweep` on a LocalCluster, each run in a
   fresh process: 1 and 2 workers × isolation "none" and "warm"; points per minute, wall
   time from the call (the cluster's start included) to the report. Goals: 2 workers ≥ 1.8×
   1 worker, isolated ≥ 0.9× in-process.

The figures land in bench/sweep_results.json. About 2-3 minutes; kept out of `make bench`.
On a machine shared with other work the figures move with its load: each is one run.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SWEEP = ROOT / "scenarios" / "sweeps" / "stage_durations_1_2_sweep.yaml"
POINTS = 12  # points timed one by one (part 1)
COLD_POINTS = 3  # of those, also with a fresh child each

_SWEEP_RUN = """
import json, sys
from pathlib import Path
from camt.orchestration.studies.sweep import load_sweep, run_sweep
o = run_sweep(load_sweep(sys.argv[1]), Path(sys.argv[2]), workers=int(sys.argv[3]),
              isolation=sys.argv[4], quiet=True)
print(json.dumps({"ran": o.ran, "failed": o.failed, "wall_s": o.wall_s, "workers": o.workers}))
"""


def per_point() -> dict:
    """Median wall time [s] of a point with each isolation, and isolation's cost."""
    from camt.orchestration.running.runner import ensure_default_fmus
    from camt.orchestration.safety.isolation import close_warm_children
    from camt.orchestration.studies.sweep import load_sweep, run_point

    sweep = load_sweep(SWEEP)
    ensure_default_fmus(sweep.base, quiet=True)

    def one(values, isolation: str) -> float:
        t0 = time.perf_counter()
        row = run_point(sweep.base, values, "fmu", sweep.timeout, sweep.shift, sweep.metrics,
                        isolation=isolation)  # fmt: skip
        wall = time.perf_counter() - t0
        if row["status"] != "ok":
            raise RuntimeError(f"bench point failed ({isolation}): {row['error']}")
        return wall

    one(sweep.points[0], "none")  # first use: the exchange helper compiled, FMUs extracted
    one(sweep.points[0], "warm")  # the warm child started
    times: dict[str, list[float]] = {"none": [], "warm": [], "cold": []}
    for k, values in enumerate(sweep.points[:POINTS]):
        for isolation in ("none", "warm") + (("cold",) if k < COLD_POINTS else ()):
            times[isolation].append(one(values, isolation))
    close_warm_children()
    median = {name: statistics.median(t) for name, t in times.items()}
    # the cost per point, point by point (each pair ran back to back)
    cost = [w / n - 1.0 for w, n in zip(times["warm"], times["none"], strict=True)]
    return {"median_s": median, "isolation_cost": statistics.median(cost), "points": POINTS}


def whole_sweep(workers: int, isolation: str, out: Path) -> dict:
    proc = subprocess.run(
        [sys.executable, "-c", _SWEEP_RUN, str(SWEEP), str(out), str(workers), isolation],
        check=True, capture_output=True, text=True, cwd=ROOT,
    )  # fmt: skip
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    result["per_minute"] = 60.0 * (result["ran"] - result["failed"]) / result["wall_s"]
    return result


def main() -> None:
    figures: dict = {}
    p = per_point()
    figures["per_point"] = p
    m = p["median_s"]
    print(f"one point (median of {p['points']}): in-process {m['none'] * 1e3:.0f} ms, "
          f"warm-isolated {m['warm'] * 1e3:.0f} ms, fresh child {m['cold'] * 1e3:.0f} ms; "
          f"isolation costs {100 * p['isolation_cost']:+.1f} % of a point (goal <= 5 %)",
          flush=True)  # fmt: skip
    rates: dict[str, dict[int, float]] = {"none": {}, "warm": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for isolation in ("none", "warm"):
            for workers in (1, 2):
                r = whole_sweep(workers, isolation, Path(tmp) / f"{isolation}{workers}")
                rates[isolation][workers] = r["per_minute"]
                figures[f"sweep_{isolation}_{workers}"] = r
                label = "in-process" if isolation == "none" else "isolated (warm)"
                print(f"sweep, {workers} worker(s), {label}: {r['per_minute']:.1f} points/min "
                      f"({r['ran']} points, {r['failed']} failed, {r['wall_s']:.1f} s with the "
                      f"cluster's start)", flush=True)  # fmt: skip
    for isolation, label in (("none", "in-process"), ("warm", "isolated")):
        ratio = rates[isolation][2] / rates[isolation][1]
        figures[f"speedup_{isolation}"] = ratio
        print(f"2 workers / 1 worker, {label}: {ratio:.2f} x (goal >= 1.8)")
    for workers in (1, 2):
        ratio = rates["warm"][workers] / rates["none"][workers]
        figures[f"isolated_over_in_process_{workers}"] = ratio
        print(f"isolated / in-process, {workers} worker(s): {ratio:.2f} x (goal >= 0.9)")
    out = ROOT / "bench" / "sweep_results.json"
    out.write_text(json.dumps(figures, indent=2) + "\n")
    print(f"wrote {out.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
