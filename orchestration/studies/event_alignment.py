"""What `events: align` changes (issue 17, item 3): `python -m
camt.orchestration.studies.event_alignment
SCENARIO [--repeat N] [--fine K]`.

The scenario is run three ways, in this process (no isolation, so that the wall times are
the loops'):

* **grid**: the FMI 3 plant and controller at the fixed communication points t_k = k·h;
* **align**: the same FMUs with `events: align` — the plant returns early at every event
  it locates inside a step, the master adds the point (camt.orchestration.cosim.master);
* **reference**: the monolithic backend (the same C core, in-process) with the controller
  at the scenario's h and the plant at h/K (K = `--fine`, default 16: master's multi-rate
  loop, as `camt convergence` takes its reference). Its plant's event list is the
  reference for the event times.

Reported, each with the quantity it is measured on:

* event times: for each plant event of the reference, the time the grid trace shows it
  (the first communication point at or after it: the trace has no other) and the time of
  the align run's early return; their errors against the reference;
* per-shift metrics (metrics.json's, computed by the runner from the communication grid):
  the largest difference between grid and align, and each against the reference;
* the signals of `camt convergence` on the controller's grid: the largest deviation from
  the reference, grid and align;
* cost: plant steps (fmi3DoStep calls), the wall time of each run (minimum of N).

The plant FMU the scenario names must be the FMI 3 plant (CamtPlant-fmi3.fmu); the
controller may be either version.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from camt.orchestration.cosim import master
from camt.orchestration.running.runner import ensure_default_fmus, make_slaves, write_outputs
from camt.orchestration.scenario.language import Scenario, ScenarioError, load
from camt.orchestration.studies.convergence import SIGNALS as CONVERGENCE_SIGNALS

#: plant events of the reference that the FMU's events match, by kind (every kind the core
#: locates; the grid trace shows an event at the first communication point after it)
_METRIC_KEYS_SKIPPED = ("from_gear", "to_gear", "flags", "reason", "status")


def _timed_run(scenario: Scenario, backend: str, repeat: int) -> tuple[master.RunResult, float]:
    """The run, and the minimum wall time of `repeat` runs (fresh slaves each). With events:
    align, `_timed_run.event_s` is the minimum over the runs of the time spent at the events:
    the plant steps that returned early, their event iterations and the steps that finished
    those communication steps (see :func:`_time_events`)."""
    best, result, event_best = math.inf, None, math.inf
    for _ in range(repeat):
        plant, controller = make_slaves(scenario, backend)
        spent = [0.0]
        if scenario.events == "align":
            _time_events(plant, spent)
        t = time.perf_counter()
        result = master.run(scenario, plant, controller)
        best = min(best, time.perf_counter() - t)
        event_best = min(event_best, spent[0])
        if result.error is not None:
            raise RuntimeError(f"{backend} run ({scenario.events}) failed: {result.error}")
    _timed_run.event_s = event_best
    return result, best


def _time_events(plant, spent: list[float]) -> None:
    """Wrap the aligned plant slave's step_to_event and event_iteration: into spent[0] the
    time of each step that returned early, of each event iteration and of the step after
    each (the rest of the communication step: a new step size, so new step matrices). Two
    clock reads per call (~0.1 µs)."""
    step, iterate, clock = plant.step_to_event, plant.event_iteration, time.perf_counter
    after_event = [False]

    def step_to_event(t, h):
        a = clock()
        reached, early = step(t, h)
        if early or after_event[0]:
            spent[0] += clock() - a
        after_event[0] = early
        return reached, early

    def event_iteration(t):
        a = clock()
        iterate(t)
        spent[0] += clock() - a

    plant.step_to_event, plant.event_iteration = step_to_event, event_iteration


def _reference(scenario: Scenario, fine: int) -> master.RunResult:
    h = scenario.step / fine
    s = dataclasses.replace(scenario, step=h, n_steps=scenario.n_steps * fine, record_every=1,
                            controller_every=fine, events="grid")  # fmt: skip
    plant, controller = make_slaves(s, "monolithic")
    result = master.run(s, plant, controller)
    if result.error is not None:
        raise RuntimeError(f"reference run failed: {result.error}")
    return result


def _metrics(scenario: Scenario, result: master.RunResult) -> list[dict]:
    with tempfile.TemporaryDirectory(prefix="camt_align_") as folder:
        outcome = write_outputs(scenario, Path(folder), "fmu", result, plot=False)
    return outcome.metrics["shifts"]


def _numeric(shifts: list[dict]) -> dict[str, float]:
    """{"shift k: name": value} of every finite numeric per-shift metric."""
    out = {}
    for k, shift in enumerate(shifts):
        for key, value in shift.items():
            if key in _METRIC_KEYS_SKIPPED or isinstance(value, bool):
                continue
            if isinstance(value, int | float) and math.isfinite(value):
                out[f"shift {k}: {key}"] = float(value)
    return out


def _metric_table(grid: list[dict], align: list[dict], ref: list[dict], n: int = 8) -> list:
    """The `n` per-shift metrics whose grid or align value is farthest from the reference's
    (relative), as (name, grid, align, reference); and the largest relative |align − grid|."""
    g, a, r = _numeric(grid), _numeric(align), _numeric(ref)
    rows, worst = [], (0.0, "-")
    for name in g.keys() & a.keys() & r.keys():
        scale = max(abs(r[name]), abs(g[name]), 1e-300)
        far = max(abs(g[name] - r[name]), abs(a[name] - r[name])) / scale
        rows.append((far, name, g[name], a[name], r[name]))
        moved = abs(a[name] - g[name]) / max(abs(g[name]), 1e-300) if g[name] else abs(a[name])
        worst = max(worst, (moved, name))
    rows.sort(reverse=True)
    return [row[1:] for row in rows[:n]], worst


def study(scenario: Scenario, repeat: int = 3, fine: int = 16) -> dict:
    """The figures of the module docstring, as a dict."""
    grid_s = dataclasses.replace(scenario, events="grid", record_every=1)
    align_s = dataclasses.replace(scenario, events="align", record_every=1)
    grid, grid_wall = _timed_run(grid_s, "fmu", repeat)
    align, align_wall = _timed_run(align_s, "fmu", repeat)
    event_s = _timed_run.event_s
    ref = _reference(scenario, fine)
    h, t0 = scenario.step, 0.0
    early = align.event_rows[:, 0] if align.event_rows is not None else np.empty(0)
    events = []
    for e in ref.plant_events:
        k = math.ceil((e.time - t0) / h - 1e-9)
        on_grid = abs((e.time - t0) / h - round((e.time - t0) / h)) < 1e-6
        shown_grid = t0 + k * h  # the first communication point at or after the event
        if on_grid:  # an event at a communication point: both traces show it there
            shown_align = t0 + round((e.time - t0) / h) * h
        else:
            near = early[np.argmin(np.abs(early - e.time))] if early.size else math.nan
            shown_align = near if abs(near - e.time) < 0.5 * h else math.nan
        events.append({"kind": e.kind, "gear": e.gear, "reference": e.time, "grid": shown_grid,
                       "align": shown_align, "on_grid": on_grid})  # fmt: skip
    every = fine
    ref_rows = ref.trace[::every]
    deviations = {}
    for name in CONVERGENCE_SIGNALS:
        k = master.SIGNALS.index(name)
        deviations[name] = {
            "grid": float(np.max(np.abs(grid.trace[:, k] - ref_rows[:, k]))),
            "align": float(np.max(np.abs(align.trace[:, k] - ref_rows[:, k]))),
            "scale": float(np.max(np.abs(ref_rows[:, k]))),
        }
    metrics_grid, metrics_align = _metrics(grid_s, grid), _metrics(align_s, align)
    ref_s = dataclasses.replace(scenario, events="grid", record_every=1)
    metrics_ref = _metrics(ref_s, dataclasses.replace(ref, trace=ref_rows))
    return {
        "h": h,
        "fine": fine,
        "events": events,
        "early_returns": int(early.size),
        "steps": {"grid": scenario.n_steps, "align": scenario.n_steps + int(early.size)},
        "wall_s": {
            "grid": grid_wall,
            "align": align_wall,
            "events": event_s,
            "repeat": repeat,
        },
        "metrics": _metric_table(metrics_grid, metrics_align, metrics_ref),
        "deviations": deviations,
    }


def report(r: dict) -> str:
    h = r["h"]
    head = "plant event            reference [s]     grid trace: error   align: error"
    lines = [f"events: align vs grid, h = {h * 1e3:g} ms; reference: monolithic, plant at "
             f"h/{r['fine']}, controller at h", "", head]  # fmt: skip
    worst = {"grid": 0.0, "align": 0.0}
    for e in r["events"]:
        errors = {m: e[m] - e["reference"] for m in ("grid", "align")}
        for m in worst:
            if math.isfinite(errors[m]) and not e["on_grid"]:
                worst[m] = max(worst[m], abs(errors[m]))
        note = "  (at a communication point)" if e["on_grid"] else ""
        lines.append(f"{e['kind']:>14} (gear {e['gear']})  {e['reference']:.12f}   "
                     f"{errors['grid']:+.3e} s     {errors['align']:+.3e} s{note}")  # fmt: skip
    inside = sum(1 for e in r["events"] if not e["on_grid"])
    lines += ["", f"events inside a step: {inside}; early returns of the align run: "
              f"{r['early_returns']}",
              f"largest event-time error: grid {worst['grid']:.3e} s (<= h = {h:g} s), "
              f"align {worst['align']:.3e} s", ""]  # fmt: skip
    table, (moved, where) = r["metrics"]
    lines.append(f"per-shift metrics (metrics.json): largest relative change align vs grid "
                 f"{moved:.3e} ({where}); the metrics farthest from the reference:")  # fmt: skip
    lines.append(f"  {'metric':>36}  {'grid':>22}  {'align':>22}  {'reference':>22}")
    for name, g, a, ref in table:
        lines.append(f"  {name:>36}  {g:22.15g}  {a:22.15g}  {ref:22.15g}")
    lines += ["", "deviation from the reference on the controller grid (max |.|):"]
    for name, d in r["deviations"].items():
        lines.append(f"  {name:>22}: grid {d['grid']:.6e}, align {d['align']:.6e} "
                     f"(scale {d['scale']:.4g})")  # fmt: skip
    w = r["wall_s"]
    lines += [
        "",
        f"plant steps: grid {r['steps']['grid']}, align {r['steps']['align']} "
        f"(+{r['early_returns']}; each early return also re-steps its step once inside "
        "the FMU)",
        f"wall time (min of {w['repeat']}): grid {w['grid']:.3f} s (the master's C "
        f"segment loop), align {w['align']:.3f} s (its Python loop, step by step), "
        f"ratio {w['align'] / w['grid']:.1f}",
        f"  at the events (the early steps, event mode, the rest of their steps): "
        f"{w['events'] * 1e3:.1f} ms, "
        f"{w['events'] / max(r['early_returns'], 1) * 1e3:.2f} ms per early return",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m camt.orchestration.studies.event_alignment",
                                     description=__doc__.split("\n\n")[0])  # fmt: skip
    parser.add_argument("scenario", type=Path)
    parser.add_argument("--repeat", type=int, default=3, help="wall time: min of N runs")
    parser.add_argument("--fine", type=int, default=16, help="reference plant step h/K")
    args = parser.parse_args(argv)
    if args.repeat < 1 or args.fine < 1:
        print("event_alignment: --repeat and --fine must be >= 1", file=sys.stderr)
        return 2
    try:
        scenario = load(args.scenario)
    except ScenarioError as exc:
        print(f"event_alignment: {exc}", file=sys.stderr)
        return 2
    try:
        ensure_default_fmus(scenario, quiet=False)  # never a stale packed copy
        print(report(study(scenario, args.repeat, args.fine)))
    except (RuntimeError, ValueError) as exc:
        print(f"event_alignment: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
