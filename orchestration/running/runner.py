"""`camt run`: a scenario through the co-simulation (or the monolithic reference) to files.

Writes into the output folder, also when the run fails (what was computed is kept):
`traces.csv` (header = signal names, first column time), `metrics.json`,
`speeds_accel_jerk.png`, and `run.json` (FMU SHA-256s and GUIDs, versions, scenario hash,
step, coupling, wall time, steps, error).
"""

from __future__ import annotations

import hashlib
import json
import math
import platform
import subprocess
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import camt
from camt import paths
from camt.orchestration.cosim import master
from camt.orchestration.cosim.slaves import (
    FmuSlave,
    PythonController,
    PythonPlant,
    SlaveError,
    absent_signals,
)
from camt.orchestration.metrics.energy_check import energy_balance
from camt.orchestration.metrics.replay import controller_events, plant_accounts
from camt.orchestration.metrics.shift import jsonable, shift_metrics
from camt.orchestration.scenario.language import DEFAULT_FMUS, Scenario, ScenarioError

VERSION = camt.__version__


@dataclass
class Outcome:
    exit_code: int
    result: master.RunResult
    metrics: dict
    out_dir: Path
    failures: list[str]


def plant_parameter_values(scenario: Scenario) -> dict:
    """The plant's parameter ports: the scenario's parameters plus the initial operating point."""
    values = dict(scenario.plant.parameters)
    torque = scenario.initial_torque
    if torque is None:
        d = scenario.torque_demand
        torque = (d if isinstance(d, float) else d(0.0)) if scenario.initial_gear else 0.0
    g = scenario.grade
    values.update(
        initial_gear=scenario.initial_gear,
        initial_vehicle_speed=scenario.initial_speed,
        initial_motor_torque=torque,
        initial_road_grade=g if isinstance(g, float) else g(0.0),
    )
    return values


def check_sample_rate(scenario: Scenario) -> str | None:
    """The ω_c·h problem of camt.orchestration.scenario.plausibility as text, or None."""
    from camt.orchestration.scenario.plausibility import problems

    return next((str(p) for p in problems(scenario) if "omega_c*h" in p.message), None)


def check_ports(scenario: Scenario) -> None:
    """Each FMU against the contract, before anything is loaded: the conformance check of
    `camt check-fmu` (it inspects the archive first, camt.orchestration.safety.fmu_archive, and
    compares
    its SHA-256 with `plant.sha256` / `controller.sha256` when the scenario requires one),
    then the scenario's parameters: each a parameter of the FMU (by its contract name,
    mapped, or by the FMU's own name; else the error names the closest), of a kind its type
    takes; and no shift trigger on a signal the FMUs do not provide (an absent optional
    output never crosses a threshold)."""
    from camt.orchestration.interop.conformance import check_fmu, parameter_name_problem

    for role, component in (("plant", scenario.plant), ("controller", scenario.controller)):
        expected = component.sha256
        report = check_fmu(component.fmu, role, component.port_map, sha256=expected)
        error = report.first_error()
        if error is not None and expected and report.sha256 not in (None, expected):
            raise ScenarioError(
                f"{scenario.path}: {role}.sha256",
                f"{component.fmu}: the file's SHA-256 is {report.sha256}, "
                f"the scenario requires {expected}",
            )
        if error is not None and error.message.startswith("port map key"):
            raise ScenarioError(
                f"{scenario.path}: {role}.port_map.{error.port}",
                f"{component.fmu.name}: {error.message}",
            )
        if error is not None:
            port = f"{error.port}: " if error.port else ""
            raise ScenarioError(
                f"{scenario.path}: {role}.fmu", f"{component.fmu.name}: {port}{error.message}"
            )
        variables = {v.name: v for v in report.model_description.modelVariables}
        values = plant_parameter_values(scenario) if role == "plant" else component.parameters
        for key, value in values.items():
            name = component.fmu.name
            problem = parameter_name_problem(variables, key, value, component.port_map, name)
            if problem is not None:
                raise ScenarioError(f"{scenario.path}: {_parameter_key(role, key)}", problem)
    absent = absent_signals(scenario)
    for k, shift in enumerate(scenario.shifts):
        if shift.signal in absent:
            raise ScenarioError(
                f"{scenario.path}: driver.shifts[{k}].when.signal",
                f"{shift.signal!r} is an optional output the plant FMU does not have (absent, "
                "NaN): the trigger could never fire; trigger on a signal it has",
            )


