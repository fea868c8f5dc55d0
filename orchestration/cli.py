"""`camt`: the project's command line. Exit codes: 0 ok, 1 run failed, 2 bad input.

camt run SCENARIO [--out DIR] [--backend fmu|monolithic] [--quiet]
         [--isolate|--no-isolate] [--timeout S] [--call-timeout S] [--memory-limit MB]
camt validate SCENARIO           check a scenario (schema, files, ports) without running
camt compare A B [--rtol R]      compare two traces.csv signal by signal
camt convergence SCENARIO        co-simulation at h, h/2, h/4 against a fine reference
camt check-fmu FMU --role R      does a (third-party) FMU fit the plant/controller contract?
                                 [--port-map FILE] [--sha256 HEX] [--scenario SCENARIO]
camt export-ssp SCENARIO -o F    the system as an SSP 1.0 archive (XSD-checked)
camt export-fmu SCENARIO -o F    the system as one co-simulation FMU (fmpy container FMU)
camt fmu-env [--format sh|env]   environment for non-Python FMI hosts (eval "$(camt fmu-env)")
camt build-fmus [--out DIR]      build CamtPlant.fmu and ShiftController.fmu (= make fmus)
"""

from __future__ import annotations

import argparse
import dataclasses
import re
import sys
from pathlib import Path

OK, RUN_FAILED, BAD_INPUT = 0, 1, 2
#: how runner.check_expectations words a requested shift that did not complete
NOT_COMPLETED = " did not complete"


def _isolation(args, scenario):
    """(isolate?, Limits): --isolate/--no-isolate, else isolated when a limit is given or
    the scenario names a third-party FMU. Raises ScenarioError for a contradiction."""
    from camt.orchestration.safety.isolation import Limits
    from camt.orchestration.scenario.language import ScenarioError

    given = {"--timeout": args.timeout, "--call-timeout": args.call_timeout,
             "--memory-limit": args.memory_limit}  # fmt: skip
    for flag, value in given.items():
        if value is not None and not value > 0:
            raise ScenarioError(f"{args.scenario}: {flag}", f"must be > 0, got {value:g}")
    limited = [flag for flag, value in given.items() if value is not None]
    if args.isolate is False and limited:
        raise ScenarioError(
            f"{args.scenario}: {limited[0]}", "a limit needs an isolated run; drop --no-isolate"
        )
    third_party = args.backend == "fmu" and not (
        scenario.plant.default_fmu and scenario.controller.default_fmu
    )
    isolate = args.isolate if args.isolate is not None else bool(limited) or third_party
    defaults = Limits()
    limits = Limits(
        wall_s=args.timeout,
        call_s=defaults.call_s if args.call_timeout is None else args.call_timeout,
        memory_mb=defaults.memory_mb if args.memory_limit is None else args.memory_limit,
    )
    return isolate, limits


def _run(args) -> int:
    from camt.orchestration.metrics.shift import table
    from camt.orchestration.running.runner import run_scenario
    from camt.orchestration.safety.isolation import IsolatedRunError, run_isolated
    from camt.orchestration.scenario.language import ScenarioError, load

    try:
        scenario = load(args.scenario)
        if args.force:  # implausible values run anyway; run.json records them ("forced")
            scenario = dataclasses.replace(scenario, force=True)
        isolate, limits = _isolation(args, scenario)
        out = args.out or Path("out") / scenario.name
        if isolate:
            outcome = run_isolated(scenario, out, args.backend, args.quiet, limits=limits)
        else:
            outcome = run_scenario(scenario, out, backend=args.backend, quiet=args.quiet)
    except ScenarioError as exc:
        print(f"camt run: {exc}", file=sys.stderr)
        return BAD_INPUT
    r = outcome.result
    if not args.quiet:
        print(table(outcome.metrics))
    us = 1e6 * r.wall_s / max(r.steps_done, 1)
    steps = f"{r.steps_done}/{scenario.n_steps} steps of {scenario.step * 1e3:g} ms"
    how = f"{args.backend}, {scenario.coupling}" + (", isolated" if isolate else "")
    print(f"{scenario.name}: {steps} ({how}) in {r.wall_s:.1f} s, {us:.1f} us/step")
    print(f"wrote {out}/traces.csv, metrics.json, speeds_accel_jerk.png, run.json")
    if r.error is not None:
        kind = f" ({type(r.error).__name__})" if isinstance(r.error, IsolatedRunError) else ""
        print(f"camt run: the run failed{kind}: {r.error}", file=sys.stderr)
        if isinstance(r.error, IsolatedRunError):
            print(f"camt run: the child process: {r.error.exit_status}", file=sys.stderr)
        kept = (f"the trace up to t = {r.trace[-1, 0]:.6g} s" if len(r.trace)
                else "no communication point was recorded; the (empty) trace")  # fmt: skip
        print(f"camt run: {kept} is in {out}/traces.csv", file=sys.stderr)
    _print_not_completed(outcome.metrics, outcome.failures)
    if r.error is not None:
        return RUN_FAILED
    for f in outcome.failures:
        if NOT_COMPLETED not in f:
            print(f"camt run: expectation not met: {f}", file=sys.stderr)
    return RUN_FAILED if outcome.failures else OK


