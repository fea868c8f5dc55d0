"""`camt sweep`: design sweeps — many independent co-simulations of one base scenario on Dask.

A sweep file (schema in scenarios/README.md, "Sweeps") names a base scenario, the parameters
to vary (lists, ranges on a grid, or a Latin-hypercube or Sobol sample with a seed), the shift
metrics to collect and optional constraints. Every point is the base scenario with the point's
values applied, run on Dask distributed — a `LocalCluster` of single-threaded process workers by
default, or an existing cluster (`--scheduler tcp://host:port`) — in chunks of a few points
per task that shrink to one towards the end (chunk_sizes: a task costs a tenth of a point).

Results go to `DIR/results.csv`, one row per point, appended and flushed as each task
finishes, so that an interrupted sweep keeps what finished and `--resume` skips it (points
are identified by a hash of their parameter values). A point that fails — a slave error, its
timeout, a worker process that died — is a row with its status and error; the sweep goes on.
After the run: `pareto.png`, `pareto.csv`, `sensitivity.csv` and `summary.md`
(camt.orchestration.studies.sweep_report).
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import hashlib
import itertools
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

# not imported here: distributed (~0.6 s of CPU) and scipy.stats (~1.5 s), which a warm
# child, importing this module for point_figures, never needs (FmuFilesPlugin, unit_sample)
from camt.orchestration.scenario.language import (
    Scenario,
    ScenarioError,
    _kind,
    _name,
    _Node,
    _number,
    bounds,
    load,
    read_yaml,
    refuse_ambiguous,
)
from camt.orchestration.studies.sweep_results import read_results

# ---------------------------------------------------------------------- addresses
#: scenario fields a sweep parameter can address (besides controller.* and plant.*)
SCENARIO_ADDRESSES = {
    "driver.torque_demand": "N.m",
    "road.grade": "rad",
    "initial.vehicle_speed": "m/s",
    "initial.motor_torque": "N.m",
    "gears": "",  # a gear pair [from, to]: the initial gear and the target of the one shift
}
#: per-shift metrics a sweep can collect (camt.orchestration.metrics.shift); stage durations as
#: stage_NAME
SHIFT_METRICS = (
    "duration",
    "peak_jerk",
    "peak_jerk_lp10",
    "min_acceleration",
    "max_acceleration",
    "torque_hole_impulse",
    "sync_friction_energy",
    "engagement_slip",
    "t_start",
    "t_end",
    "stage_release",
    "stage_disengage",
    "stage_speed_sync",
    "stage_engage",
    "stage_reinstate",
)
#: always recorded: whether the shift finished, faulted, or hit a limit
FLAGS = ("completed", "fault", "voltage_limit_hit", "current_limit_hit")
DEFAULT_METRICS = ("duration", "peak_jerk", "peak_jerk_lp10", "torque_hole_impulse")
STATUSES = ("ok", "failed", "timeout")
DEFAULT_TIMEOUT = 300.0
N_GEARS = 4


def _plant_ports() -> set[str]:
    from camt.plant.ports import PARAMETER_PORTS

    return {p.name for p in PARAMETER_PORTS if not p.name.startswith("initial_")}


def _controller_ports() -> set[str]:
    from camt.controller.ports import PARAMETER_PORTS

    return {p.name for p in PARAMETER_PORTS} | {"t_D"}


# ---------------------------------------------------------------------- the sweep file
@dataclass(frozen=True)
class Parameter:
    """One varied quantity: its scenario address and either discrete values or a range."""

    address: str
    values: tuple | None = None  # discrete values (floats, ints, or (from, to) gear pairs)
    low: float | None = None
    high: float | None = None
    n: int | None = None  # grid points over [low, high]
    log: bool = False

    @property
    def numeric(self) -> bool:
        return self.address != "gears"


@dataclass(frozen=True)
class Constraint:
    metric: str
    minimum: float | None
    maximum: float | None

    def violated(self, value: float) -> str | None:
        if not math.isfinite(value):
            return f"{self.metric} is not available"
        if self.minimum is not None and value < self.minimum:
            return f"{self.metric} = {value:.4g} < {self.minimum:g}"
        if self.maximum is not None and value > self.maximum:
            return f"{self.metric} = {value:.4g} > {self.maximum:g}"
        return None


@dataclass(frozen=True)
class Sweep:
    """A validated sweep file and its points (in sample order)."""

    name: str
    description: str
    path: Path
    sha256: str
    base: Scenario
    method: str  # "grid", "lhs" or "sobol"
    seed: int | None
    parameters: tuple[Parameter, ...]
    metrics: tuple[str, ...]
    constraints: tuple[Constraint, ...]
    shift: int
    timeout: float
    pareto_x: str
    pareto_y: str
    points: tuple[dict, ...] = field(default=())

    @property
    def addresses(self) -> tuple[str, ...]:
        return tuple(p.address for p in self.parameters)


#: the most points one sweep may have: each is a co-simulation of a few seconds, so this is
#: already days of computing; a typo (n: 10000 on three grid axes) is refused, not allocated
MAX_POINTS = 100_000


def load_sweep(path: str | Path) -> Sweep:
    """Read and validate a sweep file; every problem is one ScenarioError naming file and key."""
    path = Path(path)
    data = read_yaml(path)
    top = _Node(path, "", data)
    name = _name(top)  # the output folder out/sweeps/NAME: one plain name
    description = top.string("description", "")
    base_raw = top.string("base")
    if "\0" in base_raw:  # the OS cannot name such a file (Path.is_file raises ValueError)
        raise ScenarioError(top.where("base"), "a file name cannot contain a NUL character")
    base_path = Path(base_raw)
    base_path = base_path if base_path.is_absolute() else (path.parent / base_path).resolve()
    if not base_path.is_file():
        raise ScenarioError(top.where("base"), f"no such scenario file: {base_path}")
    base = load(base_path)

    sample_raw = top.get("sample", "grid")
    if isinstance(sample_raw, str):
        sample_raw = {"method": sample_raw}
    sample = _Node(path, "sample", sample_raw)
    method = sample.string("method", "grid", SAMPLERS)
    if method != "grid":
        n_points = sample.integer("n", minimum=1, maximum=MAX_POINTS)
        seed = sample.integer("seed", minimum=0)
        if method == "sobol" and n_points & (n_points - 1):
            lower = 1 << (n_points.bit_length() - 1)
            raise ScenarioError(
                sample.where("n"),
                f"a Sobol sample keeps its balance only at a power of 2 points: n = {lower} or "
                f"{2 * lower}, not {n_points}",
            )
    else:
        n_points, seed = None, None
    sample.finish()

    params_node = top.child("parameters")
    if not params_node.value:
        raise ScenarioError(params_node.where(), "give at least one parameter to vary")
    parameters = tuple(
        _parameter(params_node, str(key), method, base) for key in list(params_node.value)
    )
    params_node.finish()

    metrics_raw = top.get("metrics", list(DEFAULT_METRICS))
    if not isinstance(metrics_raw, list) or not all(isinstance(m, str) for m in metrics_raw):
        raise ScenarioError(top.where("metrics"), "expected a list of metric names")
    for k, m in enumerate(metrics_raw):
        _check_metric(top.where(f"metrics[{k}]"), m)
    shift = top.integer("shift", 0, minimum=0)
    timeout = top.number("timeout", DEFAULT_TIMEOUT, positive=True)

    constraints = []
    raw_constraints = top.get("constraints", [])
    if not isinstance(raw_constraints, list):
        raise ScenarioError(
            top.where("constraints"), f"expected a list, got {_kind(raw_constraints)}"
        )
    for k, raw in enumerate(raw_constraints):
        node = _Node(path, f"constraints[{k}]", raw)
        metric = node.string("metric")
        _check_metric(node.where("metric"), metric)
        lo, hi = bounds(node)
        node.finish()
        constraints.append(Constraint(metric, lo, hi))

    pareto = top.child("pareto", {})
    px = pareto.string("x", "duration")
    py = pareto.string("y", "peak_jerk")
    _check_metric(pareto.where("x"), px)
    _check_metric(pareto.where("y"), py)
    pareto.finish()
    top.finish()

    refuse_ambiguous(path, data)  # what the schema did not read as a value (metric names ...)

    # every metric used anywhere is collected, in a stable order
    metrics = list(dict.fromkeys([*metrics_raw, px, py, *(c.metric for c in constraints)]))
    if method == "grid":
        size = math.prod(len(p.values) if p.values is not None else p.n for p in parameters)
        if size > MAX_POINTS:
            raise ScenarioError(
                f"{path}: parameters",
                f"the grid has {size} points, more than {MAX_POINTS}: use fewer values per "
                "parameter or a Latin-hypercube sample (sample: {method: lhs, n: N, seed: S})",
            )
        points = grid_points(parameters)
    else:
        points = sample_points(parameters, method, n_points, seed)
    return Sweep(
        name=name,
        description=description,
        path=path,
        sha256=hashlib.sha256(path.read_bytes()).hexdigest(),
        base=base,
        method=method,
        seed=seed,
        parameters=parameters,
        metrics=tuple(metrics),
        constraints=tuple(constraints),
        shift=shift,
        timeout=timeout,
        pareto_x=px,
        pareto_y=py,
        points=tuple(points),
    )


def _check_metric(where: str, name: str) -> None:
    if name not in SHIFT_METRICS:
        import difflib

        close = difflib.get_close_matches(name, SHIFT_METRICS, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ScenarioError(
            where, f"no shift metric {name!r} (one of {', '.join(SHIFT_METRICS)}){hint}"
        )


def _check_address(where: str, address: str, base: Scenario) -> None:
    role, _, port = address.partition(".")
    if role in ("plant", "controller") and port:
        ports = _plant_ports() if role == "plant" else _controller_ports()
        if port in ports:
            return
        import difflib

        close = difflib.get_close_matches(port, sorted(ports), n=1)
        hint = f"; did you mean {role}.{close[0]}?" if close else ""
        raise ScenarioError(where, f"{role} has no parameter {port!r} (docs/PORTS.md){hint}")
    if address in SCENARIO_ADDRESSES:
        if address == "gears" and len(base.shifts) != 1:
            raise ScenarioError(
                where,
                f"a gear pair needs a base scenario with exactly one shift, "
                f"{base.path} has {len(base.shifts)}",
            )
        if address == "driver.torque_demand" and not isinstance(base.torque_demand, float):
            raise ScenarioError(where, "the base scenario's torque demand is a table: not varied")
        return
    allowed = "controller.PORT, plant.PORT, " + ", ".join(SCENARIO_ADDRESSES)
    raise ScenarioError(where, f"unknown parameter address (allowed: {allowed})")


def _parameter(parent: _Node, address: str, method: str, base: Scenario) -> Parameter:
    where = parent.where(address)
    _check_address(where, address, base)
    raw = parent.get(address)
    if isinstance(raw, list):
        raw = {"values": raw}
    if not isinstance(raw, dict):
        raise ScenarioError(
            where,
            f"expected a list of values, {{values: [...]}} or {{range: [low, high]}}, got "
            f"{_kind(raw)} (a fixed value belongs in the base scenario)",
        )
    node = _Node(parent.file, f"parameters.{address}", raw)
    if ("values" in raw) == ("range" in raw):
        raise ScenarioError(node.where(), "give exactly one of 'values' or 'range'")
    if "values" in raw:
        values = node.get("values")
        if not isinstance(values, list) or not values:
            raise ScenarioError(node.where("values"), "expected a non-empty list")
        checked = tuple(
            _value(node.where(f"values[{k}]"), address, v) for k, v in enumerate(values)
        )
        if len(set(checked)) != len(checked):
            raise ScenarioError(node.where("values"), "values must be distinct")
        node.finish()
        return Parameter(address, values=checked)
    if address == "gears":
        raise ScenarioError(
            node.where("range"), "a gear pair takes 'values', e.g. [[1, 2], [2, 3]]"
        )
    rng = node.get("range")
    if not isinstance(rng, list) or len(rng) != 2:
        raise ScenarioError(node.where("range"), "expected [low, high]")
    low = _value(node.where("range[0]"), address, rng[0])
    high = _value(node.where("range[1]"), address, rng[1])
    if not high > low:
        raise ScenarioError(node.where("range"), f"expected low < high, got [{low}, {high}]")
    log = node.get("log", False)
    if not isinstance(log, bool):
        raise ScenarioError(node.where("log"), f"expected true or false, got {_kind(log)}")
    if log and low <= 0:
        raise ScenarioError(node.where("range"), "a log range needs low > 0")
    n = None
    if method == "grid":
        n = node.integer("n", minimum=2, maximum=MAX_POINTS)
    elif "n" in raw:
        raise ScenarioError(
            node.where("n"), f"a {method} sample sets its size in sample.n, not per range"
        )
    node.finish()
    return Parameter(address, low=float(low), high=float(high), n=n, log=log)


def _value(where: str, address: str, raw: Any):
    if address == "gears":
        if (
            not isinstance(raw, list)
            or len(raw) != 2
            or not all(isinstance(g, int) and not isinstance(g, bool) for g in raw)
        ):
            raise ScenarioError(where, f"expected a gear pair [from, to], got {_kind(raw)}")
        a, b = raw
        if not (1 <= a <= N_GEARS and 1 <= b <= N_GEARS) or a == b:
            raise ScenarioError(where, f"expected two different gears in 1..{N_GEARS}, got {raw}")
        return (a, b)
    if address.startswith("controller.") and isinstance(raw, int) and not isinstance(raw, bool):
        return raw  # integer ports (auto_shift, ...) keep their type
    value = _number(where, raw)
    if address == "road.grade" and abs(value) > 0.5:
        raise ScenarioError(where, f"a road grade must be within ±0.5 rad, got {value}")
    if address in ("controller.t_D", "controller.t_release", "controller.t_speed",
                   "controller.t_reinstate", "plant.M") and value <= 0:  # fmt: skip
        raise ScenarioError(where, f"expected a number > 0, got {value}")
    return value


# ---------------------------------------------------------------------- sampling
def _scaled(p: Parameter, u: np.ndarray) -> list:
    """Map u in [0, 1) to the parameter's values (a range: linear or log; values: strata)."""
    if p.values is not None:
        idx = np.minimum((u * len(p.values)).astype(int), len(p.values) - 1)
        return [p.values[i] for i in idx]
    if p.log:
        lo, hi = math.log(p.low), math.log(p.high)
        return [float(math.exp(lo + x * (hi - lo))) for x in u]
    return [float(p.low + x * (p.high - p.low)) for x in u]


