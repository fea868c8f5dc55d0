"""`camt compare A B`: per-signal deviation of two traces, and whether it is within tolerance."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Deviation:
    signal: str
    max_abs: float
    max_rel: float
    time: float  # where the largest relative deviation occurs
    ok: bool


def compare(
    a: dict[str, np.ndarray], b: dict[str, np.ndarray], rtol: float, atol: float
) -> list[Deviation]:
    """Per-signal max |a−b| and max |a−b|/max(|b|, scale): scale is the signal's range, so
    that a signal crossing zero does not read as an infinite relative error."""
    if list(a) != list(b):
        raise ValueError(f"the traces have different signals: {sorted(set(a) ^ set(b))}")
    if len(a["time"]) != len(b["time"]) or not np.array_equal(a["time"], b["time"]):
        raise ValueError("the traces have different time grids")
    out = []
    for name in a:
        if name == "time":
            continue
        x, y = a[name], b[name]
        diff = np.abs(x - y)
        scale = max(float(np.max(np.abs(y))), 1e-300)
        rel = diff / scale
        k = int(np.argmax(rel)) if len(rel) else 0
        max_abs = float(diff.max()) if len(diff) else 0.0
        max_rel = float(rel.max()) if len(rel) else 0.0
        ok = bool(np.all(diff <= atol + rtol * scale))
        out.append(Deviation(name, max_abs, max_rel, float(a["time"][k]) if len(rel) else 0.0, ok))
    return out


def report(deviations: list[Deviation]) -> str:
    lines = [f"{'signal':<24} {'max abs':>12} {'max rel':>12} {'at t [s]':>10}  ok"]
    for d in deviations:
        verdict = "yes" if d.ok else "NO"
        lines.append(
            f"{d.signal:<24} {d.max_abs:12.3e} {d.max_rel:12.3e} {d.time:10.4f}  {verdict}"
        )
    return "\n".join(lines)
