"""Co-simulation cost per communication step, against its floors, in one process run.

Scenario: the paper's Figure 5 (scenarios/paper_fig5_td200.yaml: 1→2→3→4→3→2→1 at
200 N·m, 7 s at h = 0.1 ms = 70 000 steps); when the project's FMUs are still pythonfmu
FMUs, its first PREFIX_S seconds (a full 1→2 upshift), so that `make bench` stays short.

* co-simulation: the project's FMUs under this project's master, Gauss–Seidel and Jacobi;
  its real-time factor (simulated time / wall time). The master makes the steps between two
  stops in C (orchestration/cosim/native/segment_loop); the same figures with its Python loop
  (one foreign call per FMU step) for comparison;
* C floor: two trivial C FMUs with the same ports (bench/floor_fmu.c: inputs and
  parameters stored, doStep empty, outputs constant) under the same master and scenario —
  what the master and the bare FMI calls cost; goal: co-simulation <= 1.5 x floor;
* pythonfmu floor: two trivial pythonfmu FMUs, the former floor (a second reference);
* the master of commit 46c2e2d (before the per-step work was cut) on the same C floor,
  in a child process, for a before/after in the same run;
* monolithic: the in-process components (no FMI) vs the pure-Python components of commit
  46c2e2d (recorded: 40 us/step on the issue's machine; measured again here in a child);
* Ecos and libcosim: the same FMUs and scenario under those masters (Jacobi, stepping
  only), and the same masters on the C floor (their own per-step cost), on the first
  EXTERNAL_S seconds (libcosim's thread pool costs milliseconds per step on a loaded
  two-CPU machine), next to this project's master on the same span.

Repetitions are interleaved (floor, co-simulation, floor, ...) so that a noisy, shared
machine affects both sides of a ratio alike; figures are medians.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

from camt.orchestration.cosim import master
from camt.orchestration.cosim.slaves import FmuSlave
from camt.orchestration.running.runner import ensure_default_fmus, make_slaves
from camt.orchestration.scenario.language import load

REPO = Path(__file__).resolve().parent.parent  # the checkout: its scenarios, its git history
SCENARIO = REPO / "scenarios" / "paper_fig5_td200.yaml"
PREFIX_S = 1.5  # simulated seconds while the FMUs are pythonfmu FMUs
BASELINE_COMMIT = "46c2e2d"  # the last pure-Python components and the former master
BASELINE_MONOLITHIC_US = 40.0  # us/step of 46c2e2d's monolithic backend on the machine
REPETITIONS = 3
EXTERNAL_S = 0.5  # simulated seconds under Ecos and libcosim

#: machine-readable figures of the last run(), merged into bench/results.json by bench.run
SUMMARY: dict = {}
NOTES: list[str] = []


def _truncated(scenario, stop_s: float):
    n = round(stop_s / scenario.step)
    return dataclasses.replace(scenario, stop_time=n * scenario.step, n_steps=n)


def _with_fmus(scenario, plant_fmu: Path, controller_fmu: Path):
    return dataclasses.replace(
        scenario,
        plant=dataclasses.replace(scenario.plant, fmu=plant_fmu, default_fmu=False),
        controller=dataclasses.replace(scenario.controller, fmu=controller_fmu, default_fmu=False),
    )


def _is_pythonfmu(path: Path) -> bool:
    from fmpy import read_model_description

    return "pythonfmu" in (read_model_description(str(path)).generationTool or "").lower()


def _once(scenario, backend="fmu", timed=False, python_loop=False) -> tuple[float, float]:
    """(us per step, us per step outside the slaves (timed) or NaN) of one run.

    The master runs its steps between two stops in C (orchestration/cosim/native/segment_loop)
    unless `python_loop` (or `timed`: timing every call needs the Python loop)."""
    plant, controller = make_slaves(scenario, backend)
    segment_loop = master._segment_loop
    if python_loop:
        master._segment_loop = lambda *args: None
    try:
        r = master.run(scenario, plant, controller, timed=timed)
    finally:
        master._segment_loop = segment_loop
    if r.error is not None:
        raise r.error
    total = 1e6 * r.wall_s / r.steps_done
    own = 1e6 * (r.wall_s - r.time_in_slaves_s) / r.steps_done if timed else math.nan
    return total, own


def _stats(samples: list[float]) -> tuple[float, float, float]:
    return statistics.median(samples), min(samples), max(samples)


# runs in the baseline tree (cwd, first on PYTHONPATH): 46c2e2d's own layout, before the camt
# package existed — importing camt here would measure this checkout instead (it did, from the
# layout change b5d0fe7 until 2026-12-18: the "before" figures equalled the "after" ones)
_BASELINE_SCRIPT = r"""
import dataclasses, json, os, sys, time
from pathlib import Path
from orchestration import master
from orchestration.runner import make_slaves
from orchestration.scenario import load
if not Path(master.__file__).resolve().is_relative_to(Path.cwd().resolve()):
    raise SystemExit(f"the baseline imported {master.__file__}, not the baseline tree's")
