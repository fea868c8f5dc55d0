"""`make bench`: every micro-benchmark, one line per figure, and bench/results.json.

Figures are medians over repetitions in one process run; ratios against a baseline measured
in the same run are what holds on a shared, noisy machine.
"""

from __future__ import annotations

import importlib
import json
import os
import platform
from pathlib import Path

SUITES = ("bench.bench_plant", "bench.bench_controller", "bench.bench_cosim")


def main() -> None:
    rows = []
    summary: dict = {}
    for name in SUITES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            print(f"{name}: skipped ({exc})")
            continue
        for row in module.run():
            rows.append(row)
            label, value, unit = row
            print(f"{label}: {value:.2f} {unit}", flush=True)
        summary.update(getattr(module, "SUMMARY", {}))
    results = {
        **summary,
        "figures": {label: {"value": value, "unit": unit} for label, value, unit in rows},
        "machine": {
            "python": platform.python_version(),
            "processor": platform.processor() or platform.machine(),
            "cpus": os.cpu_count(),
        },
    }
    out = Path(__file__).with_name("results.json")
    out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"written {out}")


if __name__ == "__main__":
    main()
