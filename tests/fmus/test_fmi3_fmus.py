"""The FMI 3.0 FMUs (issue 17 item 1): CamtPlant-fmi3.fmu and ShiftController-fmi3.fmu built
by `python -m camt.fmus.build_fmi3` from the same cores and port declarations as the FMI 2 FMUs.

fmpy validates them; their binaries export only fmi3* (every function of fmi3Functions.h,
which fmpy loads) and need nothing beyond libc/libm; the modelDescription carries the FMI 2
FMU's variables (names, value references, units) as FMI 3 types; the declared initial
dependencies hold; an FMU state survives get/serialize/deserialize/set; an illegal call is
fmi3Error with a message naming the function, a step the core rejects is fmi3Discard; and a
1→2 upshift (scenarios/upshift_1_2.yaml, Jacobi) co-simulated by a small fmpy loop over the
FMI 3 FMUs, and over one FMI 3 and one FMI 2 FMU either way, gives the FMI 2 pair's traces."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from ctypes import byref, c_bool, c_double, c_float, c_int32, c_uint
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
MODELS = ("CamtPlant", "ShiftController")
#: scenarios/upshift_1_2.yaml with Jacobi coupling: 200 N·m, request gear 2 at 0.1 s, t_D 0.2
H, STOP, DEMAND, SHIFT_AT, T_D = 1.0e-4, 1.5, 200.0, 0.1, 0.2
PARAMETERS = {
    "CamtPlant": {"initial_gear": 1, "initial_vehicle_speed": 10.0,
                  "initial_motor_torque": DEMAND},
    "ShiftController": {"t_release": T_D, "t_speed": T_D, "t_reinstate": T_D},
}  # fmt: skip
OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3


@pytest.fixture(scope="session")
def fmi3_dir(tmp_path_factory, request) -> Path:
    """Both FMI 3 FMUs, built in a child process (as the FMI 2 ones are) while the FMI 2
    FMUs the comparisons need are built."""
    out = tmp_path_factory.mktemp("fmi3")
    proc = subprocess.Popen([sys.executable, "-m", "camt.fmus.build_fmi3", "--out", str(out)],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)  # fmt: skip
    request.getfixturevalue("fmu_dir")
    text, _ = proc.communicate(timeout=600)
    assert proc.returncode == 0, text
    for model in MODELS:
        assert f"{model}-fmi3.fmu: fmpy validate: valid" in text, text
    return out


def _fmu(folder: Path, model: str, version: int) -> Path:
    return folder / (f"{model}-fmi3.fmu" if version == 3 else f"{model}.fmu")


@pytest.fixture(scope="session")
def unzipped3(fmi3_dir, tmp_path_factory) -> dict[str, Path]:
    out = {}
    for model in MODELS:
        folder = tmp_path_factory.mktemp(f"{model}3")
        with zipfile.ZipFile(_fmu(fmi3_dir, model, 3)) as z:
            z.extractall(folder)
        out[model] = folder
    return out


def _binary(unzipped: Path, model: str) -> Path:
    (binary,) = (unzipped / "binaries").glob(f"*-linux/{model}.so")
    return binary


# ---------------------------------------------------------------------- the archives


@pytest.mark.parametrize("model", MODELS)
def test_fmpy_validate_finds_no_problem(model, fmi3_dir):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(_fmu(fmi3_dir, model, 3))) == []


@pytest.mark.parametrize("model", MODELS)
def test_fmu_manipulation_toolbox_finds_it_compliant(model, fmi3_dir, tmp_path):
    """A second, independent checker: `fmutool -check` (fmu-manipulation-toolbox)."""
    fmutool = Path(sys.executable).with_name("fmutool")
    assert fmutool.exists(), "fmu-manipulation-toolbox is a dev dependency (make setup)"
    proc = subprocess.run([str(fmutool), "-input", str(_fmu(fmi3_dir, model, 3)), "-check"],
                          capture_output=True, text=True, cwd=tmp_path, timeout=120)  # fmt: skip
    text = proc.stdout + proc.stderr
    assert proc.returncode == 0, text
    assert "seems to be compliant with FMI-3.0" in text, text
    assert "No semantic error against the FMI-3 standard" in text, text
    assert "ERROR" not in text and "WARNING" not in text, text


@pytest.mark.parametrize("model", MODELS)
def test_binary_exports_every_fmi3_function_only_and_needs_only_libc_libm(model, unzipped3):
    binary = _binary(unzipped3[model], model)
    assert binary.parent.name == "x86_64-linux" or binary.parent.name.endswith("-linux")
    ldd = subprocess.run(["ldd", str(binary)], capture_output=True, text=True, check=True)
    libraries = [line.split()[0] for line in ldd.stdout.splitlines() if line.strip()]
    allowed = ("linux-vdso.so", "libc.so", "libm.so", "/lib64/ld-linux", "ld-linux")
    assert libraries and all(lib.startswith(allowed) for lib in libraries), ldd.stdout
    nm = subprocess.run(["nm", "-D", "--defined-only", str(binary)], capture_output=True,
                        text=True, check=True)  # fmt: skip
    symbols = {line.split()[-1] for line in nm.stdout.splitlines() if line.strip()}
    header = (unzipped3[model] / "sources" / "fmi3Functions.h").read_text()
    declared = set(re.findall(r"FMI3_Export\s+\w+TYPE\s+(fmi3\w+);", header))
    assert {"fmi3DoStep", "fmi3InstantiateModelExchange"} <= declared  # the whole API
    assert symbols == declared, (sorted(declared - symbols), sorted(symbols - declared))
    from fmpy.fmi3 import FMU3Slave  # binds every fmi3* function when it loads a binary

    assert {n for n in dir(FMU3Slave) if n.startswith("fmi3")} <= symbols


def _description(folder: Path) -> ET.Element:
    return ET.parse(folder / "modelDescription.xml").getroot()


@pytest.mark.parametrize("model", MODELS)
def test_model_description_has_the_fmi2_variables_as_fmi3_types(model, fmu_dir, unzipped3):
    root = _description(unzipped3[model])
    assert root.get("fmiVersion") == "3.0"
    cs = root.find("CoSimulation")
    assert cs.get("modelIdentifier") == model and cs.get("needsExecutionTool") == "false"
    assert cs.get("canGetAndSetFMUState") == cs.get("canSerializeFMUState") == "true"
    # the plant may end a step at a located event and has an event mode (issue 17, item 3)
    early = "true" if model == "CamtPlant" else "false"
    assert cs.get("hasEventMode") == cs.get("mightReturnEarlyFromDoStep") == early
    variable = "false" if model == "ShiftController" else "true"
    assert cs.get("canHandleVariableCommunicationStepSize") == variable
    with zipfile.ZipFile(_fmu(fmu_dir, model, 2)) as z:
        fmi2 = ET.fromstring(z.read("modelDescription.xml"))
    assert root.get("instantiationToken") != fmi2.get("guid")
    fmi3_type = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}
    variables = {v.get("name"): v for v in root.find("ModelVariables")}
    time = variables.pop("time")
    assert time.tag == "Float64" and time.get("causality") == "independent"
    svs = list(fmi2.find("ModelVariables"))
    assert int(time.get("valueReference")) == len(svs)
    assert sorted(variables) == sorted(sv.get("name") for sv in svs)
    for sv in svs:
        v, typed = variables[sv.get("name")], sv[0]
        assert v.tag == fmi3_type[typed.tag], sv.get("name")
        for key in ("valueReference", "causality", "variability"):
            assert v.get(key) == sv.get(key), (sv.get("name"), key)
        for key in ("unit", "min", "max", "start"):
            assert v.get(key) == typed.get(key), (sv.get("name"), key)
    outputs = [v for v in root.find("ModelVariables") if v.get("causality") == "output"]
    structure = root.find("ModelStructure")
    assert [u.get("valueReference") for u in structure.findall("Output")] == [
        v.get("valueReference") for v in outputs
    ]
    assert all(u.get("dependencies") == "" for u in structure.findall("Output"))
    from fmpy.model_description import read_build_description

    (config,) = read_build_description(str(unzipped3[model]))
    assert config.modelIdentifier == model
    sources = unzipped3[model] / "sources"
    c_files = sorted(p.name for p in sources.glob("*.c"))
    assert "fmi3_functions.c" in c_files and "fmi2_functions.c" not in c_files
    assert "fmu_instance.c" in c_files and (sources / "fmu_instance.h").is_file()
    assert sorted(config.sourceFileSets[0].sourceFiles) == c_files


# ---------------------------------------------------------------------- a slave over ctypes


class Slave:
    """One FMU (FMI 2 or 3) through fmpy's raw function pointers: the batched sets, gets and
    steps of a co-simulation loop, each status checked."""

    def __init__(self, fmu: Path, name: str, tmp: Path, log=None):
        from fmpy import extract, read_model_description

        self.md = read_model_description(str(fmu))
        self.version = 3 if self.md.fmiVersion.startswith("3") else 2
        self.name = name
        self.messages: list[tuple[int, str]] = []
        folder = extract(str(fmu), unzipdir=str(tmp / f"{name}{self.version}"))
        identifier = self.md.coSimulation.modelIdentifier
        if self.version == 3:
            from fmpy.fmi3 import FMU3Slave

            self.fmu = FMU3Slave(guid=self.md.guid, unzipDirectory=folder,
                                 modelIdentifier=identifier, instanceName=name)  # fmt: skip
            self.fmu.instantiate(logMessage=log or self._log)
        else:
            from fmpy.fmi2 import FMU2Slave

            self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=folder,
                                 modelIdentifier=identifier, instanceName=name)  # fmt: skip
            self.fmu.instantiate()
        self.f = self.fmu._functions  # the C entry points: statuses checked here
        self.c = self.fmu.component
        self.vars = {v.name: v for v in self.md.modelVariables}
        real = ("Real", "Float64")
        self.inputs = [v for v in self.md.modelVariables if v.causality == "input"]
        self.outputs = [v for v in self.md.modelVariables if v.causality == "output"]
        self.in_real = [v for v in self.inputs if v.type in real]
        self.in_int = [v for v in self.inputs if v.type not in real]
        self.out_real = [v for v in self.outputs if v.type in real]
        self.out_int = [v for v in self.outputs if v.type not in real]
        assert not [v for v in self.inputs + self.outputs if v.type == "Boolean"]
        self.buffers = {}
        for key, group, ctype in (("in_real", self.in_real, c_double),
                                  ("in_int", self.in_int, c_int32),
                                  ("out_real", self.out_real, c_double),
                                  ("out_int", self.out_int, c_int32)):  # fmt: skip
            vr = (c_uint * len(group))(*(v.valueReference for v in group))
            self.buffers[key] = (vr, (ctype * len(group))(), len(group))
        suffix = ("Float64", "Int32") if self.version == 3 else ("Real", "Integer")
        prefix = f"fmi{self.version}"
        self.set_real, self.set_int = (self.f[f"{prefix}Set{s}"] for s in suffix)
        self.get_real, self.get_int = (self.f[f"{prefix}Get{s}"] for s in suffix)
        self.do_step_fn = self.f[f"{prefix}DoStep"]
        self.flags = (c_bool(), c_bool(), c_bool(), c_double())

    def _log(self, env, status, category, message):
        self.messages.append((status, message.decode()))

    def check(self, status: int, call: str) -> int:
        assert status in (OK, WARNING), f"{self.name}: {call} returned {status}"
        return status

    def _call(self, fn, key: str):
        vr, values, n = self.buffers[key]
        args = (self.c, vr, n, values, n) if self.version == 3 else (self.c, vr, n, values)
        return self.check(fn(*args), fn.__name__)

    def enter_initialization(self, start: float, stop: float) -> None:
        if self.version == 3:
            self.fmu.enterInitializationMode(startTime=start, stopTime=stop)
        else:
            self.fmu.setupExperiment(startTime=start, stopTime=stop)
            self.fmu.enterInitializationMode()

    def set_parameters(self, values: dict) -> None:
        for name, value in values.items():
            v = self.vars[name]
            if v.type in ("Real", "Float64"):
                (self.fmu.setReal if self.version == 2 else self.fmu.setFloat64)(
                    [v.valueReference], [float(value)]
                )
            else:
                (self.fmu.setInteger if self.version == 2 else self.fmu.setInt32)(
                    [v.valueReference], [int(value)]
                )

    def set_inputs(self, values: dict[str, float]) -> None:
        for key, group in (("in_real", self.in_real), ("in_int", self.in_int)):
            buffer = self.buffers[key][1]
            for k, v in enumerate(group):
                buffer[k] = values[v.name] if key == "in_real" else int(values[v.name])
        self._call(self.set_real, "in_real")
        self._call(self.set_int, "in_int")

    def read_outputs(self) -> dict[str, float]:
        self._call(self.get_real, "out_real")
        self._call(self.get_int, "out_int")
        out = {}
        for key, group in (("out_real", self.out_real), ("out_int", self.out_int)):
            buffer = self.buffers[key][1]
            for k, v in enumerate(group):
                out[v.name] = float(buffer[k])
        return out

    def do_step(self, t: float, h: float) -> int:
        if self.version == 3:
            status = self.do_step_fn(self.c, t, h, True, *(byref(x) for x in self.flags))
            assert not any(x.value for x in self.flags[:3])  # no event, stop or early return
        else:
            status = self.do_step_fn(self.c, t, h, True)
        return self.check(status, "doStep")

    def free(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


def _gear_request(t: float) -> int:  # orchestration/scenario/driver.py: a timed request
    return 2 if t + 1e-12 >= SHIFT_AT else 0


def _driver(t: float) -> dict[str, float]:
    return {"torque_demand": DEMAND, "gear_request": _gear_request(t), "road_grade": 0.0}


def cosimulate(plant_fmu: Path, controller_fmu: Path, tmp: Path, stop: float = STOP) -> dict:
    """The 1→2 upshift, Jacobi (both FMUs get the other's outputs of the last point, then
    both step), as tests/fmus/native_host.c and orchestration/cosim/master.py "jacobi" do."""
    plant = Slave(plant_fmu, "plant", tmp)
    controller = Slave(controller_fmu, "controller", tmp)
    n = round(stop / H)
    try:
        for slave in (plant, controller):
            slave.enter_initialization(0.0, stop)
            slave.set_parameters(PARAMETERS[slave.md.coSimulation.modelIdentifier])
        plant.check(plant.f[f"fmi{plant.version}ExitInitializationMode"](plant.c), "exit")
        y_plant = plant.read_outputs()
        controller.set_inputs({**y_plant, **_driver(0.0)})  # the plant's initial outputs
        controller.check(controller.f[f"fmi{controller.version}ExitInitializationMode"](
            controller.c), "exit")  # fmt: skip
        y_controller = controller.read_outputs()
        names = [v.name for v in plant.outputs] + [v.name for v in controller.outputs]
        rows = np.empty((n + 1, len(names)))
        rows[0] = [y_plant[k] for k in names[: len(plant.outputs)]] + [
            y_controller[k] for k in names[len(plant.outputs) :]
        ]
        for k in range(n):
            t = k * H
            driver = _driver(t)
            plant.set_inputs({**y_controller, **driver})
            controller.set_inputs({**y_plant, **driver})
            plant.do_step(t, H)
            controller.do_step(t, H)
            y_plant, y_controller = plant.read_outputs(), controller.read_outputs()
            rows[k + 1] = [y_plant[k] for k in names[: len(plant.outputs)]] + [
                y_controller[k] for k in names[len(plant.outputs) :]
            ]
        return {name: rows[:, j] for j, name in enumerate(names)}
    finally:
        plant.free()
        controller.free()


@pytest.fixture(scope="session")
def fmi2_trace(fmu_dir, tmp_path_factory) -> dict:
    tmp = tmp_path_factory.mktemp("fmi2_trace")
    return cosimulate(_fmu(fmu_dir, "CamtPlant", 2), _fmu(fmu_dir, "ShiftController", 2), tmp)


@pytest.mark.parametrize("versions", [(3, 3), (3, 2), (2, 3)],
                         ids=["fmi3+fmi3", "fmi3 plant+fmi2 controller",
                              "fmi2 plant+fmi3 controller"])  # fmt: skip
def test_upshift_with_fmi3_fmus_gives_the_fmi2_traces(versions, fmi2_trace, fmi3_dir, fmu_dir,
                                                      tmp_path):  # fmt: skip
    folders = {2: fmu_dir, 3: fmi3_dir}
    trace = cosimulate(_fmu(folders[versions[0]], "CamtPlant", versions[0]),
                       _fmu(folders[versions[1]], "ShiftController", versions[1]),
                       tmp_path)  # fmt: skip
    # the run is a whole shift, not a trivial agreement
    stage = fmi2_trace["shift_stage"]
    assert {1, 2, 3, 4, 5} <= set(stage.astype(int)) and stage[-1] == 0
    assert fmi2_trace["engaged_gear"][0] == 1 and fmi2_trace["engaged_gear"][-1] == 2
    assert sorted(trace) == sorted(fmi2_trace) and len(trace) >= 25
    for name, column in fmi2_trace.items():
        scale = max(1.0, float(np.max(np.abs(column))))
        assert trace[name].shape == column.shape, name
        assert np.max(np.abs(trace[name] - column)) <= 1e-12 * scale, name


# ---------------------------------------------------------------------- a C host

#: the same run for tests/fmus/native_host_fmi3.c (the parameters as --set role.name=value)
HOST_ARGS = ["--step", repr(H), "--stop", repr(STOP), "--torque-demand", repr(DEMAND),
             "--shift", f"{SHIFT_AT!r}:2"]  # fmt: skip
for _role, _model in (("plant", "CamtPlant"), ("controller", "ShiftController")):
    for _name, _value in PARAMETERS[_model].items():
        HOST_ARGS += ["--set", f"{_role}.{_name}={_value!r}"]


def _cc() -> str:
    cc = shutil.which(os.environ.get("CC", "cc"))
    if cc is None:
        pytest.skip("no C compiler")
    return cc


@pytest.fixture(scope="session")
def host3(unzipped3, tmp_path_factory) -> Path:
    exe = tmp_path_factory.mktemp("host3") / "native_host_fmi3"
    sources = unzipped3["CamtPlant"] / "sources"  # the FMI 3 headers the FMU was compiled with
    flags = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-D_POSIX_C_SOURCE=200809L"]
    source = Path(__file__).with_name("native_host_fmi3.c")
    subprocess.run([_cc(), *flags, f"-I{sources}", str(source), "-o", str(exe), "-ldl"],
                   check=True, capture_output=True, text=True)  # fmt: skip
    return exe


def _run_host3(host3, unzipped3, out: Path, args, prefix=()) -> tuple[dict, str]:
    platform = _binary(unzipped3["CamtPlant"], "CamtPlant").parent.name
    proc = subprocess.run([*prefix, str(host3), str(unzipped3["CamtPlant"]),
                           str(unzipped3["ShiftController"]), str(out), "--platform", platform,
                           *args], env={}, capture_output=True, text=True, timeout=600)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = np.loadtxt(out, delimiter=",", skiprows=1)
    names = out.read_text().split("\n", 1)[0].split(",")
    return {n: rows[:, k] for k, n in enumerate(names)}, proc.stderr


def test_c_host_with_a_serialized_state_round_trip_mid_shift_gives_the_fmi2_traces(
    host3, unzipped3, fmi2_trace, tmp_path
):
    """No Python: a C host runs the FMI 3 pair under `env -i`; 50 ms into the shift both FMU
    states go through get, serialize, free, deserialize and set, and the run goes on."""
    k_state = round((SHIFT_AT + 0.05) / H)
    trace, _ = _run_host3(host3, unzipped3, tmp_path / "trace.csv",
                          [*HOST_ARGS, "--state-at", str(k_state)])  # fmt: skip
    assert len(trace["time"]) == round(STOP / H) + 1
    assert sorted(set(trace) - {"time"}) == sorted(fmi2_trace)
    for name, column in fmi2_trace.items():
        scale = max(1.0, float(np.max(np.abs(column))))
        assert np.max(np.abs(trace[name] - column)) <= 1e-12 * scale, name


def test_c_host_under_valgrind_has_no_invalid_access(host3, unzipped3, tmp_path):
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        pytest.skip("valgrind is not installed (make setup installs it)")
    # into the torque release, with a state round trip in it: valgrind is ~50x slower
    args = [*HOST_ARGS[:2], "--stop", "0.105", *HOST_ARGS[4:], "--state-at", "1020"]
    trace, stderr = _run_host3(host3, unzipped3, tmp_path / "trace.csv", args,
                               prefix=(valgrind, "--error-exitcode=99",
                                       "--errors-for-leak-kinds=none", "--quiet"))  # fmt: skip
    assert "Invalid" not in stderr, stderr[-3000:]
    assert trace["shift_stage"].max() >= 1


def test_binary_compiled_from_the_build_description_runs_identically(host3, unzipped3,
                                                                      tmp_path):  # fmt: skip
    """sources/ and its buildDescription.xml are enough for another platform: the listed C
    files and libraries, compiled by a plain C99 compiler (no project flags), give a plant
    binary whose run in the C host is the shipped binary's, bit for bit.

    (fmpy's build_platform_binary compiles the same files but its CMakeLists ignores the
    build description's <Library name="m"/>: its binary does not name libm and loads only in
    a host that already has libm, docs/FMI3.md; the cmake build is also ~20 s, so this test
    does what the build description says directly.)"""
    fresh = dict(unzipped3)
    fresh["CamtPlant"] = tmp_path / "CamtPlant"
    shutil.copytree(unzipped3["CamtPlant"], fresh["CamtPlant"])
    binary = _binary(fresh["CamtPlant"], "CamtPlant")
    binary.unlink()
    sources = fresh["CamtPlant"] / "sources"
    description = ET.parse(sources / "buildDescription.xml").getroot()
    (config,) = description.findall("BuildConfiguration")
    assert config.get("modelIdentifier") == "CamtPlant"
    files = [f.get("name") for f in config.iter("SourceFile")]
    libraries = [f"-l{lib.get('name')}" for lib in config.iter("Library")]
    assert files and libraries == ["-lm"]
    subprocess.run([_cc(), "-std=c99", "-O2", "-fPIC", "-shared", f"-I{sources}",
                    *(str(sources / f) for f in files), "-o", str(binary), *libraries],
                   check=True, capture_output=True, text=True)  # fmt: skip
    args = [*HOST_ARGS[:2], "--stop", "0.5", *HOST_ARGS[4:]]  # into the speed sync
    shipped, _ = _run_host3(host3, unzipped3, tmp_path / "shipped.csv", args)
    rebuilt, _ = _run_host3(host3, fresh, tmp_path / "rebuilt.csv", args)
    assert shipped["shift_stage"].max() >= 2
    for name, column in shipped.items():
        assert np.array_equal(rebuilt[name], column), name


# ---------------------------------------------------------------------- FMU state


def test_fmu_state_round_trip_through_serialization(fmi3_dir, tmp_path):
    """get → serialize → (steps) → deserialize → set, in the instance and in a fresh one:
    the steps after it repeat bit for bit, into the shift (the controller's stage machine)."""
    plant = Slave(_fmu(fmi3_dir, "CamtPlant", 3), "plant", tmp_path)
    controller = Slave(_fmu(fmi3_dir, "ShiftController", 3), "controller", tmp_path)
    other = Slave(_fmu(fmi3_dir, "ShiftController", 3), "controller2", tmp_path / "b")
    slaves = (plant, controller)
    try:
        for slave in (*slaves, other):
            slave.enter_initialization(0.0, STOP)
            slave.set_parameters(PARAMETERS[slave.md.coSimulation.modelIdentifier])
        plant.fmu.exitInitializationMode()
        y_p = plant.read_outputs()
        controller.set_inputs({**y_p, **_driver(0.0)})
        controller.fmu.exitInitializationMode()
        y_c = controller.read_outputs()

        def run(k0, k1, slaves=slaves):
            nonlocal y_p, y_c
            rows = []
            for k in range(k0, k1):
                t = k * H
                slaves[0].set_inputs({**y_c, **_driver(t)})
                slaves[1].set_inputs({**y_p, **_driver(t)})
                for s in slaves:
                    s.do_step(t, H)
                y_p, y_c = slaves[0].read_outputs(), slaves[1].read_outputs()
                rows.append((*y_p.values(), *y_c.values()))
            return np.array(rows)

        k_save = round((SHIFT_AT + 0.05) / H)  # inside the torque release
        run(0, k_save)
        states = [s.fmu.getFMUState() for s in slaves]
        blobs = [s.fmu.serializeFMUState(st) for s, st in zip(slaves, states, strict=True)]
        assert all(len(b) > 1000 for b in blobs)
        saved = (dict(y_p), dict(y_c))
        first = run(k_save, k_save + 3000)
        for s, st in zip(slaves, states, strict=True):
            s.fmu.freeFMUState(st)
        for s, blob in zip(slaves, blobs, strict=True):
            state = s.fmu.deserializeFMUState(blob)
            s.fmu.setFMUState(state)
            s.fmu.freeFMUState(state)
        y_p, y_c = saved
        again = run(k_save, k_save + 3000)
        assert np.array_equal(first, again)
        names = [*saved[0], *saved[1]]
        stages = first[:, names.index("shift_stage")]
        assert len(set(stages)) >= 2  # the saved part of the run crosses a stage change
        # the controller's state in another instance of it (which never ran) continues alike
        state = other.fmu.deserializeFMUState(blobs[1])
        other.fmu.setFMUState(state)
        other.fmu.freeFMUState(state)
        plant_state = plant.fmu.deserializeFMUState(blobs[0])
        plant.fmu.setFMUState(plant_state)
        plant.fmu.freeFMUState(plant_state)
        y_p, y_c = saved
        assert np.array_equal(run(k_save, k_save + 3000, (plant, other)), first)
    finally:
        for s in (*slaves, other):
            s.fmu.freeInstance()


def test_a_foreign_fmu_state_is_refused_naming_the_function(fmi3_dir, fmu_dir, tmp_path):
    """An FMI 2 state of the same model, and an FMI 3 state of the other model, are not this
    FMU's: fmi3DeserializeFMUState is an Error that says which it is."""
    from ctypes import POINTER, c_size_t, c_uint8, c_void_p, cast, create_string_buffer

    log: list[str] = []
    plant = Slave(_fmu(fmi3_dir, "CamtPlant", 3), "plant", tmp_path,
                  log=lambda env, status, cat, msg: log.append(msg.decode()))  # fmt: skip
    plant2 = Slave(_fmu(fmu_dir, "CamtPlant", 2), "plant2", tmp_path)
    controller = Slave(_fmu(fmi3_dir, "ShiftController", 3), "controller", tmp_path)
    try:
        for slave in (plant, plant2, controller):
            slave.enter_initialization(0.0, STOP)
            slave.fmu.exitInitializationMode()
        state = plant2.fmu.getFMUstate()
        fmi2_blob = plant2.fmu.serializeFMUstate(state)
        state = controller.fmu.getFMUState()
        other_blob = controller.fmu.serializeFMUState(state)
        deserialize = plant.f["fmi3DeserializeFMUState"]
        for blob, why in ((fmi2_blob, "not an FMU state of this project's FMI 3 FMUs"),
                          (other_blob, "the FMU state belongs to another FMU (its "
                                       "instantiation token differs)")):  # fmt: skip
            buffer = create_string_buffer(blob, len(blob))
            out = c_void_p()
            status = deserialize(plant.c, cast(buffer, POINTER(c_uint8)), c_size_t(len(blob)),
                                 byref(out))  # fmt: skip
            assert status == ERROR and out.value is None
            assert log[-1] == f"fmi3DeserializeFMUState refused in state stepMode: {why}"
            plant.fmu.reset()
            plant.enter_initialization(0.0, STOP)
            plant.fmu.exitInitializationMode()
    finally:
        for slave in (plant, plant2, controller):
            slave.fmu.freeInstance()


# ---------------------------------------------------------------------- statuses


def _raw_slave(fmu: Path, tmp: Path, name="p"):
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Slave

    md = read_model_description(str(fmu))
    folder = extract(str(fmu), unzipdir=str(tmp / name))
    identifier = md.coSimulation.modelIdentifier
    slave = FMU3Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=identifier,
                      instanceName=name)  # fmt: skip
    return md, slave