job = json.loads(sys.argv[1])
s = load(job["scenario"])
n = job["steps"]
s = dataclasses.replace(s, stop_time=n * s.step, n_steps=n)
out = {}
for label, coupling, backend, fmus in job["runs"]:
    sc = dataclasses.replace(s, coupling=coupling)
    if fmus:
        sc = dataclasses.replace(
            sc,
            plant=dataclasses.replace(sc.plant, fmu=Path(fmus[0]), default_fmu=False),
            controller=dataclasses.replace(sc.controller, fmu=Path(fmus[1]), default_fmu=False),
        )
    samples = []
    for _ in range(job["repetitions"]):
        p, c = make_slaves(sc, backend)
        r = master.run(sc, p, c)
        if r.error is not None:
            raise SystemExit(str(r.error))
        samples.append(1e6 * r.wall_s / r.steps_done)
    out[label] = samples
print(json.dumps(out))
sys.stdout.flush()
os._exit(0)
"""


def _baseline_tree(tmp: Path) -> Path | None:
    """The orchestration and src folders of BASELINE_COMMIT, or None outside a git clone."""
    proc = subprocess.run(
        ["git", "-C", str(REPO), "archive", "--format=tar", BASELINE_COMMIT, "orchestration",
         "src"],
        capture_output=True,
    )  # fmt: skip
    if proc.returncode != 0:
        return None
    tree = tmp / "baseline"
    tree.mkdir()
    archive = tmp / "baseline.tar"
    archive.write_bytes(proc.stdout)
    with tarfile.open(archive) as t:
        t.extractall(tree, filter="data")
    return tree


def _kinematic(scenario):
    """`scenario` with the plant's kinematic engagement model (PHYSICS.md §3; engagement_model
    = 0): the physics of BASELINE_COMMIT, which had no force model (§7, the default since
    2026-12-17 23:58) — a like-for-like span for the before/after of the monolithic backend."""
    plant = dataclasses.replace(
        scenario.plant, parameters={**scenario.plant.parameters, "engagement_model": 0.0}
    )
    return dataclasses.replace(scenario, plant=plant)


def _baseline(tree: Path, steps: int, runs: list, repetitions: int) -> dict[str, list[float]]:
    job = {"scenario": str(SCENARIO), "steps": steps, "runs": runs, "repetitions": repetitions}
    env = dict(os.environ, PYTHONPATH=f"{tree}{os.pathsep}{tree / 'src'}")
    proc = subprocess.run(
        [sys.executable, "-c", _BASELINE_SCRIPT, json.dumps(job)],
        capture_output=True, text=True, cwd=tree, env=env,
    )  # fmt: skip
    if proc.returncode != 0:
        raise RuntimeError(proc.stderr.strip()[-400:] or proc.stdout.strip()[-400:])
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _external(runner, scenario, repetitions=REPETITIONS) -> tuple[float, float, float]:
    samples = []
    for _ in range(repetitions):
        r = runner(scenario, record=False)
        samples.append(1e6 * float(r["stepping_s"]) / scenario.n_steps)
    return _stats(samples)


def run() -> list[tuple[str, float, str]]:
    from camt.orchestration.interop import external_masters

    from .floor_fmus import build, build_c

    SUMMARY.clear()
    NOTES.clear()
    full = load(SCENARIO)
    ensure_default_fmus(full, quiet=True)
    pythonfmu = _is_pythonfmu(full.plant.fmu) or _is_pythonfmu(full.controller.fmu)
    scenario = _truncated(full, PREFIX_S) if pythonfmu else full
    if pythonfmu:
        NOTES.append(
            f"the project's FMUs are pythonfmu FMUs: co-simulation figures on the first "
            f"{PREFIX_S:g} s of {SCENARIO.name} ({scenario.n_steps} steps)"
        )
    span = f"{SCENARIO.stem}, {scenario.stop_time:g} s"
    h_us = scenario.step * 1e6
    jacobi_scenario = dataclasses.replace(scenario, coupling="jacobi")
    couplings = {"gauss-seidel": scenario, "jacobi": jacobi_scenario}
    rows: list[tuple[str, float, str]] = []
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        floor_c = build_c(tmp / "floor")
        floors = {c: _with_fmus(s, floor_c["plant"], floor_c["controller"])
                  for c, s in couplings.items()}  # fmt: skip
        samples: dict[str, list[float]] = {}
        gs = "gauss-seidel"
        for _ in range(REPETITIONS):  # interleaved: floor, co-simulation, floor, ...
            for c in couplings:
                samples.setdefault(f"floor {c}", []).append(_once(floors[c])[0])
                samples.setdefault(f"cosim {c}", []).append(_once(couplings[c])[0])
            # the master's Python loop on the same FMUs (no C segment loop)
            samples.setdefault("floor py", []).append(_once(floors[gs], python_loop=True)[0])
            samples.setdefault("cosim py", []).append(_once(couplings[gs], python_loop=True)[0])
            # the kinematic engagement model (the default until the force model, §7)
            samples.setdefault("cosim kin", []).append(_once(_kinematic(couplings[gs]))[0])
        own = {c: _once(floors[c], timed=True) for c in couplings}
        own_cosim = {c: _once(couplings[c], timed=True) for c in couplings}
        f = {c: _stats(samples[f"floor {c}"]) for c in couplings}
        co = {c: _stats(samples[f"cosim {c}"]) for c in couplings}
        f_py, co_py = _stats(samples["floor py"]), _stats(samples["cosim py"])

        def row(name, x, extra=""):
            return (name, x[0], f"us/step median (min {x[1]:.2f}, max {x[2]:.2f}){extra}")

        for c in couplings:
            rows.append(row(f"C floor: 2 trivial C FMUs, same ports ({c}, {span})", f[c]))
            rows.append(row(f"co-simulation ({c}, {span})", co[c]))
            rows.append((f"co-simulation / C floor ({c})", co[c][0] / f[c][0], "x (goal <= 1.5)"))
            rows.append((f"real-time factor, co-simulation ({c})", h_us / co[c][0],
                         "x real time (goal >= 10)"))  # fmt: skip
            rows.append((f"  master's own work, C floor ({c}, Python loop)", own[c][1],
                         "us/step (timed run)"))  # fmt: skip
            rows.append((f"  master's own work, co-simulation ({c}, Python loop)",
                         own_cosim[c][1], "us/step (timed run)"))  # fmt: skip
        rows.append(row(f"C floor, the master's Python loop ({gs}, {span})", f_py))
        rows.append(row(f"co-simulation, the master's Python loop ({gs}, {span})", co_py))
        rows.append((f"co-simulation / C floor, Python loop ({gs})", co_py[0] / f_py[0],
                     "x (goal <= 1.5)"))  # fmt: skip
        rows.append((f"real-time factor, co-simulation, Python loop ({gs})", h_us / co_py[0],
                     "x real time"))  # fmt: skip
        rows.append((f"C segment loop speed-up, co-simulation ({gs})", co_py[0] / co[gs][0],
                     "x (Python loop / C loop)"))  # fmt: skip
        co_kin = _stats(samples["cosim kin"])
        rows.append(row(f"co-simulation, kinematic engagement ({gs}, {span})", co_kin))
        rows.append((f"real-time factor, co-simulation, kinematic engagement ({gs})",
                     h_us / co_kin[0], "x real time (goal >= 10)"))  # fmt: skip
        # the former master on the same C floor, in a child process (before/after)
        before: dict[str, list[float]] = {}
        tree = _baseline_tree(tmp)
        fmus = [str(floor_c["plant"]), str(floor_c["controller"])]
        mono_steps = round(PREFIX_S / full.step)
        if tree is None:
            NOTES.append(f"commit {BASELINE_COMMIT} not available: no before/after figures")
        else:
            try:
                before = _baseline(
                    tree, scenario.n_steps,
                    [(f"floor {c}", c, "fmu", fmus) for c in couplings], REPETITIONS,
                )  # fmt: skip
                before.update(_baseline(
                    tree, mono_steps, [("monolithic", "gauss-seidel", "monolithic", None)], 1,
                ))  # fmt: skip
            except Exception as exc:
                NOTES.append(f"commit {BASELINE_COMMIT} runs failed: {exc}")
        for c in couplings:
            if f"floor {c}" in before:
                b = _stats(before[f"floor {c}"])
                rows.append(row(f"C floor under the master of {BASELINE_COMMIT} ({c})", b))
                rows.append((f"master speed-up on the C floor ({c})", b[0] / f[c][0],
                             f"x ({BASELINE_COMMIT} / now)"))  # fmt: skip
        # pythonfmu floor (second reference), shorter
        try:
            floor_py = build(tmp / "floor_py")
            short = _truncated(full, 1.0)

            def floor_py_run():  # no parameters: these have only the inputs and outputs
                plant = FmuSlave(floor_py["plant"], "plant", {}, {}, "floor plant")
                ctl = FmuSlave(floor_py["controller"], "controller", {}, {}, "floor controller")
                r = master.run(short, plant, ctl)
                if r.error is not None:
                    raise r.error
                return 1e6 * r.wall_s / r.steps_done

            fp = _stats([floor_py_run() for _ in range(REPETITIONS)])
            rows.append(row("pythonfmu floor: 2 trivial pythonfmu FMUs (gauss-seidel, 1 s)", fp))
        except Exception as exc:
            NOTES.append(f"pythonfmu floor skipped: {exc}")
            fp = (math.nan,) * 3
        # monolithic
        mono_scn = _truncated(full, PREFIX_S)
        mono = _stats([_once(full, backend="monolithic")[0] for _ in range(REPETITIONS)])
        mono_prefix = _stats([_once(mono_scn, backend="monolithic")[0]
                              for _ in range(REPETITIONS)])  # fmt: skip
        mono_kin = _stats([_once(_kinematic(mono_scn), backend="monolithic")[0]
                           for _ in range(REPETITIONS)])  # fmt: skip
        rows.append(row(f"monolithic backend ({SCENARIO.stem}, 7 s)", mono))
        rows.append(row(f"monolithic backend (first {PREFIX_S:g} s)", mono_prefix))
        rows.append(row(f"monolithic backend, kinematic engagement (first {PREFIX_S:g} s)",
                        mono_kin))  # fmt: skip
        mono_before = before.get("monolithic")
        if mono_before:
            rows.append((f"monolithic of {BASELINE_COMMIT}, pure Python (first {PREFIX_S:g} s)",
                         mono_before[0], "us/step (one run, child process)"))  # fmt: skip
            rows.append(("monolithic speed-up over pure Python (same span and physics, this run)",
                         mono_before[0] / mono_kin[0], "x (goal >= 10)"))  # fmt: skip
        rows.append((f"monolithic speed-up over {BASELINE_COMMIT}'s recorded 40 us/step",
                     BASELINE_MONOLITHIC_US / mono[0], "x (issue's machine)"))  # fmt: skip
        # Ecos and libcosim: the same FMUs, and the C floor, on a short span (libcosim's
        # step costs milliseconds on a loaded two-CPU machine); camt on the same span
        ext_real = _truncated(couplings["jacobi"], EXTERNAL_S)
        ext_floor = _truncated(floors["jacobi"], EXTERNAL_S)
        camt_ext = (_stats([_once(ext_real)[0] for _ in range(REPETITIONS)]),
                    _stats([_once(ext_floor)[0] for _ in range(REPETITIONS)]))  # fmt: skip
        ext_span = f"jacobi, first {EXTERNAL_S:g} s"
        rows.append(row(f"camt master ({ext_span}, same FMUs)", camt_ext[0]))
        rows.append(row(f"camt master ({ext_span}, C floor)", camt_ext[1]))
        ext = {}
        with contextlib.suppress(ImportError):
            from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

            log_output_level(CosimLogLevel.ERROR)
        for name, runner, reps in (("Ecos", external_masters.run_ecos, REPETITIONS),
                                   ("libcosim", external_masters.run_libcosim, 1)):  # fmt: skip
            try:
                ext[name] = (_external(runner, ext_real, reps), _external(runner, ext_floor, reps))
            except Exception as exc:
                NOTES.append(f"{name} skipped: {type(exc).__name__}: {exc}")
        for name, (real, floor) in ext.items():
            rows.append(row(f"{name} ({ext_span}, same FMUs)", real))
            rows.append(row(f"{name} ({ext_span}, C floor)", floor))
            rows.append((f"{name} / camt master (same FMUs)", real[0] / camt_ext[0][0],
                         "x (goal >= 1)"))  # fmt: skip
            rows.append((f"{name} / camt master (C floor)", floor[0] / camt_ext[1][0], "x"))
    SUMMARY.update(
        scenario=SCENARIO.name,
        simulated_s=scenario.stop_time,
        steps=scenario.n_steps,
        fmus="pythonfmu" if pythonfmu else "native",
        us_per_step={
            **{f"cosim_{c}": co[c][0] for c in couplings},
            **{f"floor_c_{c}": f[c][0] for c in couplings},
            "cosim_gauss-seidel_python_loop": co_py[0],
            "floor_c_gauss-seidel_python_loop": f_py[0],
            **{
                f"floor_c_{c}_master_{BASELINE_COMMIT}": statistics.median(before[f"floor {c}"])
                for c in couplings
                if f"floor {c}" in before
            },
            "floor_pythonfmu": fp[0],
            "monolithic": mono[0],
            "monolithic_prefix": mono_prefix[0],
            "monolithic_prefix_kinematic": mono_kin[0],
            "cosim_gauss_seidel_kinematic": co_kin[0],
            **({f"monolithic_{BASELINE_COMMIT}_prefix": mono_before[0]} if mono_before else {}),
            f"camt_jacobi_first_{EXTERNAL_S:g}s": camt_ext[0][0],
            f"camt_jacobi_first_{EXTERNAL_S:g}s_floor_c": camt_ext[1][0],
            **{name.lower(): real[0] for name, (real, _) in ext.items()},
            **{f"{name.lower()}_floor_c": floor[0] for name, (_, floor) in ext.items()},
        },
        master_own_us={
            **{f"floor_c_{c}": own[c][1] for c in couplings},
            **{f"cosim_{c}": own_cosim[c][1] for c in couplings},
        },
        ratios={
            **{f"cosim/floor_c {c}": co[c][0] / f[c][0] for c in couplings},
            "cosim/floor_c gauss-seidel python loop": co_py[0] / f_py[0],
            **{
                f"{name.lower()}/cosim_jacobi": real[0] / co["jacobi"][0]
                for name, (real, _) in ext.items()
            },
        },
        real_time_factor={
            **{c: h_us / co[c][0] for c in couplings},
            "gauss-seidel python loop": h_us / co_py[0],
        },
        baseline={
            "commit": BASELINE_COMMIT,
            "monolithic_us_per_step_recorded": BASELINE_MONOLITHIC_US,
            "note": "46c2e2d's pure-Python monolithic backend: 40 us/step on the issue's "
            "machine (paper scenario, h = 0.1 ms)",
        },
    )
    return rows
