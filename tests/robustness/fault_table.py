"""The fault-containment table: every fault of faults.CATALOGUE in every mode, as markdown.

    .venv/bin/python tests/robustness/fault_table.py [--out out/fault_containment.md]
        [--fault ID ...] [--mode cli|cli-no-isolate|isolated|inprocess ...]

Each fault runs in a child process of its own (`faults.py ... FAULT MODES...`), so that a trial
that takes its process down (a fault not contained in-process) is scored as such instead of
ending the table. Writes the table and prints it; exit 0 when every trial was contained.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(1, str(HERE.parent.parent))

import faults  # noqa: E402
from faults import CATALOGUE, CRITERIA, MODES, Score, Trial  # noqa: E402

HEADINGS = {
    "parent_alive": "parent alive",
    "typed_error": "typed error, context",
    "partial_results": "partial results",
    "no_call_after_fatal": "no call after Fatal",
    "no_leftovers": "no orphan / temp dir",
}


def run_fault(fault, modes, fmu_dir: Path, work: Path) -> list[Trial]:
    """The fault's trials in a child process; the ones it did not report are scored as a
    dead parent (the child running them died)."""
    cmd = [sys.executable, str(HERE / "faults.py"), str(fmu_dir), str(work), fault.id, *modes]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=work.parent)
    done = {}
    for line in proc.stdout.splitlines():
        if line.startswith("{"):
            trial = faults.trial_from_json(json.loads(line))
            done[trial.mode] = trial
    trials = []
    for mode in modes:
        if mode in done:
            trials.append(done[mode])
            continue
        why = f"the process running the trial died (exit {proc.returncode}): "
        why += (proc.stderr.strip().splitlines() or ["no output"])[-1][:200]
        trial = Trial(fault, mode, message=why)
        trial.scores = {k: Score(None, "") for k in CRITERIA}
        trial.scores["parent_alive"] = Score(False, why)
        trials.append(trial)
    return trials


def _cell(text: str) -> str:
    line = (text.strip().splitlines() or [""])[0]
    line = line if len(line) <= 140 else line[:137] + "..."
    return "`" + line.replace("`", "'").replace("|", "\\|") + "`" if line else ""


def markdown(trials: list[Trial], seconds: float) -> str:
    faults_tried = sorted({t.fault.id for t in trials})
    contained_faults = [f for f in faults_tried
                        if all(t.contained for t in trials if t.fault.id == f)]  # fmt: skip
    lines = [
        "# Fault containment",
        "",
        f"{len(faults_tried)} faults tried in {len(trials)} trials; "
        f"{len(contained_faults)} faults contained in every mode; "
        f"{sum(t.contained for t in trials)}/{len(trials)} trials contained "
        f"({seconds:.0f} s). Regenerate: `.venv/bin/python tests/robustness/fault_table.py`.",
        "",
        "Modes: `cli` = `camt run` (isolated by default), `cli-no-isolate` = `camt run "
        "--no-isolate`, `isolated` = `run_isolated` in the calling process, `inprocess` = "
        "`run_scenario` in the calling process. ✓ holds, ✗ fails, – does not apply "
        "(criteria: tests/robustness/faults.py).",
        "",
        "| mode | trials | contained |",
        "|---|---|---|",
    ]
    for mode in MODES:
        ts = [t for t in trials if t.mode == mode]
        if ts:
            lines.append(f"| {mode} | {len(ts)} | {sum(t.contained for t in ts)} |")
    lines += [
        "",
        "| fault | where | mode | " + " | ".join(HEADINGS[c] for c in CRITERIA)
        + " | contained | error (first line) |",
        "|---|---|---|" + "---|" * len(CRITERIA) + "---|---|",
    ]  # fmt: skip
    for t in trials:
        marks = [t.scores[c].mark for c in CRITERIA]
        lines.append(
            f"| {t.fault.what.replace('|', '/')} | {t.fault.where} | {t.mode} | "
            + " | ".join(marks)
            + f" | {'✓' if t.contained else '✗'} | {_cell(t.message)} |"
        )
    failed = [t for t in trials if not t.contained]
    if failed:
        lines += ["", "## Not contained", ""]
        for t in failed:
            lines.append(f"- **{t.fault.id}** [{t.mode}]")
            for c in CRITERIA:
                if t.scores[c].ok is False:
                    lines.append(f"  - {HEADINGS[c]}: {_cell(t.scores[c].detail)}")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out") / "fault_containment.md")
    parser.add_argument("--fault", action="append", choices=[f.id for f in CATALOGUE])
    parser.add_argument("--mode", action="append", choices=MODES)
    args = parser.parse_args(argv)
    chosen = [f for f in CATALOGUE if not args.fault or f.id in args.fault]
    t0 = time.perf_counter()
    trials: list[Trial] = []
    with tempfile.TemporaryDirectory(prefix="camt_fault_table_") as tmp:
        fmu_dir = Path(tmp) / "fmus"
        faults.build_fmus(fmu_dir)
        for fault in chosen:
            modes = [m for m in fault.modes() if not args.mode or m in args.mode]
            if not modes:
                continue
            work = Path(tmp) / fault.id
            work.mkdir()
            for trial in run_fault(fault, modes, fmu_dir, work):
                trials.append(trial)
                mark = "contained" if trial.contained else "NOT CONTAINED"
                print(f"{fault.id:30s} {trial.mode:15s} {mark}", file=sys.stderr, flush=True)
    text = markdown(trials, time.perf_counter() - t0)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)
    print(f"wrote {args.out}", file=sys.stderr)
    return 0 if all(t.contained for t in trials) else 1


if __name__ == "__main__":
    sys.exit(main())
