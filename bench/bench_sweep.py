"""`make bench-sweep`: where a sweep point's time goes, what isolation costs it, and sweep
throughput with 1 and 2 Dask workers, FMUs in-process vs isolated.

1. Per point, in this process, no Dask: the first POINTS points of the shipped example sweep
   (scenarios/sweeps/stage_durations_1_2_sweep.yaml, the 1→2 upshift, 15 000 steps, FMU
   backend) through `sweep.run_point` with `isolation` "none" (the FMUs in this process),
   "warm" (a warm child) and, for reference, "cold" (a fresh child per point), interleaved
   point by point and repeated REPEATS times, so that a change of the machine's load hits
   all alike. Reported: min and median per point, and isolation's cost, warm / none - 1,
   as the median of the back-to-back pairs with its 95 % confidence interval (distribution-
   free, from the pairs' order statistics; goal ≤ 5 %) and, for reference, from the minima
   (the least disturbed runs: one sample each, so the noisier figure). The same points,
   timed by parts: the in-process point (scenario, FMU instances, master.run, metrics) and
   the isolated one (the parent's job files, the child's master.run, the rest of the round
   trip).
2. Whole sweeps through `sweep.run_sweep` on a LocalCluster, each in a fresh process: the
   example sweep's three parameters on a Latin-hypercube sample of SWEEP_POINTS points,
   1 and 2 workers × isolation "none" and "warm", SWEEP_REPEATS interleaved rounds (the
   order reversed every other round). Per run: points per minute after the start-up (from
   the cluster up and the FMUs delivered to the last row) and including it; the CPU time
   per point of the parent (the client and, in a LocalCluster, the scheduler and the
   nannies: while the points ran, and over the whole run with its imports and the report)
   and of the workers with their children (whole run); and how many cores other work on
   the machine took meanwhile (/proc/stat's busy time minus this run's own). Goals:
   2 workers ≥ 1.8× 1 worker, isolated ≥ 0.9× in-process, judged on the median over the
   rounds of each round's own ratio (the runs it compares are at most two runs apart, so a
   change of the machine's speed between rounds — a fixed Python loop's CPU time varies by
   up to 1.8x from one minute to the next here — cancels out), printed with the rounds'
   range; the ratio of the per-configuration medians too, as before.

   Per run also the workers' CPU (with their warm children) per point from the cluster up to
   the last row (SweepOutcome.workers_cpu_s: their start excluded), against the same points'
   CPU one after another in this process without Dask (in-process, and warm-isolated with
   the child's CPU; interleaved point by point): the difference is what Dask and the
   machine's contention add to a point.
3. An idle 2-worker LocalCluster for IDLE_S seconds: the CPU [ms/s] of the parent (client,
   scheduler, nannies) and of each worker, with the sweep's DASK_CONFIG and with Dask's
   defaults for the settings it changes.

The figures land in bench/sweep_results.json. About 13-16 minutes; kept out of `make bench`.
"""

from __future__ import annotations

import functools
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SWEEP = ROOT / "scenarios" / "sweeps" / "stage_durations_1_2_sweep.yaml"
POINTS = 16  # points timed one by one (part 1)
REPEATS = 12  # rounds over them: 192 back-to-back pairs (64 gave a 95 % interval of about
# ±3.5 % around the median: wider than the goal's margin)
COLD_POINTS = 2  # of those, also with a fresh child each (first round only)
SWEEP_POINTS = 96  # points of each whole sweep (part 2)
SWEEP_REPEATS = 5  # interleaved rounds of the four whole-sweep configurations (odd: a
# median that is one run; rounds differ by up to 20 % on this machine)
CONFIGS = (("none", 1), ("warm", 1), ("none", 2), ("warm", 2))

