"""`make bench`: every micro-benchmark, one table row per figure, and bench/results.json.

Figures are medians over repetitions in one process run; ratios against a baseline measured
in the same run are what holds on a shared, noisy machine. Each suite may leave NOTES (a
part skipped, a shortened span), printed after the table and kept in results.json.
"""

from __future__ import annotations

import importlib
import json
import os
import platform
import time
from pathlib import Path

SUITES = ("bench.bench_core", "bench.bench_plant", "bench.bench_controller", "bench.bench_cosim")


def main() -> None:
    rows = []
    summary: dict = {}
    notes: list[str] = []
    started = time.perf_counter()
    for name in SUITES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            notes.append(f"{name}: skipped ({exc})")
            print(notes[-1])
            continue
        print(f"== {name}", flush=True)
        for row in module.run():
            rows.append(row)
            label, value, unit = row
            print(f"  {label:<66} {value:10.3f}  {unit}", flush=True)
        summary.update(getattr(module, "SUMMARY", {}))
        notes += [f"{name}: {n}" for n in getattr(module, "NOTES", [])]
    for n in notes:
        print(f"note: {n}")
    results = {
        **summary,
        "figures": {label: {"value": value, "unit": unit} for label, value, unit in rows},
        "notes": notes,
        "bench_wall_s": round(time.perf_counter() - started, 1),
        "machine": {
            "python": platform.python_version(),
            "processor": platform.processor() or platform.machine(),
            "cpus": os.cpu_count(),
            "load_average": os.getloadavg(),
        },
    }
    out = Path(__file__).with_name("results.json")
    out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"written {out} ({results['bench_wall_s']:.0f} s)")
    os._exit(
        0
    )  # FMUs were loaded: no interpreter teardown (camt.orchestration.cosim.slaves.exit_process)


if __name__ == "__main__":
    main()
