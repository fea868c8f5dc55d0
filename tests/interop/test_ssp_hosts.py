"""The SSP archive of `camt export-ssp` alone reproduces the scenario in other tools: Ecos
(its CLI and ecospy), libcosim (`from_ssp_file`) and fmu-manipulation-toolbox (its SSP import)
run plant, controller and the scenario's driver FMU with the archive's parameter sets, and
their traces equal `camt run` with `coupling: jacobi` over a whole 1→2 upshift and 2→1
downshift with tabulated torque demand and grade (tests/interop/scenarios/up_down.yaml).

What each tool does with the archive's parameter sets (orchestration/interop/ssp.py): libcosim
applies each component's first set by default; Ecos applies the sets named on its command
line (`--parameterSet scenario`) or in `init(parameter_set=...)`; fmu-manipulation-toolbox
2.0 reads no ParameterBindings and exposes no ports from an SSP whose connections are all
between components — its own START and OUTPUT rules give them (the test reads the .ssv).
"""

from __future__ import annotations

import csv
import dataclasses
import os
import shutil
import stat
import subprocess
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest

from camt.orchestration.cli import main
from camt.orchestration.cosim import master
from camt.orchestration.interop.ssp import PARAMETER_SET
from camt.orchestration.running.runner import (
    ensure_default_fmus,
    make_slaves,
    plant_parameter_values,
)
from camt.orchestration.scenario.language import load

pytestmark = pytest.mark.integration

UP_DOWN = Path(__file__).resolve().parent / "scenarios" / "up_down.yaml"
TOLERANCE = 1e-9  # relative to each signal's largest magnitude
#: (component, signal) compared after every step
SIGNALS = {
    "plant": ("vehicle_speed", "vehicle_jerk", "motor_speed", "motor_current", "sleeve_position",
              "engaged_gear"),
    "controller": ("motor_voltage", "sleeve_force", "shift_stage"),
    "driver": master.EXTERNAL,
}  # fmt: skip
INTEGERS = {"engaged_gear", "shift_stage", "gear_request"}
SSV = "{http://ssp-standard.org/SSP1/SystemStructureParameterValues}"


@pytest.fixture(scope="module")
def scenario():
    s = dataclasses.replace(load(UP_DOWN), coupling="jacobi", initialization="exchange")
    ensure_default_fmus(s, quiet=True)
    return s


@pytest.fixture(scope="module")
def ours(scenario):
    """This project's Jacobi trace: row k at t_k (the driver's columns shifted so that row k
    holds the value set at t_k, as a tool records the driver's outputs at t_k)."""
    plant, controller = make_slaves(scenario, "fmu")
    result = master.run(scenario, plant, controller)
    assert result.error is None
    trace = result.trace.copy()
    for name in master.EXTERNAL:
        j = master.SIGNALS.index(name)
        trace[:-1, j] = trace[1:, j]
        trace[-1, j] = np.nan
    gear = trace[:, master.SIGNALS.index("engaged_gear")]
    assert gear[12000] == 2 and gear[-1] == 1  # both shifts completed
    return trace


@pytest.fixture(scope="module")
def archive(scenario, tmp_path_factory):
    out = tmp_path_factory.mktemp("ssp") / "system.ssp"
    assert main(["export-ssp", str(UP_DOWN), "-o", str(out)]) == 0
    return out


def _compare(theirs: dict, ours, rows: slice, where: str, atol: float = 0.0) -> None:
    """theirs[name]: values at t_k for k in `rows` of our trace (the last row: no driver value)."""
    for name, got in theirs.items():
        column = ours[rows, master.SIGNALS.index(name)]
        keep = np.isfinite(column)
        scale = max(np.max(np.abs(column[keep])), 1e-300)
        difference = np.abs(np.asarray(got)[keep] - column[keep])
        bad = np.flatnonzero(difference > TOLERANCE * scale + atol)
        assert not bad.size, (where, name, float(np.max(difference) / scale), int(bad[0]))


def test_ecos_runs_the_archive(scenario, ours, archive):
    """ecospy loads the archive with Ecos's SSP loader (as its CLI does); read after every
    step at full precision."""
    from ecospy import EcosSimulation

    n = scenario.n_steps
    theirs = {name: np.empty(n) for names in SIGNALS.values() for name in names}
    with EcosSimulation(step_size=scenario.step, ssp_path=str(archive)) as sim:
        sim.init(parameter_set=PARAMETER_SET)
        for k in range(n):
            sim.step(1)
            for role, names in SIGNALS.items():
                for name in names:
                    get = sim.get_integer if name in INTEGERS else sim.get_real
                    theirs[name][k] = get(f"{role}::{name}")
    _compare(theirs, ours, slice(1, None), "ecos")