def _print_not_completed(metrics: dict, failures: list[str]) -> None:
    """Each requested shift that did not complete, with its reason, on stderr (also when an
    expectation allows it)."""
    for k, s in enumerate(metrics.get("shifts", [])):
        if s.get("completed", True):
            continue
        label = f"shift {k} ({s['from_gear']}->{s['to_gear']})"
        allowed = not any(f.startswith(f"{label}{NOT_COMPLETED}") for f in failures)
        note = " (expected)" if allowed else ""
        print(f"camt run: {label}{NOT_COMPLETED}{note}: {s['outcome']}: {s['reason']}",
              file=sys.stderr)  # fmt: skip


def _validate(args) -> int:
    from camt.orchestration.running.runner import (
        check_plausible,
        check_ports,
        check_signals,
        ensure_default_fmus,
    )
    from camt.orchestration.scenario.language import ScenarioError, load

    try:
        scenario = load(args.scenario)
        if args.force:
            scenario = dataclasses.replace(scenario, force=True)
        check_signals(scenario)
        ensure_default_fmus(scenario, quiet=True)
        check_ports(scenario)
        forced = check_plausible(scenario)  # a ScenarioError unless --force
    except ScenarioError as exc:
        print(f"camt validate: {exc}", file=sys.stderr)
        return BAD_INPUT
    for text in forced:
        print(f"warning (--force): {text}", file=sys.stderr)
    steps = f"{scenario.n_steps} steps of {scenario.step:g} s"
    print(f"{args.scenario}: valid ({steps}, {scenario.coupling})")
    return OK


def _compare(args) -> int:
    from camt.orchestration.running.compare import compare, report
    from camt.orchestration.running.runner import read_trace

    try:
        a, b = read_trace(args.a), read_trace(args.b)
        deviations = compare(a, b, args.rtol, args.atol)
    except (OSError, ValueError) as exc:
        print(f"camt compare: {exc}", file=sys.stderr)
        return BAD_INPUT
    print(report(deviations))
    bad = [d.signal for d in deviations if not d.ok]
    if bad:
        print(f"camt compare: beyond rtol = {args.rtol:g}: {', '.join(bad)}", file=sys.stderr)
        return RUN_FAILED
    return OK


def _convergence(args) -> int:
    from camt.orchestration.scenario.language import ScenarioError, load
    from camt.orchestration.studies import convergence

    try:
        scenario = load(args.scenario)
        if args.stop is not None:
            n = round(args.stop / scenario.step)
            if n < 1 or abs(n * scenario.step - args.stop) > 1e-9 * args.stop:
                raise ScenarioError(f"{args.scenario}: --stop", "must be a multiple of the step")
            scenario = dataclasses.replace(scenario, stop_time=args.stop, n_steps=n)
    except ScenarioError as exc:
        print(f"camt convergence: {exc}", file=sys.stderr)
        return BAD_INPUT
    try:
        result = convergence.study(scenario, levels=args.levels, fine=args.fine)
    except RuntimeError as exc:
        print(f"camt convergence: {exc}", file=sys.stderr)
        return RUN_FAILED
    print(convergence.report(result))
    out = args.out or Path("out") / f"{scenario.name}_convergence"
    convergence.write(result, out, f"{scenario.name}: {scenario.coupling}")
    print(f"wrote {out}/convergence.json, convergence.png")
    return OK


