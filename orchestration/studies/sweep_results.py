"""A sweep's results.csv read back: what `--resume` skips (camt.orchestration.studies.sweep)
and what the report analyses (camt.orchestration.studies.sweep_report). Both import it, and
neither imports the other at load time."""

from __future__ import annotations

import csv
from pathlib import Path


def read_results(path: Path) -> tuple[list[str], list[dict]]:
    """Header and complete rows of a results.csv (a row cut short by a kill is dropped)."""
    with open(path, newline="") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header is None:
            return [], []
        rows = [dict(zip(header, r, strict=True)) for r in reader if len(r) == len(header)]
    return header, rows