def test_illegal_calls_are_errors_naming_the_function_and_reset_recovers(fmi3_dir, tmp_path):
    md, slave = _raw_slave(_fmu(fmi3_dir, "CamtPlant", 3), tmp_path)
    log: list[tuple[int, str, str]] = []
    slave.instantiate(loggingOn=False,
                      logMessage=lambda env, status, cat, msg: log.append(
                          (status, cat.decode(), msg.decode())))  # fmt: skip
    f, c = slave._functions, slave.component
    vr = {v.name: v.valueReference for v in md.modelVariables}
    flags = (c_bool(), c_bool(), c_bool(), c_double())

    def do_step(t, h):
        return f["fmi3DoStep"](c, t, h, True, *(byref(x) for x in flags))

    # in instantiated the start values can be read (FMI 3.0 "State: Instantiated"), outputs not
    start = {v.name: v.start for v in md.modelVariables}
    value = (c_double * 1)()
    speed = (c_uint * 1)(vr["initial_vehicle_speed"])
    assert f["fmi3GetFloat64"](c, speed, 1, value, 1) == OK
    assert value[0] == float(start["initial_vehicle_speed"])
    assert log == []
    out = (c_uint * 1)(vr["motor_speed"])
    assert f["fmi3GetFloat64"](c, out, 1, value, 1) == ERROR
    assert log[-1][2] == ("fmi3GetFloat64 refused in state instantiated: variable "
                          f"'motor_speed' (vr {vr['motor_speed']}) has no value before "
                          "fmi3EnterInitializationMode (outputs are calculated, time starts "
                          "there)")  # fmt: skip
    assert f["fmi3Reset"](c) == OK
    # a step before initialization: Error, logged although logging is off, terminated
    assert do_step(0.0, H) == ERROR
    assert log[-1][:2] == (ERROR, "logStatusError")
    assert log[-1][2].startswith("fmi3DoStep refused in state instantiated: allowed only in "
                                 "state stepMode")  # fmt: skip
    assert f["fmi3EnterInitializationMode"](c, False, 0.0, 0.0, True, STOP) == ERROR
    assert "refused in state terminated" in log[-1][2]
    assert f["fmi3Reset"](c) == OK
    assert f["fmi3EnterInitializationMode"](c, False, 0.0, 0.0, True, STOP) == OK
    assert f["fmi3ExitInitializationMode"](c) == OK
    # an output cannot be set; an Int32 variable cannot be read as a Float64
    values = (c_double * 1)(1.0)
    assert f["fmi3SetFloat64"](c, out, 1, values, 1) == ERROR
    assert log[-1][2] == ("fmi3SetFloat64 refused in state stepMode: variable 'motor_speed' "
                          f"(vr {vr['motor_speed']}) is an output: outputs are computed by "
                          "the FMU")  # fmt: skip
    # and a doStep after an error says why the instance stopped
    assert do_step(0.0, H) == ERROR
    assert "the instance failed earlier (fmi3SetFloat64 refused" in log[-1][2]
    assert f["fmi3Reset"](c) == OK
    assert f["fmi3EnterInitializationMode"](c, False, 0.0, 0.0, True, STOP) == OK
    gear = (c_uint * 1)(vr["engaged_gear"])
    assert f["fmi3GetFloat64"](c, gear, 1, values, 1) == ERROR
    assert "variable 'engaged_gear'" in log[-1][2] and "is an Int32, not a Float64" in log[-1][2]
    assert f["fmi3Reset"](c) == OK
    assert f["fmi3EnterInitializationMode"](c, False, 0.0, 0.0, True, STOP) == OK
    assert f["fmi3ExitInitializationMode"](c) == OK
    # illegal step arguments are Errors in FMI 3 (h <= 0, past the stop time)
    assert do_step(0.0, -1.0) == ERROR
    assert log[-1][2].startswith("fmi3DoStep refused in state stepMode: communicationStepSize")
    assert f["fmi3Reset"](c) == OK
    assert f["fmi3EnterInitializationMode"](c, False, 0.0, 0.0, True, STOP) == OK
    assert f["fmi3ExitInitializationMode"](c) == OK
    assert do_step(0.0, 2 * STOP) == ERROR and "goes past the stop time" in log[-1][2]
    # functions of interfaces the FMU does not have are refused by name too
    assert f["fmi3Reset"](c) == OK
    assert f["fmi3EnterEventMode"](c) == ERROR
    assert log[-1][2] == ("fmi3EnterEventMode refused in state instantiated: the instance was "
                          "made with eventModeUsed = false")  # fmt: skip
    # more illegal calls in stepMode, each refused with its reason (then reset)
    time_vr = len([v for v in md.modelVariables if v.name != "time"])
    assert vr["time"] == time_vr
    one = c_uint * 1
    cases = [
        (lambda: f["fmi3SetFloat64"](c, one(vr["motor_voltage"]), 1, (c_double * 2)(), 2),
         "fmi3SetFloat64 refused in state stepMode: nValues = 2 differs from "
         "nValueReferences = 1 (every variable of this FMU is a scalar)"),
        (lambda: f["fmi3SetFloat64"](c, one(vr["initial_vehicle_speed"]), 1, values, 1),
         f"fmi3SetFloat64 refused in state stepMode: variable 'initial_vehicle_speed' (vr "
         f"{vr['initial_vehicle_speed']}) is a fixed parameter and can only be set in "
         "instantiated or initializationMode, before fmi3ExitInitializationMode"),
        (lambda: f["fmi3SetFloat64"](c, one(time_vr), 1, values, 1),
         f"fmi3SetFloat64 refused in state stepMode: variable 'time' (vr {time_vr}) is the "
         "independent variable: only fmi3DoStep advances it"),
        (lambda: f["fmi3GetFloat64"](c, one(100000), 1, values, 1),
         "fmi3GetFloat64 refused in state stepMode: value reference 100000 is not a variable "
         "of this FMU"),
        (lambda: f["fmi3GetFloat32"](c, one(vr["motor_speed"]), 1, (c_float * 1)(), 1),
         f"fmi3GetFloat32 refused in state stepMode: variable 'motor_speed' (vr "
         f"{vr['motor_speed']}) is a Float64, not a Float32 (no variable of this FMU is of "
         "that type)"),
        (lambda: do_step(1.0, H),
         "fmi3DoStep refused in state stepMode: currentCommunicationPoint t = 1.0 s does not "
         "continue from the last communication point, t = 0.0 s"),
    ]  # fmt: skip
    for call, message in cases:
        assert f["fmi3Reset"](c) == OK
        assert f["fmi3EnterInitializationMode"](c, False, 0.0, 0.0, True, STOP) == OK
        assert f["fmi3ExitInitializationMode"](c) == OK
        assert call() == ERROR
        assert log[-1][2] == message
    assert all(status == ERROR for status, _, _ in log)  # logging off: only the errors
    slave.freeInstance()