#: the scenario key each plant parameter that the run sets from the scenario comes from
_INITIAL_KEYS = {"initial_gear": "initial.gear", "initial_vehicle_speed": "initial.vehicle_speed",
                 "initial_motor_torque": "initial.motor_torque",
                 "initial_road_grade": "road.grade"}  # fmt: skip


def _parameter_key(role: str, key: str) -> str:
    if role == "plant" and key in _INITIAL_KEYS:
        return _INITIAL_KEYS[key]
    return f"{role}.parameters.{key}"


def contract_plant_parameters(scenario: Scenario) -> dict:
    """:func:`plant_parameter_values` by contract name only: what the project's own
    plant model (metrics, plots) can take. A value given under a name the port map maps to
    is given back its contract name; a parameter only the FMU has (a third party's own,
    e.g. `slip_tol`) is the FMU's business and left out."""
    from camt.plant.ports import PORTS

    contract = {p.name for p in PORTS if p.causality == "parameter"}
    back = {fmu: name for name, fmu in scenario.plant.port_map.items()}
    values = {}
    for key, value in plant_parameter_values(scenario).items():
        name = key if key in contract else back.get(key)
        if name in contract:
            values[name] = value
    return values


def _sources_mtime() -> float:
    """The newest modification time of the files the project's FMUs are built from (the C
    cores, the FMI layer, the port declarations, the builder)."""
    from camt.fmus.build import source_files

    return max(f.stat().st_mtime for f in source_files())


#: the FMI 3.0 builds of the project's FMUs, next to the FMI 2.0 ones (`make fmus`)
FMI3_NAMES = ("CamtPlant-fmi3.fmu", "ShiftController-fmi3.fmu")


def ensure_default_fmus(scenario: Scenario, quiet: bool) -> None:
    """(Re)build the project's FMUs when a scenario uses them — by default, or named by their
    path in the project's build folder (the FMI 3.0 scenarios do) — and they are missing or
    older than their sources, so that a run never uses a stale packed copy."""
    folder = DEFAULT_FMUS["plant"].parent
    fmi2 = {p.resolve() for p in DEFAULT_FMUS.values()}
    fmi3 = {(folder / name).resolve() for name in FMI3_NAMES}
    named = {Path(c.fmu).resolve() for c in (scenario.plant, scenario.controller) if c.fmu}
    default = any(c.default_fmu for c in (scenario.plant, scenario.controller))
    if (default or named & fmi2) and _stale(list(DEFAULT_FMUS.values())):
        _build_default_fmus(folder, quiet)
    if named & fmi3 and _stale([folder / name for name in FMI3_NAMES]):
        _build_fmi3_fmus(folder, quiet)


def ensure_fmus_built(quiet: bool) -> Path:
    """The folder of the project's FMUs, FMI 2.0 and FMI 3.0, each (re)built first when
    missing or stale (`camt fmus`)."""
    folder = DEFAULT_FMUS["plant"].parent
    if _stale(list(DEFAULT_FMUS.values())):
        _build_default_fmus(folder, quiet)
    if _stale([folder / name for name in FMI3_NAMES]):
        _build_fmi3_fmus(folder, True)
    return folder


def _build_fmi3_fmus(folder: Path, quiet: bool) -> None:
    if not quiet:
        print(f"building the FMI 3.0 FMUs into {folder} (missing or older than their sources) ...",
              file=sys.stderr)  # fmt: skip
    proc = subprocess.run([sys.executable, "-m", "camt.fmus.build_fmi3", "--out", str(folder)],
                          capture_output=True, text=True)  # fmt: skip
    if proc.returncode != 0:
        raise RuntimeError(f"building the FMI 3.0 FMUs failed:\n{proc.stdout}{proc.stderr}")


def _stale(fmus: list[Path]) -> bool:
    """Whether any of the project's `fmus` must be built: missing, or — in a checkout, where
    the sources change — older than the newest source. An installed package's FMUs were
    built with the wheel from the sources it carries, and are never stale."""
    if not all(f.is_file() for f in fmus):
        return True
    if paths.checkout() is None:
        return False
    newest = _sources_mtime()
    return any(f.stat().st_mtime < newest for f in fmus)