#: sample methods of a sweep file: every combination, or n points of a space-filling design
SAMPLERS = ("grid", "lhs", "sobol")


def unit_sample(method: str, n: int, d: int, seed: int) -> np.ndarray:
    """n points in [0, 1)^d from scipy.stats.qmc, reproducible from `seed`:

    * ``lhs``: a Latin hypercube (McKay, Beckman & Conover 1979; ``qmc.LatinHypercube``): every
      dimension has exactly one point in each of its n equal strata, at a uniform position
      inside it, the strata paired at random between dimensions;
    * ``sobol``: a scrambled Sobol' sequence (Owen scrambling; ``qmc.Sobol``), whose first 2^m
      points fill the cube more evenly than a random or Latin-hypercube sample of that size
      (low discrepancy), so n must be a power of 2 (checked when the file is read).
    """
    from scipy.stats import qmc

    rng = np.random.default_rng(seed)
    if method == "lhs":
        return qmc.LatinHypercube(d=d, rng=rng).random(n)
    if method == "sobol":
        return qmc.Sobol(d=d, scramble=True, rng=rng).random(n)
    raise ValueError(f"unknown sample method {method!r}: expected one of {SAMPLERS[1:]}")


def sample_points(parameters: tuple[Parameter, ...], method: str, n: int, seed: int) -> list[dict]:
    """The points of an `lhs` or `sobol` sample: the unit sample mapped onto each parameter
    (a range linearly or logarithmically, a list of values by equal strata)."""
    u = unit_sample(method, n, len(parameters), seed)
    columns = [_scaled(p, u[:, j]) for j, p in enumerate(parameters)]
    return [{p.address: columns[j][i] for j, p in enumerate(parameters)} for i in range(n)]


