"""Record the golden traces: every shipped scenario through the monolithic backend.

Usage (``make golden`` wraps it; the default commit is the last pure-Python implementation)::

    make golden COMMIT=46c2e2d
    python tests/golden/make_golden.py --tree /path/to/checkout --out tests/golden/data

The scenarios are run with the code of `--tree` (a checkout of the commit to record, put
first on ``sys.path`` in a child process), the trace of each is reduced to

* every signal at every ``DECIMATE``-th communication point, and
* every communication point within ``WINDOW`` steps of a change of ``shift_stage``,
  ``engaged_gear`` or ``gear_select`` (where the shift's physics happens),

and written to ``<out>/<scenario>.npz`` (row indices, the rows, signal names, the commit
and the step). ``tests/golden/test_golden_traces.py`` reruns the scenarios with the current
code and compares those rows.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
#: A decimated row every DECIMATE steps (2.5 ms at h = 0.1 ms).
DECIMATE = 25
#: Full-rate rows within WINDOW steps of a discrete change (±2.5 ms at h = 0.1 ms).
WINDOW = 25
#: Discrete signals whose changes mark the stages of a shift.
MARKERS = ("shift_stage", "engaged_gear", "gear_select")

_CHILD = r"""
import json, sys, warnings
import numpy as np
from orchestration.scenario import load
from orchestration.runner import simulate
from orchestration import master
scenario_path, out = sys.argv[1], sys.argv[2]
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    s = load(scenario_path)
    r = simulate(s, "monolithic", quiet=True)
if r.error is not None:
    raise SystemExit(f"{scenario_path}: the run failed: {r.error}")
np.save(out, r.trace)
print(json.dumps({"signals": list(master.SIGNALS), "step": s.step}))
"""


def scenarios() -> list[Path]:
    return sorted((ROOT / "scenarios").glob("*.yaml"))


def kept_rows(trace: np.ndarray, signals: list[str]) -> np.ndarray:
    """Indices of the rows a golden file keeps (see the module docstring)."""
    n = len(trace)
    keep = np.zeros(n, dtype=bool)
    keep[::DECIMATE] = True
    keep[-1] = True
    for name in MARKERS:
        column = trace[:, signals.index(name)]
        for k in np.flatnonzero(np.diff(column) != 0) + 1:
            keep[max(0, k - WINDOW) : min(n, k + WINDOW + 1)] = True
    return np.flatnonzero(keep).astype(np.int32)


def record(tree: Path, out: Path, commit: str) -> None:
    out.mkdir(parents=True, exist_ok=True)
    env_path = f"{tree / 'src'}:{tree}"
    for scenario in scenarios():
        tmp = out / f".{scenario.stem}.npy"
        proc = subprocess.run(
            [sys.executable, "-c", _CHILD, str(scenario), str(tmp)],
            capture_output=True,
            text=True,
            cwd=tree,
            env={"PYTHONPATH": env_path, "PATH": "/usr/bin:/bin"},
        )
        if proc.returncode != 0:
            raise SystemExit(f"recording {scenario.name} failed:\n{proc.stderr}")
        meta = json.loads(proc.stdout.strip().splitlines()[-1])
        trace = np.load(tmp)
        tmp.unlink()
        rows = kept_rows(trace, meta["signals"])
        np.savez_compressed(
            out / f"{scenario.stem}.npz",
            rows=rows,
            values=trace[rows],
            n_rows=np.int64(len(trace)),
            signals=np.array(meta["signals"]),
            commit=np.array(commit),
            step=np.float64(meta["step"]),
        )
        print(f"{scenario.stem}: {len(rows)} of {len(trace)} rows")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tree", type=Path, required=True, help="checkout whose code records")
    ap.add_argument("--commit", default="", help="the commit of --tree (stored in the files)")
    ap.add_argument("--out", type=Path, default=HERE / "data")
    args = ap.parse_args()
    record(args.tree.resolve(), args.out, args.commit)


if __name__ == "__main__":
    main()