def _build_default_fmus(folder: Path, quiet: bool) -> None:
    if not quiet:
        print(f"building the default FMUs into {folder} (missing or older than their sources) ...",
              file=sys.stderr)  # fmt: skip
    build_fmus(folder)


def build_fmus(out: Path) -> None:
    """`python -m camt.fmus.build --out OUT` in a child process: the builder imports and
    instantiates the adapters, which must not leave FMU modules in this (host) process."""
    proc = subprocess.run(
        [sys.executable, "-m", "camt.fmus.build", "--out", str(out)], capture_output=True, text=True
    )
    if proc.returncode != 0:
        raise RuntimeError(f"building the FMUs failed:\n{proc.stdout}{proc.stderr}")


def make_slaves(scenario: Scenario, backend: str):
    if backend == "monolithic":
        return PythonPlant(plant_parameter_values(scenario)), PythonController(
            scenario.controller.parameters
        )
    plant = FmuSlave(scenario.plant.fmu, "plant", plant_parameter_values(scenario),
                     scenario.plant.port_map, "plant",
                     early_return=scenario.events == "align")  # fmt: skip
    try:
        controller = FmuSlave(scenario.controller.fmu, "controller",
                              scenario.controller.parameters, scenario.controller.port_map,
                              "controller", undriven=plant.absent_outputs)  # fmt: skip
    except BaseException:
        plant.terminate()  # the plant instance is not left behind
        raise
    return plant, controller


class Progress:
    """A one-line progress bar on stderr (only on a terminal, and not with --quiet)."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled and sys.stderr.isatty()
        self.t0 = time.perf_counter()

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self.t0
        if elapsed < 2.0 and done < total:
            return  # short runs stay quiet
        frac = done / total
        eta = elapsed * (1 - frac) / frac if frac > 0 else math.inf
        bar = "#" * int(30 * frac)
        end = "\n" if done >= total else ""
        print(
            f"\r  [{bar:<30}] {100 * frac:5.1f} %  ETA {eta:5.1f} s",
            end=end,
            file=sys.stderr,
            flush=True,
        )


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def write_trace(path: Path, trace: np.ndarray, signals: tuple[str, ...] | None = None) -> None:
    """traces.csv: time first, then `signals` (default: every signal), full precision."""
    names = ["time", *(s for s in (signals or master.SIGNALS[1:]) if s != "time")]
    columns = [master.SIGNALS.index(n) for n in names]
    np.savetxt(
        path, trace[:, columns], delimiter=",", header=",".join(names), comments="", fmt="%.17g"
    )


def check_signals(scenario: Scenario) -> None:
    """Every name in record.signals is a signal of the trace."""
    import difflib

    for name in scenario.signals or ():
        if name not in master.SIGNALS:
            close = difflib.get_close_matches(name, master.SIGNALS, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ScenarioError(f"{scenario.path}: record.signals", f"no signal {name!r}{hint}")


def read_trace(path: Path) -> dict[str, np.ndarray]:
    """traces.csv as signal name → column."""
    with open(path) as f:
        names = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {n: data[:, k] for k, n in enumerate(names)}


def prepare(scenario: Scenario, backend: str, quiet: bool) -> list[str]:
    """Everything checked before a run: signals, the default FMUs built and current, ports,
    plausibility (camt.orchestration.scenario.plausibility: an error unless `scenario.force`, then a
    warning). Raises ScenarioError; loads no FMU. Returns the plausibility problems overridden
    by --force (as text)."""
    check_signals(scenario)
    if backend == "fmu":
        ensure_default_fmus(scenario, quiet)
        check_ports(scenario)
    forced = check_plausible(scenario)
    if forced:  # also with --quiet: the run is known to be implausible
        for text in forced:
            print(f"warning (--force): {text}", file=sys.stderr)
    return forced


def check_plausible(scenario: Scenario) -> list[str]:
    """The plausibility problems as one ScenarioError (all of them, each with what to write
    instead), or, with `scenario.force`, as the list of texts that run.json records."""
    from camt.orchestration.scenario.plausibility import problems

    found = problems(scenario)
    if found and not scenario.force:
        first, rest = found[0], found[1:]
        more = "".join(f"\n  {p}" for p in rest)
        hint = "\n  (camt run --force runs it anyway)"
        raise ScenarioError(first.where, f"{first.message}{more}{hint}")
    return [str(p) for p in found]


def simulate(
    scenario: Scenario,
    backend: str,
    quiet: bool = True,
    rows: np.ndarray | None = None,
    on_slaves: Callable[[], None] | None = None,
) -> master.RunResult:
    """Make the slaves and run the master; a slave that fails already while being created
    (e.g. fmi2Instantiate) is a RunResult with that error and no rows, like any failure.
    `rows`: see master.run; `on_slaves`: called once the slaves exist (the isolated child
    measures its address space there)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the sample-rate warning was reported by prepare()
        try:
            plant, controller = make_slaves(scenario, backend)
        except SlaveError as exc:
            empty = np.empty((0, len(master.SIGNALS)))
            return master.RunResult(empty, 0, 0.0, 0.0, error=exc)
        if on_slaves is not None:
            on_slaves()
        return master.run(scenario, plant, controller, progress=Progress(not quiet), rows=rows)


