"""The native FMUs outside Python: a plain C host (tests/fmus/native_host.c) co-simulates
them Jacobi-style through a 1→2 upshift under `env -i` and matches `camt run`; the same host
under valgrind; a binary compiled afresh from the FMU's sources/ runs identically; the
binaries export only fmi2* and need nothing beyond libc/libm."""

from __future__ import annotations

import csv
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.integration

HERE = Path(__file__).resolve().parent
MODELS = ("CamtPlant", "ShiftController")
#: scenarios/upshift_1_2.yaml with Jacobi coupling: 200 N·m, request gear 2 at 0.1 s, t_D 0.2
H, STOP, DEMAND, SHIFT_AT, T_D = 1.0e-4, 1.5, 200.0, 0.1, 0.2
HOST_ARGS = ["--step", repr(H), "--stop", repr(STOP), "--torque-demand", repr(DEMAND),
             "--shift", f"{SHIFT_AT!r}:2",
             *(x for stage in ("t_release", "t_speed", "t_reinstate")
               for x in ("--set", f"controller.{stage}={T_D!r}")),
             "--set", "plant.initial_gear=1", "--set", "plant.initial_vehicle_speed=10.0",
             "--set", f"plant.initial_motor_torque={DEMAND!r}"]  # fmt: skip


def _native(fmu: Path) -> bool:
    with zipfile.ZipFile(fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    return root.find("CoSimulation").get("needsExecutionTool") == "false"


@pytest.fixture(scope="module")
def unzipped(fmu_dir, tmp_path_factory) -> dict[str, Path]:
    assert all(_native(fmu_dir / f"{m}.fmu") for m in MODELS), "the default FMUs must be native"
    out = {}
    for model in MODELS:
        folder = tmp_path_factory.mktemp(model)
        with zipfile.ZipFile(fmu_dir / f"{model}.fmu") as z:
            z.extractall(folder)
        out[model] = folder
    return out


@pytest.fixture(scope="module")
def host(unzipped, tmp_path_factory) -> Path:
    cc = shutil.which(os.environ.get("CC", "cc"))
    if cc is None:
        pytest.skip("no C compiler")
    exe = tmp_path_factory.mktemp("host") / "native_host"
    sources = unzipped["CamtPlant"] / "sources"  # the FMI headers the FMU was compiled with
    flags = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-D_POSIX_C_SOURCE=200809L"]
    cmd = [cc, *flags, f"-I{sources}", str(HERE / "native_host.c"), "-o", str(exe), "-ldl", "-lm"]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return exe


def _run_host(host: Path, plant: Path, controller: Path, out: Path, prefix=(), args=None) -> dict:
    proc = subprocess.run(
        [*prefix, str(host), str(plant), str(controller), str(out), *(args or HOST_ARGS)],
        env={}, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    return _read(out) | {"_stderr": proc.stderr}


def _read(path: Path) -> dict[str, np.ndarray]:
    with open(path) as f:
        rows = list(csv.reader(f))
    names, data = rows[0], np.array(rows[1:], dtype=float)
    return {n: data[:, k] for k, n in enumerate(names)}


@pytest.fixture(scope="module")
def host_trace(host, unzipped, tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("trace") / "trace.csv"
    return _run_host(host, unzipped["CamtPlant"], unzipped["ShiftController"], out)


def test_c_host_without_environment_shifts_and_equals_camt_run(host_trace, fmu_dir, tmp_path):
    stage = host_trace["shift_stage"]
    assert {1, 2, 3, 4, 5} <= set(stage.astype(int))
    assert host_trace["engaged_gear"][-1] == 2
    assert len(host_trace["time"]) == round(STOP / H) + 1
    scenario = tmp_path / "jacobi.yaml"
    scenario.write_text(
        "name: upshift_1_2_jacobi\n"
        f"plant: {{fmu: {fmu_dir / 'CamtPlant.fmu'}}}\n"
        f"controller: {{fmu: {fmu_dir / 'ShiftController.fmu'}, parameters: {{t_D: {T_D!r}}}}}\n"
        f"simulation: {{step: {H!r}, stop_time: {STOP!r}, coupling: jacobi}}\n"
        "initial: {gear: 1, vehicle_speed: 10.0}\n"
        f"driver: {{torque_demand: {DEMAND!r}, shifts: [{{at: {SHIFT_AT!r}, gear: 2}}]}}\n"
        f"record: {{interval: {H!r}}}\n"
    )
    camt = Path(sys.executable).with_name("camt")
    proc = subprocess.run(
        [str(camt), "run", str(scenario), "--backend", "fmu", "--out", str(tmp_path / "out"),
         "--quiet", "--no-isolate"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    from camt.orchestration.running.runner import read_trace

    camt_trace = read_trace(tmp_path / "out" / "traces.csv")
    compared = 0
    for name, column in camt_trace.items():
        if name not in host_trace:
            continue
        got = host_trace[name]
        assert got.shape == column.shape, name
        scale = max(1.0, float(np.max(np.abs(column))))
        assert np.max(np.abs(got - column)) <= 1e-12 * scale, name
        compared += 1
    assert compared >= 25 and "vehicle_speed" in camt_trace


def test_c_host_under_valgrind_has_no_invalid_access(host, unzipped, tmp_path):
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        pytest.skip("valgrind is not installed (make setup installs it)")
    # a shorter run into the shift (release, disengage): valgrind is ~50x slower
    args = [*HOST_ARGS[:2], "--stop", "0.25", *HOST_ARGS[4:]]
    trace = _run_host(host, unzipped["CamtPlant"], unzipped["ShiftController"],
                      tmp_path / "trace.csv", args=args,
                      prefix=(valgrind, "--error-exitcode=99", "--errors-for-leak-kinds=none",
                              "--quiet"))  # fmt: skip
    assert "Invalid" not in trace["_stderr"], trace["_stderr"][-3000:]
    assert trace["shift_stage"].max() >= 1


def _source_files(folder: Path) -> list[str]:
    root = ET.parse(folder / "modelDescription.xml").getroot()
    return [f.get("name") for f in root.find("CoSimulation/SourceFiles")]


@pytest.mark.parametrize("model", MODELS)
def test_binary_compiled_from_sources_runs_identically(model, host, host_trace, unzipped,
                                                       tmp_path):  # fmt: skip
    cc = shutil.which(os.environ.get("CC", "cc"))
    fresh = tmp_path / model
    shutil.copytree(unzipped[model], fresh)
    binary = fresh / "binaries" / "linux64" / f"{model}.so"
    binary.unlink()
    sources = fresh / "sources"
    files = _source_files(fresh)
    assert files and all((sources / f).is_file() for f in files)
    # what any C99 compiler on another platform would do: the listed files, sources/ included
    subprocess.run([cc, "-std=c99", "-O2", "-fPIC", "-shared", f"-I{sources}",
                    *(str(sources / f) for f in files), "-o", str(binary), "-lm"],
                   check=True, capture_output=True, text=True)  # fmt: skip
    dirs = dict(unzipped)
    dirs[model] = fresh
    trace = _run_host(host, dirs["CamtPlant"], dirs["ShiftController"], tmp_path / "trace.csv")
    for name, column in host_trace.items():
        if not name.startswith("_"):
            assert np.array_equal(trace[name], column), name


def test_fmpy_builds_a_binary_from_the_source_fmu(unzipped, tmp_path):
    if shutil.which("cmake") is None:
        pytest.skip("cmake is not installed (fmpy's platform build uses it)")
    from fmpy.build import build_platform_binary

    fresh = tmp_path / "CamtPlant"
    shutil.copytree(unzipped["CamtPlant"], fresh)
    binary = fresh / "binaries" / "linux64" / "CamtPlant.so"
    binary.unlink()
    (tmp_path / "build").mkdir()
    build_platform_binary(fresh, build_dir=tmp_path / "build")
    assert binary.is_file()


@pytest.mark.parametrize("model", MODELS)
def test_binary_exports_only_fmi2_and_needs_only_libc_libm(model, unzipped):
    binary = unzipped[model] / "binaries" / "linux64" / f"{model}.so"
    ldd = subprocess.run(["ldd", str(binary)], capture_output=True, text=True, check=True)
    libraries = [line.split()[0] for line in ldd.stdout.splitlines() if line.strip()]
    allowed = ("linux-vdso.so", "libc.so", "libm.so", "/lib64/ld-linux", "ld-linux")
    assert libraries and all(lib.startswith(allowed) for lib in libraries), ldd.stdout
    nm = subprocess.run(["nm", "-D", "--defined-only", str(binary)], capture_output=True,
                        text=True, check=True)  # fmt: skip
    symbols = [line.split()[-1] for line in nm.stdout.splitlines() if line.strip()]
    assert "fmi2DoStep" in symbols and "fmi2SerializeFMUstate" in symbols
    assert all(s.startswith("fmi2") for s in symbols), [s for s in symbols if s[:4] != "fmi2"]


@pytest.mark.parametrize("model", MODELS)
def test_model_description_is_native_and_lists_its_sources(model, fmu_dir, unzipped):
    root = ET.parse(unzipped[model] / "modelDescription.xml").getroot()
    cs = root.find("CoSimulation")
    assert cs.get("needsExecutionTool") == "false"
    assert cs.get("canGetAndSetFMUstate") == cs.get("canSerializeFMUstate") == "true"
    variable = "false" if model == "ShiftController" else "true"
    assert cs.get("canHandleVariableCommunicationStepSize") == variable
    assert {
        "fmi2_functions.c",
        "fmu_instance.c",
        "fmu_instance.h",
        "model.h",
        "buildDescription.xml",
    } <= {p.name for p in (unzipped[model] / "sources").iterdir()}
    from fmpy.model_description import read_build_description

    (config,) = read_build_description(str(fmu_dir / f"{model}.fmu"))
    assert config.modelIdentifier == model
    assert sorted(config.sourceFileSets[0].sourceFiles) == sorted(_source_files(unzipped[model]))


@pytest.mark.parametrize("model", MODELS)
def test_fmu_manipulation_toolbox_finds_it_compliant(model, fmu_dir, tmp_path):
    """A second, independent checker: `fmutool -check` (fmu-manipulation-toolbox)."""
    fmutool = Path(sys.executable).with_name("fmutool")
    assert fmutool.exists(), "fmu-manipulation-toolbox is a dev dependency (make setup)"
    proc = subprocess.run([str(fmutool), "-input", str(fmu_dir / f"{model}.fmu"), "-check"],
                          capture_output=True, text=True, cwd=tmp_path, timeout=120)  # fmt: skip
    text = proc.stdout + proc.stderr
    assert proc.returncode == 0, text
    assert "seems to be compliant with FMI-2.0" in text, text
    assert "No semantic error against the FMI-2 standard" in text, text
    assert "ERROR" not in text and "WARNING" not in text, text


@pytest.mark.parametrize("logging_on", [True, False])
def test_a_rejected_step_is_logged_only_with_logging_on(logging_on, fmu_dir, tmp_path):
    """FMI 2.0.4 §2.1.3: Discard's message goes to the logger only with loggingOn = true;
    Error's always."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

    fmu = fmu_dir / "CamtPlant.fmu"
    md = read_model_description(str(fmu))
    unzipped = extract(str(fmu), unzipdir=str(tmp_path))
    identifier = md.coSimulation.modelIdentifier
    slave = FMU2Slave(
        guid=md.guid, unzipDirectory=unzipped, modelIdentifier=identifier, instanceName="p"
    )
    statuses = []
    logger = fmi2CallbackLoggerTYPE(lambda env, name, status, cat, msg: statuses.append(status))
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = logger
    slave.instantiate(callbacks=callbacks, loggingOn=logging_on)
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    do_step = slave._functions["fmi2DoStep"]  # the C entry point: no status check
    assert do_step(slave.component, 0.0, -1.0, 1) == 2  # h < 0: fmi2Discard
    assert statuses == ([2] if logging_on else [])
    assert do_step(slave.component, 0.0, 1e-4, 1) == 0  # the instance is still usable
    assert slave._functions["fmi2EnterInitializationMode"](slave.component) == 3  # illegal
    assert statuses[-1] == 3  # Error is reported whatever loggingOn says
    slave.freeInstance()