def grid_points(parameters: tuple[Parameter, ...]) -> list[dict]:
    axes = []
    for p in parameters:
        if p.values is not None:
            axes.append(list(p.values))
        elif p.log:
            axes.append([float(v) for v in np.geomspace(p.low, p.high, p.n)])
        else:
            axes.append([float(v) for v in np.linspace(p.low, p.high, p.n)])
    return [dict(zip([p.address for p in parameters], combo, strict=True))
            for combo in itertools.product(*axes)]  # fmt: skip


def encode(value: Any) -> Any:
    """A parameter value as it goes into JSON and the CSV (gear pairs as "1-2")."""
    if isinstance(value, tuple):
        return f"{value[0]}-{value[1]}"
    return value


def point_id(values: dict) -> str:
    """A stable hash of a point's parameter values (addresses and exact float values)."""
    canon = json.dumps({k: encode(v) for k, v in values.items()}, sort_keys=True)
    return hashlib.sha256(canon.encode()).hexdigest()[:16]


# ---------------------------------------------------------------------- one point
def apply(base: Scenario, values: dict) -> Scenario:
    """The base scenario with a point's values applied."""
    plant_p = dict(base.plant.parameters)
    ctl_p = dict(base.controller.parameters)
    changes: dict[str, Any] = {}
    for address, value in values.items():
        role, _, port = address.partition(".")
        if role == "controller":
            if port == "t_D":
                for stage in ("t_release", "t_speed", "t_reinstate"):
                    ctl_p[stage] = value
            else:
                ctl_p[port] = value
        elif role == "plant":
            plant_p[port] = value
        elif address == "driver.torque_demand":
            changes["torque_demand"] = float(value)
        elif address == "road.grade":
            changes["grade"] = float(value)
        elif address == "initial.vehicle_speed":
            changes["initial_speed"] = float(value)
        elif address == "initial.motor_torque":
            changes["initial_torque"] = float(value)
        elif address == "gears":
            changes["initial_gear"] = int(value[0])
            changes["shifts"] = (dataclasses.replace(base.shifts[0], gear=int(value[1])),)
        else:  # pragma: no cover - addresses are checked at load
            raise ValueError(f"unknown address {address!r}")
    return dataclasses.replace(
        base,
        name=f"{base.name}@{point_id(values)}",
        plant=dataclasses.replace(base.plant, parameters=plant_p),
        controller=dataclasses.replace(base.controller, parameters=ctl_p),
        expectations=(),  # a sweep's constraints replace the base scenario's expectations
        **changes,
    )