def run_scenario(
    scenario: Scenario, out_dir: Path, backend: str = "fmu", quiet: bool = False, plot: bool = True
) -> Outcome:
    """Run, write every output, return the outcome (exit code 0 ok, 1 run failed)."""
    prepare(scenario, backend, quiet)
    out_dir.mkdir(parents=True, exist_ok=True)
    result = simulate(scenario, backend, quiet)
    return write_outputs(scenario, out_dir, backend, result, plot)


def write_outputs(
    scenario: Scenario,
    out_dir: Path,
    backend: str,
    result: master.RunResult,
    plot: bool = True,
    manifest_extra: dict | None = None,
) -> Outcome:
    """traces.csv, metrics.json, the plot and run.json for a finished or failed run (the
    in-process run and the parent of an isolated one write the same files)."""
    from camt.plant.ports import parameters_from_ports

    out_dir.mkdir(parents=True, exist_ok=True)
    recorded = result.trace[:: scenario.record_every]
    if result.event_rows is not None and len(result.event_rows):
        # events: align — the rows at the plant's events among the recorded ones, in time
        # order (metrics and plots read the communication grid, result.trace)
        recorded = np.concatenate([recorded, result.event_rows])
        recorded = recorded[np.argsort(recorded[:, 0], kind="stable")]
    write_trace(out_dir / "traces.csv", recorded, scenario.signals)
    columns = {n: result.trace[:, k] for k, n in enumerate(master.SIGNALS)}
    plant_params = parameters_from_ports(contract_plant_parameters(scenario))
    failed = result.error is not None
    metrics: dict = {"shifts": [], "summary": {}}
    try:
        if len(result.trace) > 1:
            # the plant's exact energy account by kind, which its outputs do not carry
            accounts = {**columns, **plant_accounts(scenario, result)}
            args = (accounts, plant_params, _controller_params(scenario))
            given = {"requests": scenario.shifts, "run_failed": failed}
            metrics = shift_metrics(*args, events=result.controller_events, **given)
            if metrics["summary"]["not_completed"] and not result.controller_events:
                # the reasons are the controller's events: replayed only when needed
                events = controller_events(scenario, result)
                metrics = shift_metrics(*args, events=events, **given)
    except Exception as exc:  # a failed run's partial trace: best effort, the error comes first
        if not failed:
            raise
        metrics["not_computed"] = f"{type(exc).__name__}: {exc}"
    failures = check_expectations(scenario, metrics)
    metrics["expectations_failed"] = failures
    # strict JSON: an unknown number is null, never NaN (metrics.jsonable)
    text = json.dumps(jsonable(metrics), indent=2, allow_nan=False)
    (out_dir / "metrics.json").write_text(text + "\n")
    if plot and len(result.trace) > 1:
        from camt.orchestration.running.plots import speeds_accel_jerk

        title = f"{scenario.name}: {scenario.coupling}, h = {scenario.step * 1e3:g} ms ({backend})"
        try:
            speeds_accel_jerk(columns, plant_params, out_dir / "speeds_accel_jerk.png", title)
        except Exception:
            if not failed:
                raise
    absent = absent_signals(scenario, backend)
    manifest = {
        "scenario": str(scenario.path),
        "scenario_sha256": scenario.sha256,
        "backend": backend,
        "step": scenario.step,
        "stop_time": scenario.stop_time,
        "coupling": scenario.coupling,
        "order": list(scenario.order),
        "steps_done": result.steps_done,
        "steps": scenario.n_steps,
        "events": scenario.events,
        # events: align — the plant's early returns: extra rows of traces.csv at those times
        "event_points": None if result.event_rows is None else len(result.event_rows),
        "wall_s": result.wall_s,
        "us_per_step": 1e6 * result.wall_s / max(result.steps_done, 1),
        "error": None if result.error is None else str(result.error),
        # optional outputs the FMUs lack: NaN columns (slaves.absent_signals)
        "absent_signals": absent,
        # the plant's energy account closes; checked only when the plant has it
        "energy_balance": energy_balance(columns, absent),
        # plausibility problems run anyway with --force (camt.orchestration.scenario.plausibility)
        "forced": _forced(scenario),
        **(manifest_extra or {}),
        "versions": {
            "camt-cosim": VERSION,
            "python": platform.python_version(),
            **_versions("numpy", "scipy", "fmpy", "pythonfmu"),
        },
    }
    if backend == "fmu":
        from fmpy import read_model_description

        manifest["fmus"] = {
            role: {
                "path": str(c.fmu),
                "sha256": _sha256(c.fmu),
                "guid": read_model_description(str(c.fmu)).guid,
            }
            for role, c in (("plant", scenario.plant), ("controller", scenario.controller))
        }
    (out_dir / "run.json").write_text(json.dumps(manifest, indent=2) + "\n")
    code = 1 if result.error is not None or failures else 0
    return Outcome(code, result, metrics, out_dir, failures)