def test_the_controller_has_no_event_mode(fmi3_dir, tmp_path):
    _, slave = _raw_slave(_fmu(fmi3_dir, "ShiftController", 3), tmp_path)
    log = []
    with pytest.raises(Exception, match="Failed to instantiate"):
        slave.instantiate(eventModeUsed=True,
                          logMessage=lambda env, status, cat, msg: log.append(
                              (status, msg.decode())))  # fmt: skip
    assert log == [(ERROR, "fmi3InstantiateCoSimulation: eventModeUsed must be false: "
                           "hasEventMode is false: this FMU has no event mode")]  # fmt: skip


def test_a_step_the_core_rejects_is_discard_and_the_instance_can_retry(fmi3_dir, tmp_path):
    md, slave = _raw_slave(_fmu(fmi3_dir, "CamtPlant", 3), tmp_path)
    log = []
    slave.instantiate(loggingOn=True,
                      logMessage=lambda env, status, cat, msg: log.append(
                          (status, cat.decode(), msg.decode())))  # fmt: skip
    f, c = slave._functions, slave.component
    vr = {v.name: v.valueReference for v in md.modelVariables}
    flags = (c_bool(), c_bool(), c_bool(), c_double())
    assert f["fmi3EnterInitializationMode"](c, False, 0.0, 0.0, True, STOP) == OK
    assert f["fmi3ExitInitializationMode"](c) == OK
    speed = (c_uint * 1)(vr["motor_speed"])
    before = (c_double * 1)()
    assert f["fmi3GetFloat64"](c, speed, 1, before, 1) == OK
    voltage = (c_uint * 1)(vr["motor_voltage"])
    assert f["fmi3SetFloat64"](c, voltage, 1, (c_double * 1)(float("nan")), 1) == OK
    assert f["fmi3DoStep"](c, 0.0, H, True, *(byref(x) for x in flags)) == DISCARD
    assert flags[3].value == 0.0  # lastSuccessfulTime: nothing was computed
    assert log[-1][:2] == (DISCARD, "logStatusDiscard")
    assert log[-1][2].startswith("fmi3DoStep at t = 0.0 s rejected: ")
    after = (c_double * 1)()
    assert f["fmi3GetFloat64"](c, speed, 1, after, 1) == OK and after[0] == before[0]
    assert f["fmi3SetFloat64"](c, voltage, 1, (c_double * 1)(0.0), 1) == OK
    assert f["fmi3DoStep"](c, 0.0, H, True, *(byref(x) for x in flags)) == OK
    assert flags[3].value == H
    slave.freeInstance()