_SWEEP_RUN = """
import json, os, resource, sys, time
from pathlib import Path
from camt.orchestration.studies.sweep import load_sweep, run_sweep

def busy():  # jiffies of all CPUs doing anything but idle and iowait
    v = [int(x) for x in open("/proc/stat").readline().split()[1:]]
    return sum(v) - v[3] - v[4]

def cpu(who):
    r = resource.getrusage(who)
    return r.ru_utime + r.ru_stime

b0, t0 = busy(), time.monotonic()
o = run_sweep(load_sweep(sys.argv[1]), Path(sys.argv[2]), workers=int(sys.argv[3]),
              isolation=sys.argv[4], quiet=True)
from camt.orchestration.safety.isolation import close_warm_children
close_warm_children()
b1, t1 = busy(), time.monotonic()
own = cpu(resource.RUSAGE_SELF) + cpu(resource.RUSAGE_CHILDREN)
other = (b1 - b0) / os.sysconf("SC_CLK_TCK") - own
print(json.dumps({"ran": o.ran, "failed": o.failed, "wall_s": o.wall_s, "workers": o.workers,
                  "startup_s": o.startup_s, "last_s": o.last_s, "points_cpu_s": o.points_cpu_s,
                  "workers_points_cpu_s": o.workers_cpu_s, "tasks": o.tasks,
                  "parent_cpu_s": cpu(resource.RUSAGE_SELF),
                  "workers_cpu_s": cpu(resource.RUSAGE_CHILDREN),
                  "other_cores": max(other, 0.0) / (t1 - t0)}))
"""


def _lhs_sweep(folder: Path) -> Path:
    """The example sweep with SWEEP_POINTS points (its base scenario by absolute path)."""
    text = SWEEP.read_text()
    text = text.replace("sample: {method: lhs, n: 48, seed: 2015}",
                        f"sample: {{method: lhs, n: {SWEEP_POINTS}, seed: 2015}}")  # fmt: skip
    base = SWEEP.parent.parent / "upshift_1_2.yaml"
    text = text.replace("base: ../upshift_1_2.yaml", f"base: {base}")
    if f"n: {SWEEP_POINTS}" not in text or str(SWEEP.parent.parent) not in text:
        raise RuntimeError(f"{SWEEP}: its sample or base line changed; update bench_sweep")
    path = folder / "bench_sweep.yaml"
    path.write_text(text)
    return path


class _Timer:
    """Wall time of calls to module functions, by name (replaced while `with`-ed)."""

    def __init__(self, *targets) -> None:
        self.targets = targets
        self.spent: dict[str, float] = {}

    def __enter__(self) -> _Timer:
        self._saved = []
        for module, name in self.targets:
            inner = getattr(module, name)
            self._saved.append((module, name, inner))
            setattr(module, name, self._wrap(name, inner))
        return self

    def _wrap(self, name, inner):
        @functools.wraps(inner)
        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return inner(*args, **kwargs)
            finally:
                self.spent[name] = self.spent.get(name, 0.0) + time.perf_counter() - t0

        return timed

    def __exit__(self, *exc) -> None:
        for module, name, inner in self._saved:
            setattr(module, name, inner)


def median_ci(values: list[float], confidence: float = 0.95) -> tuple[float, float]:
    """A distribution-free confidence interval for the median of `values`: the order
    statistics x_(k) and x_(n+1-k) with the largest k for which Binomial(n, 1/2) puts at
    most (1 - confidence) / 2 below k (at least 6 values for 95 %; fewer give the range)."""
    x = sorted(values)
    n = len(x)
    tail = (1.0 - confidence) / 2.0
    k, below = 0, 0.0  # below: P(Binomial(n, 1/2) <= k - 1)
    while k < n // 2 and below + math.comb(n, k) / 2.0**n <= tail:
        below += math.comb(n, k) / 2.0**n
        k += 1
    k = max(k, 1)
    return x[k - 1], x[n - k]


