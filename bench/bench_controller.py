"""Micro-benchmark of ShiftController.step (issue 3 goal: <= 5 us median, pure Python).

The measured input sequence of a complete 1->2 upshift (200 N·m, t_D = 0.2 s, h = 0.1 ms,
closed loop with the real plant) is recorded once and then replayed on fresh controllers, so
the timing covers every stage with realistic inputs and excludes the plant. Each repetition
replays the whole sequence (the first is a discarded warm-up); a row reports the median over
repetitions of the mean cost per step, timed with time.perf_counter_ns around contiguous
runs of steps so that the timer's own overhead is spread over thousands of steps. Without
the plant package, a driving-only sequence is used.
"""

from __future__ import annotations

import statistics
import time

from bench.timing import Timing
from camt.controller import (
    ControllerInputs,
    ControllerParameters,
    ShiftController,
    inputs_from_plant,
)
from camt.controller.stages import STAGE_NAMES

H = 1e-4
REPETITIONS = 7
WARMUP = 1


def _recorded_shift(params: ControllerParameters) -> list[tuple[float, ControllerInputs]]:
    try:
        from camt.plant import Plant, PlantInputs, PlantParameters, consistent_initial_state
    except ImportError:
        return [(k * H, ControllerInputs(420.0, 400.0, 33.3, 33.3, 1, 9e-3, 200.0, 0))
                for k in range(10000)]  # fmt: skip
    p = PlantParameters()
    plant = Plant(p, consistent_initial_state(p, gear=1, vehicle_speed=10.0, motor_torque=200.0))
    ctl = ShiftController(params)
    y = plant.outputs
    seq = []
    for k in range(round(1.1 / H)):
        t = k * H
        u_in = inputs_from_plant(y, 200.0, 2 if t >= 0.1 else 0)
        seq.append((t, u_in))
        u = ctl.step(t, H, u_in)
        y = plant.step(t, H, PlantInputs(u.motor_voltage, u.gear_select, u.sleeve_force, 0.0))
    return seq


def _segments(params, seq) -> list[tuple[int, list[tuple[float, ControllerInputs]]]]:
    """Split the sequence into runs of steps that stay in one stage (from a dry replay)."""
    ctl = ShiftController(params)
    stages = [ctl.step(t, H, u).shift_stage for t, u in seq]
    segments: list[tuple[int, list]] = []
    for stage, item in zip(stages, seq, strict=True):
        if not segments or segments[-1][0] != stage:
            segments.append((stage, []))
        segments[-1][1].append(item)
    return segments


def run() -> list[tuple[str, float, str]]:
    params = ControllerParameters.from_mapping({"t_D": 0.2})
    seq = _recorded_shift(params)
    segments = _segments(params, seq)
    clock = time.perf_counter_ns
    totals: list[float] = []
    per_stage: dict[int, list[float]] = {}
    for repetition in range(WARMUP + REPETITIONS):
        ctl = ShiftController(params)
        step = ctl.step
        spent: dict[int, int] = {}
        counts: dict[int, int] = {}
        for stage, items in segments:
            start = clock()
            for t, u in items:
                step(t, H, u)
            spent[stage] = spent.get(stage, 0) + clock() - start
            counts[stage] = counts.get(stage, 0) + len(items)
        if repetition < WARMUP:
            continue
        totals.append(sum(spent.values()) / len(seq) / 1000.0)
        for stage, ns in spent.items():
            per_stage.setdefault(stage, []).append(ns / counts[stage] / 1000.0)
    rows = [_timing(totals).row("controller step")]
    for stage in sorted(per_stage, key=lambda s: (s < 0, s)):
        rows.append(_timing(per_stage[stage]).row(f"controller step, {STAGE_NAMES[stage]}"))
    return rows


def _timing(samples: list[float]) -> Timing:
    return Timing(statistics.median(samples), min(samples), max(samples))


if __name__ == "__main__":
    for name, value, unit in run():
        print(f"{name}: {value:.3g} {unit}")
