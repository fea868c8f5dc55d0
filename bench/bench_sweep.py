"""`make bench-sweep`: sweep throughput with 1 and 2 Dask workers (co-simulations per minute).

Runs the shipped example sweep (48 points of the 1→2 upshift, FMU backend) through
`camt sweep` twice in child processes, with `--workers 1` and `--workers 2`, and reports
points per minute and the speed-up (goal ≥ 1.7× on this 2-core machine). Wall time includes
starting the LocalCluster. About 1.5 minutes; kept out of `make bench`.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SWEEP = ROOT / "scenarios" / "sweeps" / "stage_durations_1_2_sweep.yaml"


def _run(workers: int, out: Path) -> tuple[int, float]:
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "orchestration.cli", "sweep", str(SWEEP), "--out", str(out),
         "--workers", str(workers)], check=True, capture_output=True, text=True,
    )  # fmt: skip
    wall = time.perf_counter() - t0
    with open(out / "results.csv") as f:
        ran = sum(1 for row in csv.DictReader(f) if row["status"] == "ok")
    return ran, wall


def main() -> None:
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        for workers in (1, 2):
            ran, wall = _run(workers, Path(tmp) / f"w{workers}")
            rows[workers] = 60.0 * ran / wall
            print(f"sweep throughput, {workers} worker(s): {rows[workers]:.1f} co-simulations/min "
                  f"({ran} points in {wall:.1f} s)", flush=True)  # fmt: skip
    ratio = rows[2] / rows[1]
    print(f"sweep speed-up, 2 workers / 1 worker: {ratio:.2f} x (goal >= 1.7)")
    out = ROOT / "bench" / "sweep_results.json"
    out.write_text(json.dumps({"per_minute": rows, "speedup": ratio}, indent=2) + "\n")


if __name__ == "__main__":
    main()