# ---------------------------------------------------------------------- initial dependencies


@pytest.mark.parametrize("model", MODELS)
def test_initial_outputs_depend_on_no_input_they_do_not_declare(model, fmi3_dir, tmp_path):
    """FMI 3.0 "Model Structure": a known that an InitialUnknown does not list has no
    influence on it. Each input is moved in initialization mode; the outputs that do not list
    it must not move; nor may any output move with the start time."""
    md, slave = _raw_slave(_fmu(fmi3_dir, model, 3), tmp_path)
    slave.instantiate()
    reals = [v for v in md.modelVariables if v.name in PARAMETERS[model] and v.type == "Float64"]

    def enter(start):
        slave.enterInitializationMode(startTime=start, stopTime=start + STOP)
        slave.setFloat64([v.valueReference for v in reals],
                         [float(PARAMETERS[model][v.name]) for v in reals])  # fmt: skip

    enter(0.0)
    inputs = [v for v in md.modelVariables if v.causality == "input"]
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    nominal = {"motor_speed": 300.0, "motor_current": 40.0, "wheel_speed": 30.0,
               "output_speed": 30.0, "engaged_gear": 1, "sleeve_position": 9e-3,
               "torque_demand": DEMAND, "gear_request": 0, "motor_voltage": 50.0,
               "gear_select": 1, "sleeve_force": 0.0, "road_grade": 0.0}  # fmt: skip

    def set_inputs(values):
        for v in inputs:
            x = values[v.name]
            if v.type == "Float64":
                slave.setFloat64([v.valueReference], [float(x)])
            else:
                slave.setInt32([v.valueReference], [int(x)])

    def read():
        return {v.name: (slave.getFloat64 if v.type == "Float64" else slave.getInt32)(
            [v.valueReference])[0] for v in outputs}  # fmt: skip

    set_inputs(nominal)
    base = read()
    deps = {u.variable.name: {d.name for d in u.dependencies} for u in md.initialUnknowns}
    assert sorted(deps) == sorted(v.name for v in outputs)
    moved_some = False
    for v in inputs:
        changed = dict(nominal)
        changed[v.name] = nominal[v.name] * 1.1 + 1 if v.type == "Float64" else 2
        set_inputs(changed)
        now = read()
        for name, value in now.items():
            if v.name not in deps[name]:
                assert value == base[name], (v.name, name)
            moved_some |= value != base[name]
        set_inputs(nominal)
    # the controller's holding command follows its measurements; the plant reads no input
    assert moved_some == (model == "ShiftController")
    # time is not listed either: the same knowns from another start time give the same outputs
    assert "time" not in set().union(*deps.values())
    slave.reset()
    enter(5.0)
    set_inputs(nominal)
    assert read() == base
    slave.freeInstance()