class PointTimeoutError(Exception):
    """A point ran past its timeout (checked every 2000 communication steps)."""


class _Deadline:
    """master.run's progress callback: raises once past the deadline (inside the stepping
    loop, so that the master ends the run cleanly and terminates both slaves)."""

    def __init__(self, timeout: float) -> None:
        self.timeout = timeout
        self.t0 = time.perf_counter()
        self.fired = False

    def __call__(self, done: int, total: int) -> None:
        if self.fired or done >= total:
            return
        if time.perf_counter() - self.t0 > self.timeout:
            self.fired = True
            raise PointTimeoutError(f"timeout after {self.timeout:g} s at step {done}/{total}")


#: FMU files delivered to this worker by FmuFiles: sha256 → local path
_WORKER_FMUS: dict[str, str] = {}


def _local_fmus(scenario: Scenario, fmu_sha: dict[str, str]) -> Scenario:
    """The scenario with FMU paths on this worker (delivered by FmuFiles), when delivered."""
    changes = {}
    for role in ("plant", "controller"):
        local = _WORKER_FMUS.get(fmu_sha.get(role, ""))
        if local is not None:
            changes[role] = dataclasses.replace(getattr(scenario, role), fmu=Path(local))
    return dataclasses.replace(scenario, **changes) if changes else scenario


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().name)
    except (ImportError, ValueError):
        return f"pid{os.getpid()}"


#: how a point's FMUs are isolated from the worker: "warm" (a warm child per worker thread,
#: the default), "cold" (a fresh child per point), "none" (in the worker's process: a crash
#: of an FMU takes the worker down, and Dask retries the point once elsewhere)
ISOLATION = ("warm", "cold", "none")


def run_point(
    base: Scenario,
    values: dict,
    backend: str,
    timeout: float,
    shift: int,
    metrics: tuple[str, ...],
    fmu_sha: dict[str, str] | None = None,
    isolation: str = "warm",
) -> dict:
    """One sweep point, start to metrics; never raises for a failure of the point (the row
    says what failed). Runs on a Dask worker, or in-process.

    With the FMUs, the co-simulation runs in a child process (camt.orchestration.safety.
    isolation; a warm child that runs the worker's points one after another, see ISOLATION):
    a point whose
    FMU crashes, hangs or blows up its memory is a failed (or timed-out) row, and the worker,
    which never loads an FMU itself, goes on with the next point. The child computes the
    point's metrics too (point_figures), so that only the row's figures cross, not the trace.
    In-process (isolation "none"), the worker keeps the FMU libraries loaded from point to
    point (slaves.KEEP_LOADED; each point still gets fresh instances)."""
    import functools
    import warnings

    from camt.orchestration.cosim import master, slaves
    from camt.orchestration.running.runner import make_slaves
    from camt.orchestration.safety.isolation import FmuHangError, Limits, summarize_isolated

    t0 = time.perf_counter()
    row: dict[str, Any] = {"status": "ok", "error": "", "worker": _worker_name()}
    try:
        scenario = apply(base, values)
        if isolation not in ISOLATION:
            raise ValueError(f"isolation must be one of {ISOLATION}, got {isolation!r}")
        figures = functools.partial(point_figures, shift=shift, metrics=metrics)
        if backend == "fmu" and isolation != "none":
            scenario = _local_fmus(scenario, fmu_sha or {})
            result, found = summarize_isolated(scenario, figures, "fmu", Limits(wall_s=timeout),
                                               warm=isolation == "warm")  # fmt: skip
        else:
            if backend == "fmu":
                scenario = _local_fmus(scenario, fmu_sha or {})
                slaves.KEEP_LOADED = True  # this process runs point after point of them
            deadline = _Deadline(timeout)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                plant, controller = make_slaves(scenario, backend)
                result = master.run(scenario, plant, controller, progress=deadline)
            found = figures(scenario, result) if result.error is None else None
        if isinstance(result.error, PointTimeoutError | FmuHangError):
            row.update(status="timeout", error=_one_line(result.error))
        elif result.error is not None:
            row.update(status="failed", error=_one_line(result.error))
        elif isinstance(found, BaseException):  # the figures failed in the isolated child
            row.update(status="failed", error=_one_line(found))
        else:
            row.update(found)
    except Exception as exc:
        row.update(status="failed", error=_one_line(exc))
    row["wall_s"] = time.perf_counter() - t0
    return row


