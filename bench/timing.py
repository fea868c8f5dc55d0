"""Timing helpers for the micro-benchmarks: warm-up, repetitions, median and range."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class Timing:
    """Per-call cost over several repetitions [µs]."""

    median: float
    minimum: float
    maximum: float

    def row(self, name: str) -> tuple[str, float, str]:
        return (name, self.median, f"us median (min {self.minimum:.2f}, max {self.maximum:.2f})")


def per_call_us(
    make_run: Callable[[], Callable[[], int]], repetitions: int = 5, warmup: int = 1
) -> Timing:
    """Time `make_run()()` (which returns how many calls it made) `repetitions` times.

    `make_run` builds fresh state for each repetition, so every repetition measures the same
    work; the first `warmup` repetitions are discarded (caches, first-call costs).
    """
    samples = []
    for k in range(warmup + repetitions):
        run = make_run()
        t0 = time.perf_counter_ns()
        calls = run()
        elapsed = time.perf_counter_ns() - t0
        if k >= warmup:
            samples.append(elapsed / 1e3 / calls)
    return Timing(statistics.median(samples), min(samples), max(samples))