def per_point() -> dict:
    """Per-point wall times [s] with each isolation, isolation's cost, and the parts."""
    from camt.orchestration.cosim import master
    from camt.orchestration.running import runner
    from camt.orchestration.running.runner import ensure_default_fmus
    from camt.orchestration.safety import isolation
    from camt.orchestration.safety.isolation import close_warm_children
    from camt.orchestration.studies import sweep as sweep_module
    from camt.orchestration.studies.sweep import load_sweep, run_point

    sweep = load_sweep(SWEEP)
    ensure_default_fmus(sweep.base, quiet=True)

    def one(values, isolation_kind: str) -> tuple[float, dict]:
        t0 = time.perf_counter()
        row = run_point(sweep.base, values, "fmu", sweep.timeout, sweep.shift, sweep.metrics,
                        isolation=isolation_kind)  # fmt: skip
        wall = time.perf_counter() - t0
        if row["status"] != "ok":
            raise RuntimeError(f"bench point failed ({isolation_kind}): {row['error']}")
        return wall, row

    one(sweep.points[0], "none")  # first use: the exchange helper compiled, FMUs extracted
    one(sweep.points[0], "warm")  # the warm child started
    times: dict[str, list[float]] = {"none": [], "warm": [], "cold": []}
    for r in range(REPEATS):
        for k, values in enumerate(sweep.points[:POINTS]):
            kinds = ("none", "warm") if (r + k) % 2 == 0 else ("warm", "none")
            kinds += ("cold",) if r == 0 and k < COLD_POINTS else ()
            for kind in kinds:
                times[kind].append(one(values, kind)[0])

    # the parts, one more round (the timers cost ~µs a call)
    parts: dict[str, dict[str, float]] = {}
    for kind in ("none", "warm"):
        targets = [(runner, "make_slaves"), (master, "run"), (sweep_module, "apply"),
                   (sweep_module, "point_figures"), (isolation, "_write_job"),
                   (isolation, "_outcome"), (isolation, "_watch")]  # fmt: skip
        child_run = 0.0
        with _Timer(*targets) as timer:
            t0 = time.perf_counter()
            for values in sweep.points[:POINTS]:
                if kind == "warm":  # master.run in the child: its own wall time, in the row?
                    result, _ = isolation.summarize_isolated(
                        sweep_module.apply(sweep.base, values),
                        functools.partial(sweep_module.point_figures, shift=sweep.shift,
                                          metrics=sweep.metrics),
                    )  # fmt: skip
                    child_run += result.wall_s
                else:
                    one(values, kind)
            total = time.perf_counter() - t0
        spent = {k: v / POINTS for k, v in timer.spent.items()}
        spent["total"] = total / POINTS
        if kind == "warm":
            spent["child master.run"] = child_run / POINTS
        parts[kind] = spent
    close_warm_children()

    stats = {k: {"min": min(t), "median": statistics.median(t), "n": len(t)}
             for k, t in times.items()}  # fmt: skip
    pairs = [w / n - 1.0 for w, n in zip(times["warm"], times["none"], strict=True)]
    return {
        "per_point_s": stats,
        "isolation_cost_of_minima": stats["warm"]["min"] / stats["none"]["min"] - 1.0,
        "isolation_cost_median_of_pairs": statistics.median(pairs),
        "isolation_cost_median_of_pairs_ci95": median_ci(pairs),
        "pairs": len(pairs),
        "points": POINTS,
        "repeats": REPEATS,
        "parts_s": parts,
    }


def whole_sweep(path: Path, workers: int, isolation: str, out: Path) -> dict:
    proc = subprocess.run(
        [sys.executable, "-c", _SWEEP_RUN, str(path), str(out), str(workers), isolation],
        check=True, capture_output=True, text=True, cwd=ROOT,
    )  # fmt: skip
    r = json.loads(proc.stdout.strip().splitlines()[-1])
    good = r["ran"] - r["failed"]
    r["per_minute_steady"] = 60.0 * good / (r["last_s"] - r["startup_s"])
    r["per_minute_total"] = 60.0 * good / r["wall_s"]
    r["parent_points_cpu_ms_per_point"] = 1e3 * r["points_cpu_s"] / r["ran"]
    r["parent_cpu_ms_per_point"] = 1e3 * r["parent_cpu_s"] / r["ran"]
    r["workers_cpu_ms_per_point"] = 1e3 * r["workers_cpu_s"] / r["ran"]
    r["workers_points_cpu_ms_per_point"] = 1e3 * r["workers_points_cpu_s"] / r["ran"]
    return r


_IDLE_RUN = """
import json, logging, sys, time
import dask, psutil
from distributed import Client, LocalCluster
from camt.orchestration.studies.sweep import DASK_CONFIG

def cpu(p):
    t = p.cpu_times()
    return t.user + t.system

if __name__ == "__main__":
    config = DASK_CONFIG if sys.argv[1] == "sweep" else {
        k: v for k, v in DASK_CONFIG.items() if "tick" not in k and "system-monitor" not in k}
    with dask.config.set(config):
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR)
        client = Client(cluster)
        time.sleep(3.0)  # the workers settled
        me = psutil.Process()
        workers = [p for p in me.children() if "resource_tracker" not in " ".join(p.cmdline())]
        t0, p0, w0 = time.monotonic(), cpu(me), [cpu(w) for w in workers]
        time.sleep(float(sys.argv[2]))
        dt = time.monotonic() - t0
        print(json.dumps({"parent_ms_per_s": 1e3 * (cpu(me) - p0) / dt,
                          "workers_ms_per_s": [1e3 * (cpu(w) - c) / dt
                                               for w, c in zip(workers, w0)]}))
        client.close()
        cluster.close()
"""
IDLE_S = 10.0  # how long the idle cluster is watched [s]