def point_figures(scenario: Scenario, result, shift: int, metrics: tuple[str, ...]) -> dict:
    """A finished run's part of its row: the sweep's metrics of shift `shift`, its flags and
    gears (camt.orchestration.metrics.shift), or status "failed" with why a metric is undefined."""
    from camt.orchestration.cosim import master
    from camt.orchestration.metrics.shift import shift_metrics
    from camt.orchestration.running.runner import plant_parameter_values
    from camt.plant.ports import parameters_from_ports

    columns = {n: result.trace[:, k] for k, n in enumerate(master.SIGNALS)}
    params = parameters_from_ports(plant_parameter_values(scenario))
    shifts = shift_metrics(columns, params)["shifts"]
    if shift >= len(shifts):
        why = f"the run had {len(shifts)} shift(s), the sweep reads shift {shift}"
        return {"status": "failed", "error": why}
    s = shifts[shift]
    row: dict[str, Any] = {}
    undefined = []
    for m in metrics:
        if m.startswith("stage_"):
            row[m] = float(s["stages"].get(m[len("stage_") :], 0.0))
        elif s.get(m) is None:  # e.g. a shift the run ended before it completed
            undefined.append(m)
        else:
            row[m] = float(s[m])
    if undefined:
        reason = s.get("reason") or s.get("outcome") or "not computed"
        what = ", ".join(undefined)
        row.update(status="failed", error=f"shift {shift}: {what} undefined: {reason}")
    for f in FLAGS:
        row[f] = bool(s[f])
    row["from_gear"], row["to_gear"] = s["from_gear"], s["to_gear"]
    return row


def _one_line(exc: BaseException) -> str:
    text = f"{type(exc).__name__}: {exc}"
    return " | ".join(line.strip() for line in text.splitlines() if line.strip())


# ---------------------------------------------------------------------- results file
def result_columns(sweep: Sweep) -> list[str]:
    return [
        "id", "point", *sweep.addresses, "status", "feasible", "violations", "wall_s",
        "worker", *sweep.metrics, *FLAGS, "from_gear", "to_gear", "error",
    ]  # fmt: skip


def judge(sweep: Sweep, row: dict) -> dict:
    """Add `feasible` and `violations` to a finished point's row."""
    if row["status"] != "ok":
        row["feasible"], row["violations"] = "", ""
        return row
    problems = []
    if not row.get("completed", False) or row.get("fault", False):
        problems.append("shift not completed" + (" (fault)" if row.get("fault") else ""))
    for c in sweep.constraints:
        v = c.violated(float(row.get(c.metric, math.nan)))
        if v:
            problems.append(v)
    row["feasible"] = not problems
    row["violations"] = "; ".join(problems)
    return row