def _forced(scenario: Scenario) -> list[str]:
    from camt.orchestration.scenario.plausibility import problems

    return [str(p) for p in problems(scenario)] if scenario.force else []


def _controller_params(scenario: Scenario):
    """The project controller's parameters for the scenario (the limits the metrics' flags
    compare with); its defaults where a third party's controller has parameters of its own."""
    from camt.controller import ControllerParameters
    from camt.orchestration.scenario.plausibility import _controller_values

    try:
        given = scenario.controller.parameters
        values = _controller_values(scenario)
        return ControllerParameters.from_mapping({k: v for k, v in values.items() if k in given})
    except Exception:
        return ControllerParameters()


def _versions(*names: str) -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for n in names:
        try:
            out[n] = version(n)
        except PackageNotFoundError:
            out[n] = "not installed"
    return out


def check_expectations(scenario: Scenario, metrics: dict) -> list[str]:
    """Every expectation the run misses, as a sentence. A requested shift that did not
    complete is one, unless an expectation names its outcome (`{shift: k, outcome: fault}`,
    or without `shift` for any shift); a bound on a metric for every shift skips such shifts
    (they have no figures to bound)."""
    failures = []
    shifts = metrics["shifts"]
    allowed = [e for e in scenario.expectations if e.outcome is not None]
    for k, s in enumerate(shifts):
        outcome = s.get("outcome", "completed")
        if outcome == "completed":
            continue
        if not any(e.outcome == outcome and e.shift in (None, k) for e in allowed):
            failures.append(
                f"shift {k} ({s['from_gear']}->{s['to_gear']}) did not complete: "
                f"{outcome}: {s.get('reason')}"
            )
    for e in scenario.expectations:
        targets = (
            list(enumerate(shifts))
            if e.shift is None
            else [(e.shift, shifts[e.shift] if e.shift < len(shifts) else None)]
        )
        for k, s in targets:
            if s is None:
                failures.append(f"expected shift {k}, the run had {len(shifts)}")
                continue
            if e.outcome is not None:
                got = s.get("outcome", "completed")
                if e.shift is not None and got != e.outcome:
                    failures.append(f"shift {k}: outcome {got}, expected {e.outcome}")
                if e.metric is None:
                    continue
            if e.shift is None and not s.get("completed", True):
                continue
            value = s.get(e.metric)
            if isinstance(value, bool) or not isinstance(value, int | float):
                why = s.get("unavailable", {}).get(e.metric)
                failures.append(
                    f"shift {k} has no numeric metric {e.metric!r}" + (f" ({why})" if why else "")
                )
                continue
            if e.minimum is not None and value < e.minimum:
                failures.append(f"shift {k}: {e.metric} = {value:.6g} < min {e.minimum:.6g}")
            if e.maximum is not None and value > e.maximum:
                failures.append(f"shift {k}: {e.metric} = {value:.6g} > max {e.maximum:.6g}")
    return failures