def _check_fmu(args) -> int:
    """`camt check-fmu`: 0 fits, 1 does not fit, 2 bad input (no such or unreadable file, a
    bad port map, scenario or checksum). With --scenario, the role's parameters, port map
    and initial point are the scenario's: "fits" then means `camt validate` and `camt run`
    accept the FMU in that scenario."""
    from camt.orchestration.interop.conformance import check_fmu, read_port_map
    from camt.orchestration.interop.init_probe import initial_point
    from camt.orchestration.scenario.language import ScenarioError, load

    if args.sha256 is not None and not re.fullmatch(r"[0-9a-fA-F]{64}", args.sha256):
        print(f"camt check-fmu: --sha256 {args.sha256!r}: expected 64 hex digits", file=sys.stderr)
        return BAD_INPUT
    try:
        scenario = load(args.scenario) if args.scenario is not None else None
        component = getattr(scenario, args.role, None)
        port_map = component.port_map if component is not None else {}
        if args.port_map is not None:
            port_map = read_port_map(args.port_map, "--port-map")
    except ScenarioError as exc:
        print(f"camt check-fmu: {exc}", file=sys.stderr)
        return BAD_INPUT
    point = initial_point(scenario)
    if args.role == "plant":
        from camt.orchestration.running.runner import plant_parameter_values

        initial = {k: v for k, v in point.items() if k.startswith("initial_")}
        parameters = plant_parameter_values(scenario) if scenario is not None else initial
    else:
        parameters = component.parameters if component is not None else {}
    sha256 = args.sha256 or (component.sha256 if component is not None else None)
    triggers = tuple(s.signal for s in scenario.shifts if s.signal) if scenario else ()
    report = check_fmu(args.fmu, args.role, port_map, sha256=sha256, parameters=parameters,
                       probe=point, triggers=triggers)  # fmt: skip
    if report.unreadable:
        print(f"camt check-fmu: {args.fmu}: {report.first_error().message}", file=sys.stderr)
        return BAD_INPUT
    print(report.text())
    return OK if report.ok else RUN_FAILED


def _export_ssp(args) -> int:
    from camt.orchestration.interop import ssp
    from camt.orchestration.running.runner import check_ports, ensure_default_fmus
    from camt.orchestration.scenario.language import ScenarioError, load

    try:
        scenario = load(args.scenario)
        ensure_default_fmus(scenario, quiet=True)
        check_ports(scenario)
    except ScenarioError as exc:
        print(f"camt export-ssp: {exc}", file=sys.stderr)
        return BAD_INPUT
    out = ssp.export(scenario, args.output)
    problems = ssp.validate(out)
    for p in problems:
        print(f"camt export-ssp: {p}", file=sys.stderr)
    from camt.orchestration.interop.driver_fmu import one_step_late

    late = one_step_late(scenario)
    if late:
        print(f"note: under a Jacobi master the driver FMU sees the plant one step late: "
              f"{', '.join(late)} (camt run evaluates them at the same instant)")  # fmt: skip
    print(f"note: Ecos applies the parameter sets only when named: ecos simulate "
          f"--parameterSet {ssp.PARAMETER_SET} …")  # fmt: skip
    print(f"wrote {out} ({'valid' if not problems else 'INVALID'} against the SSP 1.0 XSD)")
    return RUN_FAILED if problems else OK


def _export_fmu(args) -> int:
    from fmpy.validation import validate_fmu

    from camt.orchestration.interop.container import export_system_fmu
    from camt.orchestration.running.runner import check_ports, ensure_default_fmus
    from camt.orchestration.scenario.language import ScenarioError, load

    try:
        scenario = load(args.scenario)
        ensure_default_fmus(scenario, quiet=True)
        check_ports(scenario)
        out = export_system_fmu(scenario, args.output)
    except ScenarioError as exc:
        print(f"camt export-fmu: {exc}", file=sys.stderr)
        return BAD_INPUT
    problems = validate_fmu(str(out))
    for p in problems:
        print(f"camt export-fmu: {p}", file=sys.stderr)
    print(
        "note: the scenario's driver (torque demand, shift requests, grade) is inside the FMU: "
        "it runs the scenario with no input"
    )
    print(f"wrote {out} ({'valid' if not problems else 'INVALID'} by fmpy's validation)")
    return RUN_FAILED if problems else OK