def _cell(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return "" if value is None else str(encode(value))


class ResultsFile:
    """DIR/results.csv: header once, then one row appended and flushed per finished point."""

    def __init__(self, path: Path, columns: list[str]) -> None:
        self.path, self.columns = path, columns
        new = not path.exists() or path.stat().st_size == 0
        self._f = open(path, "a", newline="")  # noqa: SIM115 - open for the sweep's duration
        self._w = csv.writer(self._f)
        if new:
            self._w.writerow(columns)
            self._flush()

    def _flush(self) -> None:
        self._f.flush()
        os.fsync(self._f.fileno())

    def append(self, row: dict) -> None:
        self.append_all([row])

    def append_all(self, rows: list[dict]) -> None:
        """The rows, then one flush and fsync (a chunk's rows arrive together)."""
        for row in rows:
            self._w.writerow([_cell(row.get(c)) for c in self.columns])
        self._flush()

    def close(self) -> None:
        self._f.close()


def _prepare_out(sweep: Sweep, out: Path, backend: str, resume: bool) -> set[str]:
    """Check DIR against this sweep; return the ids of points already done (--resume)."""
    results = out / "results.csv"
    manifest_path = out / "sweep.json"
    manifest = {
        "sweep": str(sweep.path),
        "sweep_sha256": sweep.sha256,
        "base": str(sweep.base.path),
        "base_sha256": sweep.base.sha256,
        "backend": backend,
        "method": sweep.method,
        "seed": sweep.seed,
        "parameters": list(sweep.addresses),
        "metrics": list(sweep.metrics),
        "points": len(sweep.points),
    }
    where = f"{out}"
    if results.exists() and read_results(results)[1]:
        if not resume:
            raise ScenarioError(
                where, "results.csv exists: pass --resume to continue it, or choose another --out"
            )
        old = json.loads(manifest_path.read_text()) if manifest_path.exists() else {}
        for key in ("base_sha256", "backend", "parameters", "metrics"):
            if old.get(key) != manifest[key]:
                raise ScenarioError(
                    where,
                    f"cannot resume: the results were made with a different {key} "
                    f"({old.get(key)!r}, now {manifest[key]!r}); choose another --out",
                )
        header, rows = read_results(results)
        if header != result_columns(sweep):
            raise ScenarioError(where, "cannot resume: results.csv has other columns")
        # rewrite without a row cut short by a kill, so that appending stays well-formed
        tmp = results.with_suffix(".csv.tmp")
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(header)
            for r in rows:
                w.writerow([r[c] for c in header])
        tmp.replace(results)
        done = {r["id"] for r in rows}
    else:
        done = set()
        results.unlink(missing_ok=True)  # nothing (or only a header) from an earlier start
    out.mkdir(parents=True, exist_ok=True)
    manifest_path.write_text(json.dumps(manifest, indent=2) + "\n")
    return done


# ---------------------------------------------------------------------- progress
class SweepProgress:
    """One line on stderr: done/total, failed, points per second, ETA (a TTY, or forced)."""

    def __init__(self, total: int, enabled: bool, skipped: int = 0) -> None:
        self.total, self.enabled, self.skipped = total, enabled, skipped
        self.t0 = time.perf_counter()
        self.done = self.failed = 0
        self._last = 0.0

    def update(self, failed: bool) -> None:
        self.done += 1
        self.failed += int(failed)
        now = time.perf_counter()
        if self.enabled and (now - self._last > 0.2 or self.done == self.total):
            self._last = now
            self._print(now)

    def _print(self, now: float) -> None:
        elapsed = now - self.t0
        rate = self.done / elapsed if elapsed > 0 else 0.0
        left = self.total - self.done
        eta = f"{left / rate:5.0f} s" if rate > 0 else "    ?"
        frac = self.done / self.total if self.total else 1.0
        bar = "#" * int(25 * frac)
        end = "\n" if self.done >= self.total else ""
        print(
            f"\r  [{bar:<25}] {self.done}/{self.total} done, {self.failed} failed, "
            f"{rate:.2f} points/s, ETA {eta}",
            end=end,
            file=sys.stderr,
            flush=True,
        )


# ---------------------------------------------------------------------- the sweep
@dataclass
class SweepOutcome:
    out_dir: Path
    total: int  # points in the sweep
    skipped: int  # already in results.csv (--resume)
    ran: int
    failed: int  # failed or timed out in this run
    wall_s: float
    workers: int
    startup_s: float = 0.0  # of wall_s: until the cluster was up and the FMUs delivered
    last_s: float = 0.0  # of wall_s: until the last point's row was written (then: report)
    #: CPU time of this process (the client; with a LocalCluster, the scheduler too) from
    #: the cluster up to the last row: what the sweep's own bookkeeping costs the points
    points_cpu_s: float = 0.0
    #: CPU time of the workers with their children (warm children) over the same span
    #: (worker_cpu_s of each, summed; 0 when a worker could not be asked)
    workers_cpu_s: float = 0.0
    #: Dask tasks the points went in (chunk_sizes)
    tasks: int = 0

    @property
    def points_per_s(self) -> float:
        return self.ran / self.wall_s if self.wall_s > 0 else 0.0


#: the longest a worker's plugin waits for its warm child's imports [s] (~1 s; a slow
#: machine's points then wait for the child themselves)
WARM_START_WAIT_S = 30.0


class FmuFiles:
    """What the Dask worker plugin FmuFilesPlugin does: delivers the FMU files to every
    worker once (local directory, keyed by SHA-256), so that a worker on another machine
    needs no shared file system, and gets the worker ready for its first point."""

    name = "camt-fmus"

    def __init__(self, files: dict[str, tuple[str, bytes]], isolation: str = "warm") -> None:
        self.files = files  # sha256 → (file name, content)
        self.isolation = isolation

    def setup(self, worker) -> None:
        root = Path(worker.local_directory) / "camt-fmus"
        for sha, (fname, data) in self.files.items():
            target = root / sha / fname
            if not target.exists():
                target.parent.mkdir(parents=True, exist_ok=True)
                tmp = target.with_suffix(".part")
                tmp.write_bytes(data)
                tmp.replace(target)
            _WORKER_FMUS[sha] = str(target)
        # what the first point would otherwise wait for, while the cluster starts up
        if self.isolation == "warm":
            from camt.orchestration.safety.isolation import prestart_warm_child

            # ready before the worker takes its first point: the sweep's points then start
            # with every child imported (SweepOutcome.startup_s includes them)
            prestart_warm_child(wait_s=WARM_START_WAIT_S)
        else:
            # a point's imports, as a warm child has them before it says it is ready (scipy.
            # signal: what shift.lowpass_10hz imports on first use, 1-2 s of CPU)
            import scipy.signal  # noqa: F401

            from camt.orchestration.metrics import shift  # noqa: F401
            from camt.orchestration.running import runner  # noqa: F401


@functools.cache
def _plugin_class() -> type:
    """FmuFilesPlugin: FmuFiles as a distributed WorkerPlugin (register_plugin takes only
    its subclasses), made on first use so that importing this module imports no distributed.
    Named as a module attribute (PEP 562 __getattr__ below), so that it pickles by name."""
    from distributed.diagnostics.plugin import WorkerPlugin

    cls = type("FmuFilesPlugin", (FmuFiles, WorkerPlugin), {"__module__": __name__})
    cls.__doc__ = FmuFiles.__doc__
    globals()["FmuFilesPlugin"] = cls
    return cls


def __getattr__(name: str):
    if name == "FmuFilesPlugin":
        return _plugin_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _fmu_payload(sweep: Sweep) -> tuple[dict[str, str], dict[str, tuple[str, bytes]]]:
    shas, files = {}, {}
    for role in ("plant", "controller"):
        path = getattr(sweep.base, role).fmu
        data = path.read_bytes()
        sha = hashlib.sha256(data).hexdigest()
        shas[role] = sha
        files[sha] = (path.name, data)
    return shas, files


def run_sweep(
    sweep: Sweep,
    out: Path,
    backend: str = "fmu",
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    timeout: float | None = None,
    progress: bool = False,
    quiet: bool = False,
    isolation: str = "warm",
) -> SweepOutcome:
    """Run every point not yet in DIR/results.csv on Dask, then write the report
    (isolation: see ISOLATION)."""
    from camt.orchestration.running.runner import check_ports, ensure_default_fmus
    from camt.orchestration.studies.sweep_report import write_report

    done = _prepare_out(sweep, out, backend, resume)
    todo = [(i, p) for i, p in enumerate(sweep.points) if point_id(p) not in done]
    timeout = sweep.timeout if timeout is None else timeout
    fmu_sha: dict[str, str] = {}
    files: dict[str, tuple[str, bytes]] = {}
    if backend == "fmu":
        ensure_default_fmus(sweep.base, quiet)  # built once, here, before anything is submitted
        check_ports(sweep.base)
        for p in sweep.parameters:  # the varied parameters exist in the FMUs too
            role, _, port = p.address.partition(".")
            if role in ("plant", "controller") and port != "t_D":
                probe = apply(sweep.base, {p.address: sweep.points[0][p.address]})
                check_ports(probe)
        fmu_sha, files = _fmu_payload(sweep)

    results = ResultsFile(out / "results.csv", result_columns(sweep))
    bar = SweepProgress(len(todo), progress, skipped=len(done))
    failed = 0
    t0 = time.perf_counter()
    n_workers = 0
    # perf_counter (and process_time) when the cluster was up, when the last row was written
    marks = {"ready": t0, "last": t0, "ready_cpu": 0.0, "last_cpu": 0.0, "workers_cpu": 0.0,
             "tasks": 0}  # fmt: skip
    try:
        if todo:
            n_workers, failed = _run_on_dask(
                sweep, todo, backend, timeout, fmu_sha, files, workers, scheduler, results, bar,
                isolation, marks,
            )  # fmt: skip
    finally:
        results.close()
    wall = time.perf_counter() - t0
    write_report(sweep, out)
    return SweepOutcome(out, len(sweep.points), len(done), len(todo), failed, wall, n_workers,
                        marks["ready"] - t0, marks["last"] - t0,
                        marks["last_cpu"] - marks["ready_cpu"], marks["workers_cpu"],
                        marks["tasks"])  # fmt: skip


#: Dask settings of a sweep's client and LocalCluster (a LocalCluster's nannies pass them on
#: to their workers). Diagnostics that cost the points CPU: measured idle, a 2-worker
#: LocalCluster with the defaults takes ~90 ms/s of CPU in the parent (client, scheduler,
#: nannies) and ~30 ms/s in each worker — ~8 % of 2 cores — and with these ~22 ms/s and
#: ~9 ms/s (make bench-sweep reports the idle figures).
DASK_CONFIG = {
    # a point whose worker died runs once more elsewhere, then it is a failed row
    "distributed.scheduler.allowed-failures": 1,
    # one task on a worker at a time (the default, 1.1, gives a 1-thread worker a second one
    # to queue): a worker that dies then takes only the task that killed it towards its
    # allowed failures, not an innocent queued one too; with chunks, the worker's wait for
    # its next task is a round trip per chunk
    "distributed.scheduler.worker-saturation": 1.0,
    # the workers' statistical profiler samples every thread every 10 ms: ~15 ms of a
    # worker's CPU per point, for a dashboard a LocalCluster does not even serve
    "distributed.worker.profile.enabled": False,
    # every server (scheduler, nanny, worker) wakes every 20 ms only to time its event loop
    # (a warning when it was blocked for seconds): the largest idle cost
    "distributed.admin.tick.interval": "1s",
    # psutil's CPU, memory, disk and network counters for the dashboard, every 0.5 s in
    # every server; the memory limits do not use it (distributed.worker.memory.*, untouched)
    "distributed.admin.system-monitor.interval": "5s",
    # a LocalCluster closes a worker's nanny for good when, this long after the worker left
    # the scheduler, no worker of its name is back (distributed's default, 15 s): a point
    # that kills its worker again and again (the scheduler's retry, then the chunk's points
    # one by one) left the check to meet the worker mid-restart, closed its nanny, and the
    # sweep waited for a worker forever (1 run in 3 with 1 worker); _WorkerWatch reopens
    # such a worker, and this keeps it from being closed in the first place
    "distributed.deploy.lost-worker-timeout": "1h",
}

#: how often [s] a sweep checks its cluster while it waits for a task (_WorkerWatch)
WATCH_INTERVAL_S = 2.0
#: how long [s] a sweep waits with points left and no worker at all before it gives up
#: (NoWorkersError): a LocalCluster restarts a dead worker in ~3 s, a user's cluster may be
#: restarting its workers
NO_WORKERS_TIMEOUT_S = 120.0


class NoWorkersError(RuntimeError):
    """The sweep's Dask cluster has had no worker for NO_WORKERS_TIMEOUT_S with points left:
    the rows of the finished points are in results.csv, `--resume` runs the rest."""


class _WorkerWatch:
    """What _run_on_dask does while it waits for a task, every WATCH_INTERVAL_S: reopens the
    workers of its own LocalCluster that the cluster closed (see DASK_CONFIG's
    lost-worker-timeout), and raises NoWorkersError once the scheduler has had no worker
    for `timeout` seconds — a sweep that cannot go on says so instead of waiting forever."""

    def __init__(self, client, cluster, n_workers: int, timeout: float, where: str,
                 points_left) -> None:  # fmt: skip
        self.client, self.cluster, self.n_workers = client, cluster, n_workers
        self.timeout, self.where = timeout, where
        self.points_left = points_left  # () -> the points not yet done, for the message
        self.last_seen = time.monotonic()
        self.next_check = self.last_seen + WATCH_INTERVAL_S

    def __call__(self) -> None:
        now = time.monotonic()
        if now < self.next_check:
            return
        self.next_check = now + WATCH_INTERVAL_S
        if self.cluster is not None and len(self.cluster.workers) < self.n_workers:
            self.cluster.scale(self.n_workers)  # its worker_spec still names the closed ones
        if self.client.scheduler_info()["workers"]:
            self.last_seen = now
        elif now - self.last_seen > self.timeout:
            raise NoWorkersError(
                f"{self.where}: no Dask worker for {now - self.last_seen:.0f} s with "
                f"{self.points_left()} point(s) left; the finished points are in results.csv "
                "(--resume runs the rest)"
            )


def _completed(pending, watch: _WorkerWatch, poll_s: float = 0.05):
    """The futures of the distributed.as_completed `pending` as they finish (futures added
    to it meanwhile included), calling `watch` while none is ready (as_completed's own
    iterator waits without end)."""
    while not pending.is_empty():
        if pending.has_ready():
            yield next(pending)
        else:
            watch()
            time.sleep(poll_s)


def _run_on_dask(sweep, todo, backend, timeout, fmu_sha, files, workers, scheduler, results, bar,
                 isolation="warm", marks=None):  # fmt: skip
    import logging

    import dask
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    with dask.config.set(DASK_CONFIG):
        if scheduler is None:
            n = workers or os.cpu_count() or 1
            cluster = LocalCluster(
                n_workers=n,
                threads_per_worker=1,  # the slaves are Python: one point per process at a time
                processes=True,
                dashboard_address=None,
                silence_logs=logging.ERROR,
            )
            client = Client(cluster)
        else:
            client = Client(scheduler)
        try:
            if files:
                client.register_plugin(_plugin_class()(files, isolation))
            n_workers = len(client.scheduler_info().get("workers", {}))
            marks = {} if marks is None else marks
            marks["tasks"] = 0
            workers_cpu = _workers_cpu_s(client)
            marks["ready"], marks["ready_cpu"] = time.perf_counter(), time.process_time()
            sizes = chunk_sizes(len(todo), max(n_workers, 1))
            args = (sweep, backend, timeout, fmu_sha, isolation)
            starts = itertools.accumulate(sizes, initial=0)
            chunks = [todo[k : k + size] for k, size in zip(starts, sizes, strict=False)]
            futures = {_submit(client, chunk, *args): chunk for chunk in chunks}
            pending = as_completed(futures)
            where = f"scheduler {scheduler}" if scheduler else f"LocalCluster of {n} workers"
            failed = 0

            def points_left() -> int:
                return sum(len(chunk) for chunk in futures.values())

            watch = _WorkerWatch(client, cluster, n_workers, NO_WORKERS_TIMEOUT_S, where,
                                 points_left)  # fmt: skip
            for fut in _completed(pending, watch):
                chunk = futures.pop(fut)
                try:
                    rows = fut.result()
                except Exception as exc:  # the worker died under the point (KilledWorker), ...
                    if len(chunk) > 1:  # which point was it? each once more, on its own
                        fut.release()
                        for item in chunk:
                            single = _submit(client, [item], *args)
                            futures[single] = [item]
                            pending.add(single)
                        marks["tasks"] += len(chunk)
                        continue
                    rows = [{"status": "failed", "error": f"worker lost: {_one_line(exc)}"}]
                for (i, values), row in zip(chunk, rows, strict=True):
                    row.update(id=point_id(values), point=i, **values)
                    judge(sweep, row)
                    bad = row["status"] != "ok"
                    failed += int(bad)
                    bar.update(bad)
                results.append_all(rows)
                fut.release()
                marks["last"], marks["last_cpu"] = time.perf_counter(), time.process_time()
            marks["tasks"] += len(chunks)
            marks["workers_cpu"] = _cpu_since(workers_cpu, _workers_cpu_s(client))
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    return n_workers, failed


def _submit(client, chunk: list[tuple[int, dict]], sweep: Sweep, backend: str, timeout: float,
            fmu_sha: dict[str, str], isolation: str):  # fmt: skip
    """One Dask task: run_points over the chunk's points (key: camt-point-ID for one point,
    camt-points-ID-ID-... for more; the scheduler retries it once when its worker dies)."""
    ids = [point_id(values) for _, values in chunk]
    key = f"camt-point-{ids[0]}" if len(ids) == 1 else f"camt-points-{'-'.join(ids)}"
    return client.submit(
        run_points, sweep.base, [values for _, values in chunk], backend, timeout, sweep.shift,
        sweep.metrics, fmu_sha, isolation, key=key, pure=False, retries=0,
    )  # fmt: skip


def worker_cpu_s() -> float:
    """CPU time [s] of this process, its live children (a worker's warm child) and its
    children that ended (replaced warm children): what a worker spent, run on it."""
    import resource

    import psutil

    total = 0.0
    for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN):
        usage = resource.getrusage(who)
        total += usage.ru_utime + usage.ru_stime
    for child in psutil.Process().children(recursive=True):
        try:
            times = child.cpu_times()
        except psutil.Error:  # ended meanwhile (then in RUSAGE_CHILDREN once reaped)
            continue
        total += times.user + times.system
    return total


