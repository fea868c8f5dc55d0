"""`camt init DIR` and `camt fmus --out DIR`: what a user's own project starts from.

`camt init` writes a folder that runs as it is, from anywhere, with nothing of the
repository: a scenario (the 1→2 upshift at 200 N·m), a four-point sweep over two stage
durations of it, and a README with the commands. Paths inside are relative to the files
that hold them (a scenario's FMU paths, a sweep's `base`), so the folder can be moved.
`camt fmus` copies the project's FMUs (FMI 2.0 and FMI 3.0 builds) for a user who drops
them into another tool.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from camt import __version__, paths

SCENARIO = """\
# A 1→2 upshift at 200 N·m from 10 m/s, every stage 0.2 s (the paper's t_D).
# Run it:  camt run upshift.yaml --out out/upshift
# The FMUs are the project's own (CamtPlant.fmu, ShiftController.fmu) unless you name
# others: plant: {fmu: my_plant.fmu}  (a path relative to this file).
name: upshift
description: 1→2 upshift at 200 N·m demand, all stage durations 0.2 s (t_D)
controller:
  parameters:
    t_D: 0.2              # [s] duration of each shift stage
simulation:
  step: 1.0e-4            # [s] communication step
  stop_time: 1.5          # [s]
  coupling: gauss-seidel
initial:
  gear: 1
  vehicle_speed: 10.0     # [m/s]
driver:
  torque_demand: 200.0    # [N·m] at the motor
  shifts:
    - {at: 0.1, gear: 2}  # [s] request of the 1→2 upshift
expect:
  - {metric: duration, shift: 0, max: 1.0}   # [s] the shift completes within 1 s
"""

SWEEP = """\
# Four co-simulations of upshift.yaml: the release and reinstatement durations on a 2×2 grid.
# Run it:  camt sweep sweep.yaml --out out/sweep   (Dask, one worker per core)
name: stage_durations
description: release and reinstatement duration of the 1→2 upshift
base: upshift.yaml        # relative to this file
sample: grid
parameters:
  controller.t_release: {values: [0.05, 0.2]}     # [s]
  controller.t_reinstate: {values: [0.05, 0.2]}   # [s]
metrics: [duration, peak_jerk, peak_jerk_lp10]
constraints:
  - {metric: peak_jerk_lp10, max: 80.0}   # [m/s³] shift impact, 10 Hz low-passed jerk
pareto: {x: duration, y: peak_jerk}
timeout: 120.0            # [s] per point
"""

README = """\
# My camt-cosim project

Written by `camt init` (camt-cosim {version}).

    camt run upshift.yaml --out out/upshift     # traces.csv, metrics.json, plot, run.json
    camt sweep sweep.yaml --out out/sweep       # results.csv, pareto.png, summary.md
    camt check-fmu fmus/CamtPlant.fmu --role plant
    camt fmus --out fmus                        # the project's FMUs, to use in other tools

`upshift.yaml` is the scenario: the driver's torque demand and shift requests, the
controller's parameters, the communication step. `sweep.yaml` varies two of its
parameters. Change them, or copy `upshift.yaml` and name a third party's FMU under
`plant: {{fmu: ...}}` or `controller: {{fmu: ...}}` (`camt check-fmu` first).
"""


class StarterError(RuntimeError):
    """The starter folder cannot be written (the message says where and why)."""


def init_project(folder: Path, force: bool = False) -> list[Path]:
    """Write the starter files into `folder` (created if missing); refuse to overwrite an
    existing file unless `force`. Returns the files written."""
    files = {
        folder / "upshift.yaml": SCENARIO,
        folder / "sweep.yaml": SWEEP,
        folder / "README.md": README.format(version=__version__),
    }
    existing = [f for f in files if f.exists()]
    if existing and not force:
        raise StarterError(
            f"{existing[0]} exists; camt init writes only into new files (--force overwrites)"
        )
    folder.mkdir(parents=True, exist_ok=True)
    for path, text in files.items():
        path.write_text(text)
    return list(files)


FMU_NAMES = ("CamtPlant.fmu", "ShiftController.fmu", "CamtPlant-fmi3.fmu",
             "ShiftController-fmi3.fmu")  # fmt: skip


def copy_fmus(folder: Path) -> list[Path]:
    """Copy the project's FMUs (built first when missing or stale) into `folder`."""
    from camt.orchestration.running.runner import ensure_fmus_built

    source = ensure_fmus_built(quiet=False)
    folder.mkdir(parents=True, exist_ok=True)
    copied = []
    for name in FMU_NAMES:
        if (source / name).is_file():
            copied.append(Path(shutil.copy2(source / name, folder / name)))
    if not copied:
        raise StarterError(f"no FMUs found in {source}")
    return copied


def shipped_scenarios() -> Path:
    """The folder of the scenarios that come with the package."""
    return paths.scenarios_dir()