def _sweep(args) -> int:
    from camt.orchestration.scenario.language import ScenarioError
    from camt.orchestration.studies.sweep import NoWorkersError, load_sweep, run_sweep

    out = args.out
    try:
        sweep = load_sweep(args.sweep)
        if args.timeout is not None and not args.timeout > 0:
            raise ScenarioError(f"{args.sweep}: --timeout", "must be > 0")
        if args.workers is not None and args.workers < 1:
            raise ScenarioError(f"{args.sweep}: --workers", "must be >= 1")
        out = out or Path("out") / "sweeps" / sweep.name
        where = (f"scheduler {args.scheduler}" if args.scheduler
                 else f"LocalCluster of {args.workers or 'cpu_count'} workers")  # fmt: skip
        print(f"{sweep.name}: {len(sweep.points)} points ({sweep.method}), "
              f"backend {args.backend}, {where}", file=sys.stderr)  # fmt: skip
        outcome = run_sweep(
            sweep, out, backend=args.backend, workers=args.workers, scheduler=args.scheduler,
            resume=args.resume, timeout=args.timeout,
            progress=args.progress or sys.stderr.isatty(), quiet=args.quiet,
        )  # fmt: skip
    except ScenarioError as exc:
        print(f"camt sweep: {exc}", file=sys.stderr)
        return BAD_INPUT
    except NoWorkersError as exc:
        print(f"camt sweep: {exc}", file=sys.stderr)
        return RUN_FAILED
    except KeyboardInterrupt:
        print(f"\ncamt sweep: interrupted; the finished points are in {out}/results.csv "
              "(--resume continues)", file=sys.stderr)  # fmt: skip
        return RUN_FAILED
    o = outcome
    skipped = f", {o.skipped} already done (--resume)" if o.skipped else ""
    print(f"{sweep.name}: ran {o.ran} of {o.total} points{skipped} in {o.wall_s:.1f} s "
          f"({o.points_per_s:.2f} points/s, {60 * o.points_per_s:.0f}/min, {o.workers} workers); "
          f"{o.failed} failed")  # fmt: skip
    print(f"wrote {out}/results.csv, pareto.png, pareto.csv, sensitivity.csv, summary.md")
    return RUN_FAILED if o.failed else OK


def _version_text() -> str:
    """`camt --version`: the package's version and where it runs from."""
    import camt
    from camt import paths

    where = paths.checkout() or paths.PACKAGE
    return f"camt-cosim {camt.__version__} ({where})"


def _init(args) -> int:
    from camt.orchestration.running.starter import StarterError, init_project

    try:
        written = init_project(args.folder, force=args.force)
    except (StarterError, OSError) as exc:
        print(f"camt init: {exc}", file=sys.stderr)
        return BAD_INPUT
    print(f"wrote {', '.join(str(f) for f in written)}")
    print(f"next: cd {args.folder} && camt run upshift.yaml --out out/upshift")
    return OK