def idle_cluster() -> dict:
    """CPU [ms/s] an idle 2-worker LocalCluster takes, in the parent (client, scheduler,
    nannies) and in each worker: with the sweep's DASK_CONFIG and with Dask's defaults for
    the settings it changes (the event-loop tick, the system monitor)."""
    figures = {}
    for kind in ("defaults", "sweep"):
        proc = subprocess.run([sys.executable, "-c", _IDLE_RUN, kind, str(IDLE_S)], check=True,
                              capture_output=True, text=True, cwd=ROOT)  # fmt: skip
        figures[kind] = json.loads(proc.stdout.strip().splitlines()[-1])
    return figures


def points_alone(path: Path) -> dict:
    """CPU [s] of each of the whole sweeps' points run one after another in this process, no
    Dask — in-process and in a warm child, interleaved point by point: what a point costs
    by itself, against which the sweeps' CPU per point shows Dask's and isolation's part.
    Warm: this process and its children (sweep.worker_cpu_s, as in a worker)."""
    from camt.orchestration.safety.isolation import close_warm_children
    from camt.orchestration.studies.sweep import load_sweep, run_point, worker_cpu_s

    sweep = load_sweep(path)
    cpu: dict[str, list[float]] = {"none": [], "warm": []}
    for kind in cpu:  # warm-up: the helper compiled, the FMUs extracted, the child started
        run_point(sweep.base, sweep.points[0], "fmu", sweep.timeout, sweep.shift, sweep.metrics,
                  isolation=kind)  # fmt: skip
    for k, values in enumerate(sweep.points):
        for kind in ("none", "warm") if k % 2 == 0 else ("warm", "none"):
            c0 = worker_cpu_s()
            row = run_point(sweep.base, values, "fmu", sweep.timeout, sweep.shift, sweep.metrics,
                            isolation=kind)  # fmt: skip
            cpu[kind].append(worker_cpu_s() - c0)
            if row["status"] != "ok":
                raise RuntimeError(f"bench point failed ({kind}): {row['error']}")
    close_warm_children()
    return {kind: {"mean_ms": 1e3 * statistics.mean(c), "median_ms": 1e3 * statistics.median(c),
                   "n": len(c)} for kind, c in cpu.items()}  # fmt: skip


def _ratios(runs: dict, name: str, over: str, under: str, med: dict, med_total: dict) -> dict:
    """Configuration `over` against `under`: each round's ratio of steady points/min (the
    two runs of a round are at most two runs apart), their median and range, and the ratios
    of the per-configuration medians, steady and with the start-up."""
    per_round = [a["per_minute_steady"] / b["per_minute_steady"]
                 for a, b in zip(runs[over], runs[under], strict=True)]  # fmt: skip
    return {
        f"{name}_rounds": per_round,
        f"{name}_median_of_rounds": statistics.median(per_round),
        name: med[over] / med[under],
        f"{name}_total": med_total[over] / med_total[under],
    }


def _ratio_line(figures: dict, name: str) -> str:
    rounds = figures[f"{name}_rounds"]
    return (f"{figures[f'{name}_median_of_rounds']:.2f} x, the median of the rounds' ratios "
            f"({min(rounds):.2f}-{max(rounds):.2f}); medians' ratio {figures[name]:.2f} x "
            f"after start-up, {figures[f'{name}_total']:.2f} x with it")  # fmt: skip


def _loadavg() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