def _workers_cpu_s(client) -> dict[str, float]:
    """worker_cpu_s of every worker, by address (empty when they cannot be asked)."""
    try:
        return client.run(worker_cpu_s)
    except Exception:  # a worker that is gone, a cluster that forbids run: no figure
        return {}


def _cpu_since(before: dict[str, float], after: dict[str, float]) -> float:
    """CPU [s] the workers present at both moments spent in between."""
    return sum(after[w] - before[w] for w in after.keys() & before.keys())


#: the most points one Dask task runs (see chunk_sizes)
MAX_CHUNK = 8


def chunk_sizes(n_points: int, n_workers: int) -> list[int]:
    """Points per Dask task, in submission order (they sum to n_points). A task costs the
    scheduler and the client ~12 ms of CPU and the worker ~8 ms (measured on 2 cores with
    the sweep's DASK_CONFIG), a tenth of a point: points go in chunks, each of up to
    MAX_CHUNK and at most 1/(2 n_workers) of the points still left, so that the chunks
    shrink to single points towards the end (guided self-scheduling: a worker that runs out
    of work waits for at most about one point of another's, instead of up to a whole chunk
    — with 2 workers and chunks of 8, up to 8 % of a 96-point sweep).

    In-process points (isolation "none") too: their crash kills the worker, and the
    scheduler's retry of the chunk elsewhere kills that one too, but _run_on_dask then runs
    each of the chunk's points once more on its own, so that only the point that crashed
    is reported lost (at the price of two more worker restarts per such point) — the same
    rows as one point per task."""
    sizes = []
    left = n_points
    while left > 0:
        size = max(1, min(MAX_CHUNK, left // (2 * n_workers)))
        sizes.append(size)
        left -= size
    return sizes


def chunk_size(n_points: int, n_workers: int) -> int:
    """The first (largest) of chunk_sizes: points per Dask task at the start of a sweep."""
    sizes = chunk_sizes(n_points, n_workers)
    return sizes[0] if sizes else 1


def run_points(base: Scenario, points: list[dict], *args) -> list[dict]:
    """run_point for each of `points` in turn (one Dask task: see chunk_sizes)."""
    return [run_point(base, values, *args) for values in points]


def run_points_locally(sweep: Sweep, backend: str = "monolithic") -> list[dict]:
    """Every point in this process, one after the other (the reference for the tests)."""
    rows = []
    for i, values in enumerate(sweep.points):
        row = run_point(sweep.base, values, backend, sweep.timeout, sweep.shift, sweep.metrics)
        row.update(id=point_id(values), point=i, **values)
        rows.append(judge(sweep, row))
    return rows