def _fmus(args) -> int:
    from camt.orchestration.running.starter import StarterError, copy_fmus

    try:
        copied = copy_fmus(args.out)
    except (StarterError, OSError, RuntimeError) as exc:
        print(f"camt fmus: {exc}", file=sys.stderr)
        return RUN_FAILED
    for fmu in copied:
        print(f"wrote {fmu}")
    return OK


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="camt", description="clutchless-AMT co-simulation")
    parser.add_argument("--version", action="version", version=_version_text())
    sub = parser.add_subparsers(dest="command", required=True)
    init = sub.add_parser("init", help="write a starter project (a scenario, a sweep, a README)")
    init.add_argument("folder", type=Path)
    init.add_argument("--force", action="store_true", help="overwrite the starter files")
    fmus = sub.add_parser("fmus", help="copy the project's FMUs (FMI 2.0 and 3.0) into a folder")
    fmus.add_argument("--out", type=Path, required=True)
    run = sub.add_parser("run", help="run a scenario (co-simulation or monolithic reference)")
    run.add_argument("scenario", type=Path)
    run.add_argument("--out", type=Path, default=None, help="output folder (default out/NAME)")
    run.add_argument("--backend", choices=("fmu", "monolithic"), default="fmu")
    run.add_argument("--quiet", action="store_true", help="no progress bar, no table")
    run.add_argument(
        "--force", action="store_true",
        help="run although the plausibility checks fail (recorded in run.json)",
    )  # fmt: skip
    run.add_argument(
        "--isolate",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="run the co-simulation in a child process: an FMU crash, hang or memory blow-up "
        "is a typed error (default: isolated for a third-party FMU or when a limit is given)",
    )
    run.add_argument("--timeout", type=float, default=None, help="wall-time limit [s] (isolated)")
    run.add_argument(
        "--call-timeout", type=float, default=None,
        help="limit of a single FMI call [s] (isolated; default 30)",
    )  # fmt: skip
    run.add_argument(
        "--memory-limit", type=float, default=None,
        help="address-space limit of the child [MB] (isolated; default 4096)",
    )  # fmt: skip
    val = sub.add_parser("validate", help="check a scenario without running it")
    val.add_argument("scenario", type=Path)
    val.add_argument("--force", action="store_true",
                     help="plausibility problems as warnings, not errors")  # fmt: skip
    cmp_ = sub.add_parser("compare", help="compare two traces.csv files")
    cmp_.add_argument("a", type=Path)
    cmp_.add_argument("b", type=Path)
    cmp_.add_argument("--rtol", type=float, default=1e-9, help="relative to each signal's max")
    cmp_.add_argument("--atol", type=float, default=0.0)
    conv = sub.add_parser("convergence", help="co-simulation at h, h/2, h/4 vs a fine reference")
    conv.add_argument("scenario", type=Path)
    conv.add_argument("--levels", type=int, default=3, help="number of step sizes (h, h/2, …)")
    conv.add_argument("--fine", type=int, default=16, help="reference step = h / FINE")
    conv.add_argument("--stop", type=float, default=None, help="shorter stop time [s]")
    conv.add_argument("--out", type=Path, default=None)
    chk = sub.add_parser("check-fmu", help="check an FMU against the plant/controller contract")
    chk.add_argument("fmu", type=Path)
    chk.add_argument("--role", choices=("plant", "controller"), required=True)
    chk.add_argument("--port-map", type=Path, default=None, help="YAML: contract name: FMU name")
    chk.add_argument("--sha256", default=None, help="require this SHA-256 of the FMU file")
    chk.add_argument(
        "--scenario", type=Path, default=None,
        help="check with this scenario's parameters, port map and initial point",
    )  # fmt: skip
    exp = sub.add_parser("export-ssp", help="write the system as an SSP 1.0 archive")
    exp.add_argument("scenario", type=Path)
    exp.add_argument("-o", "--output", type=Path, required=True)
    efmu = sub.add_parser("export-fmu", help="write the system as one co-simulation FMU")
    efmu.add_argument("scenario", type=Path)
    efmu.add_argument("-o", "--output", type=Path, required=True)
    env = sub.add_parser("fmu-env", help="print the environment non-Python FMI hosts need")
    env.add_argument("--format", choices=("sh", "env"), default="sh")
    build = sub.add_parser("build-fmus", help="build the FMUs and validate them with fmpy")
    build.add_argument("--out", type=Path, default=None)
    swp = sub.add_parser("sweep", help="a design sweep: many co-simulations on Dask")
    swp.add_argument("sweep", type=Path)
    swp.add_argument("--out", type=Path, default=None, help="default out/sweeps/NAME")
    swp.add_argument("--workers", type=int, default=None, help="LocalCluster size (default: cores)")
    swp.add_argument("--scheduler", default=None, help="an existing cluster, tcp://host:port")
    swp.add_argument("--resume", action="store_true", help="skip the points in results.csv")
    swp.add_argument("--timeout", type=float, default=None, help="per point [s] (default: file)")
    swp.add_argument("--backend", choices=("fmu", "monolithic"), default="fmu")
    swp.add_argument("--progress", action="store_true", help="progress line also when not a TTY")
    swp.add_argument("--quiet", action="store_true", help="no build message")
    args = parser.parse_args(argv)

    if args.command == "run":
        return _run(args)
    if args.command == "init":
        return _init(args)
    if args.command == "fmus":
        return _fmus(args)
    if args.command == "validate":
        return _validate(args)
    if args.command == "compare":
        return _compare(args)
    if args.command == "convergence":
        return _convergence(args)
    if args.command == "check-fmu":
        return _check_fmu(args)
    if args.command == "export-ssp":
        return _export_ssp(args)
    if args.command == "export-fmu":
        return _export_fmu(args)
    if args.command == "sweep":
        return _sweep(args)
    if args.command == "fmu-env":
        from camt.orchestration.cosim.fmu_env import fmu_environment, render

        try:
            print(render(fmu_environment(), args.format))
        except RuntimeError as exc:
            print(f"camt fmu-env: {exc}", file=sys.stderr)
            return RUN_FAILED
        return OK
    if args.command == "build-fmus":
        from camt.fmus.build import main as build_main

        return build_main([] if args.out is None else ["--out", str(args.out)])
    return BAD_INPUT


def entry() -> None:
    """The `camt` console script: main() and an exit that survives FMU teardown."""
    from camt.orchestration.cosim.slaves import exit_process

    exit_process(main())


if __name__ == "__main__":
    entry()