def test_the_ecos_cli_runs_the_archive_with_its_parameter_set(scenario, ours, archive, tmp_path):
    """The README's recipe: the CLI made executable in a tools folder, run from out/, with
    nothing Python-specific in its environment. Its CSV prints reals with std::to_string
    (6 decimals): the comparison allows half a unit of the last printed digit."""
    ecospy = pytest.importorskip("ecospy")
    tools, out = tmp_path / "tools", tmp_path / "out"
    tools.mkdir()
    out.mkdir()
    exe = tools / "ecos"
    shutil.copy2(Path(ecospy.__file__).parent / "binaries" / "ecos", exe)
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR)
    shutil.copy2(archive, out / "system.ssp")
    applied = {
        "plant": plant_parameter_values(scenario),
        "controller": scenario.controller.parameters,
    }
    # the columns to write (Ecos's CsvConfig): the compared signals and the parameters set;
    # without it the CLI writes every variable (the README's recipe: 20 MB for 1.5 s)
    ns = "http://github.com/Ecos-platform/libecos/resources/schema/CsvConfig"
    ET.register_namespace("ecos", ns)
    config = ET.Element(f"{{{ns}}}CsvConfig")
    components = ET.SubElement(config, f"{{{ns}}}components")
    for role in SIGNALS:
        node = ET.SubElement(components, f"{{{ns}}}component", name=role)
        for name in (*SIGNALS[role], *applied.get(role, {})):
            ET.SubElement(node, f"{{{ns}}}variable", name=name)
    ET.ElementTree(config).write(out / "csv.xml", encoding="UTF-8", xml_declaration=True)
    hidden = ("LD_PRELOAD", "PYTHONHOME", "PYTHONPATH", "VIRTUAL_ENV", "LD_LIBRARY_PATH")
    env = {k: v for k, v in os.environ.items() if k not in hidden}
    env["PATH"] = "/usr/bin:/bin"
    proc = subprocess.run(
        ["../tools/ecos", "simulate", "--path", "system.ssp", "--stepSize", repr(scenario.step),
         "--stopTime", repr(scenario.stop_time), "--parameterSet", PARAMETER_SET, "--noParallel",
         "--logLevel", "warn", "--csvConfig", "csv.xml"],
        cwd=out, env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    with open(out / "system.csv") as f:
        reader = csv.reader(f)
        header = [h.strip().split("[")[0] for h in next(reader)]
        rows = np.array([[float(x) for x in row] for row in reader])
    column = {name: j for j, name in enumerate(header)}
    # the parameter sets were applied: every value of the .ssv files is in the trace
    for role, values in applied.items():
        for key, value in values.items():
            assert abs(rows[0, column[f"{role}::{key}"]] - float(value)) <= 5e-7, (role, key)
    k = np.rint(rows[:, column["time"]] / scenario.step).astype(int)
    assert k[0] == 0 and len(k) == scenario.n_steps and np.all(np.diff(k) == 1)
    theirs = {n: rows[:, column[f"{r}::{n}"]] for r, names in SIGNALS.items() for n in names}
    _compare(theirs, ours, slice(0, scenario.n_steps), "ecos CLI", atol=5e-7)


def test_libcosim_runs_the_archive(scenario, ours, archive):
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver

    from camt.orchestration.interop.external_masters import quiet_libcosim

    quiet_libcosim()
    n = scenario.n_steps
    execution = CosimExecution.from_ssp_file(ssp_path=str(archive),
                                             step_size=round(scenario.step * 1e9))  # fmt: skip
    index = {info.name.decode(): info.index for info in execution.slave_infos()}
    refs = {
        role: {v.name.decode(): v.reference for v in execution.slave_variables(index[role])}
        for role in SIGNALS
    }
    observer = CosimObserver.create_time_series(buffer_size=n + 1)
    execution.add_observer(observer=observer)
    for role, names in SIGNALS.items():
        for name in names:
            kind = CosimVariableType.INTEGER if name in INTEGERS else CosimVariableType.REAL
            assert observer.start_time_series(index[role], refs[role][name], kind)
    execution.step(step_count=n)
    theirs = {}
    for role, names in SIGNALS.items():
        for name in names:
            read = (observer.time_series_integer_samples if name in INTEGERS
                    else observer.time_series_real_samples)  # fmt: skip
            samples = read(index[role], refs[role][name], 1, n)
            theirs[name] = np.asarray(samples[-1] if isinstance(samples, tuple) else samples)
            assert len(theirs[name]) == n, (name, len(theirs[name]))
    _compare(theirs, ours, slice(1, None), "libcosim")


def test_fmu_manipulation_toolbox_runs_the_archive(scenario, ours, archive, tmp_path):
    from fmpy import simulate_fmu
    from fmu_manipulation_toolbox.assembly import Assembly

    shutil.copy2(archive, tmp_path / "system.ssp")
    assembly = Assembly("system.ssp", default_step_size=repr(scenario.step), fmu_directory=tmp_path)
    root = assembly.root
    # its SSP import (alpha) took the components and their connections, and nothing else:
    # no start values from the parameter sets, no container ports
    assert len(root.fmu_names_list) == 3 and len(root.links) >= 12
    assert not root.start_values and not root.input_ports and not root.output_ports
    fmu_of = {Path(name).stem: name for name in root.fmu_names_list}
    component = {"plant": fmu_of["CamtPlant"], "controller": fmu_of["ShiftController"],
                 "driver": fmu_of["CamtDriver"]}  # fmt: skip
    with zipfile.ZipFile(archive) as z:
        for role in ("plant", "controller"):
            for p in ET.fromstring(z.read(f"resources/{role}.ssv")).iter(f"{SSV}Parameter"):
                (value,) = list(p)
                root.add_start_value(component[role], p.get("name"), value.get("value"))
    for role, names in SIGNALS.items():
        for name in names:
            root.add_output(component[role], name, name)
    assembly.make_fmu()
    names = [n for names in SIGNALS.values() for n in names]
    result = simulate_fmu(str(tmp_path / "system.fmu"), stop_time=scenario.stop_time,
                          step_size=scenario.step, output_interval=scenario.step,
                          output=names)  # fmt: skip
    assert len(result) == scenario.n_steps + 1
    _compare({n: result[n] for n in names}, ours, slice(None), "fmu-manipulation-toolbox")