def main() -> None:
    figures: dict = {"loadavg_start": _loadavg(), "cpus": os.cpu_count()}
    print(f"load average at the start: {figures['loadavg_start']} ({os.cpu_count()} CPUs)")
    p = per_point()
    figures["per_point"] = p
    s = p["per_point_s"]
    ms = {k: f"{v['min'] * 1e3:.0f} / {v['median'] * 1e3:.0f} ms" for k, v in s.items()}
    print(f"one point ({p['points']} points x {p['repeats']} rounds, min / median): "
          f"in-process {ms['none']}, warm-isolated {ms['warm']}, "
          f"fresh child {ms['cold']}")  # fmt: skip
    lo, hi = p["isolation_cost_median_of_pairs_ci95"]
    print(f"isolation costs {100 * p['isolation_cost_median_of_pairs']:+.1f} % of a point "
          f"(median of {p['pairs']} back-to-back pairs; 95 % interval {100 * lo:+.1f} to "
          f"{100 * hi:+.1f} %; goal <= 5 %), {100 * p['isolation_cost_of_minima']:+.1f} % "
          "from the minima")  # fmt: skip
    for kind, label in (("none", "in-process"), ("warm", "warm-isolated")):
        parts = ", ".join(f"{k} {v * 1e3:.1f}" for k, v in p["parts_s"][kind].items())
        print(f"  {label} point by parts [ms]: {parts}", flush=True)

    idle = idle_cluster()
    figures["idle_cluster_cpu_ms_per_s"] = idle
    for kind, label in (("defaults", "Dask's defaults"), ("sweep", "sweep.DASK_CONFIG")):
        w = ", ".join(f"{x:.0f}" for x in idle[kind]["workers_ms_per_s"])
        print(f"idle 2-worker LocalCluster, {label}: parent {idle[kind]['parent_ms_per_s']:.0f} "
              f"ms/s of CPU, workers {w} ms/s", flush=True)  # fmt: skip

    runs: dict[str, list[dict]] = {f"{i}{w}": [] for i, w in CONFIGS}
    with tempfile.TemporaryDirectory() as tmp:
        path = _lhs_sweep(Path(tmp))
        alone = points_alone(path)
        figures["points_alone_cpu"] = alone
        print(f"the sweeps' {alone['none']['n']} points one after another, no Dask, CPU per "
              f"point mean / median: in-process {alone['none']['mean_ms']:.0f} / "
              f"{alone['none']['median_ms']:.0f} ms, warm-isolated (parent and child) "
              f"{alone['warm']['mean_ms']:.0f} / {alone['warm']['median_ms']:.0f} ms "
              f"({100 * (alone['warm']['mean_ms'] / alone['none']['mean_ms'] - 1):+.1f} %)",
              flush=True)  # fmt: skip
        for rnd in range(SWEEP_REPEATS):
            order = CONFIGS if rnd % 2 == 0 else tuple(reversed(CONFIGS))
            for isolation, workers in order:
                out = Path(tmp) / f"{isolation}{workers}-{rnd}"
                r = whole_sweep(path, workers, isolation, out)
                runs[f"{isolation}{workers}"].append(r)
                label = "in-process" if isolation == "none" else "isolated (warm)"
                print(f"sweep round {rnd + 1}, {workers} worker(s), {label}: "
                      f"{r['per_minute_steady']:.0f} points/min after start-up "
                      f"({r['per_minute_total']:.0f} with its {r['startup_s']:.1f} s), "
                      f"{r['ran']} points in {r['tasks']} tasks, {r['failed']} failed; CPU "
                      f"per point while the points ran: parent "
                      f"{r['parent_points_cpu_ms_per_point']:.0f} ms, workers and children "
                      f"{r['workers_points_cpu_ms_per_point']:.0f} ms (point alone "
                      f"{alone[isolation]['mean_ms']:.0f}); over the whole run, starts "
                      f"included: parent {r['parent_cpu_ms_per_point']:.0f}, workers "
                      f"{r['workers_cpu_ms_per_point']:.0f}; other work meanwhile "
                      f"{r['other_cores']:.2f} cores", flush=True)  # fmt: skip
    figures["sweeps"] = runs
    med = {k: statistics.median(r["per_minute_steady"] for r in v) for k, v in runs.items()}
    med_total = {k: statistics.median(r["per_minute_total"] for r in v) for k, v in runs.items()}
    figures["median_per_minute_steady"] = med
    figures["median_per_minute_total"] = med_total
    for isolation, label in (("none", "in-process"), ("warm", "isolated")):
        name = f"speedup_{isolation}"
        figures.update(_ratios(runs, name, f"{isolation}2", f"{isolation}1", med, med_total))
        print(f"2 workers / 1 worker, {label}: {_ratio_line(figures, name)} (goal >= 1.8)")
    for workers in (1, 2):
        name = f"isolated_over_in_process_{workers}"
        figures.update(_ratios(runs, name, f"warm{workers}", f"none{workers}", med, med_total))
        print(f"isolated / in-process, {workers} worker(s): {_ratio_line(figures, name)} "
              "(goal >= 0.9)")  # fmt: skip
    figures["loadavg_end"] = _loadavg()
    print(f"load average at the end: {figures['loadavg_end']}")
    out = ROOT / "bench" / "sweep_results.json"
    out.write_text(json.dumps(figures, indent=2) + "\n")
    print(f"wrote {out.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
