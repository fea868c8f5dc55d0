"""The master runs FMI 2.0 and FMI 3.0 FMUs side by side (issue 17, item 2).

Every pairing of the project's four FMUs (the plant and the controller, each as FMI 2 and as
FMI 3, from the same C core) through `camt run` gives the FMI 2 + FMI 2 run's traces and
metrics over a whole 1->2 upshift; `camt check-fmu` reads FMI 3 FMUs; a third party's FMI 3
controller written with pythonfmu3 alone (tests/interop/third_party/open_loop_shift_fmi3.py)
fits through a port map and shifts the project's plant, FMI 3 and FMI 2, giving the traces of
the same algorithm written against plain pythonfmu (the FMI 2 third party).

Every pair runs in the master's C segment loop, an FMI 3 FMU through the C exchange helper's
fmi3 calls (camt.orchestration.cosim.slaves.FmuSlave; test_an_fmi3_slave_steps_in_the_c_exchange_
and_segment_loop), so the comparison shows that helper's two standards agree; with early return
(events: align) an FMI 3 FMU steps in the master's Python loop instead.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from camt.orchestration.cli import main
from camt.orchestration.cosim.slaves import FmuSlave, SlaveError
from camt.orchestration.interop.conformance import check_fmu
from camt.orchestration.interop.init_probe import initial_point
from camt.orchestration.running.runner import read_trace

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
THIRD_PARTY = ROOT / "tests" / "interop" / "third_party"
MODELS = ("CamtPlant", "ShiftController")
#: the third party's names for the controller contract's required ports (both versions)
CONTROLLER_MAP = {
    "motor_speed": "w_motor", "motor_current": "i_motor", "wheel_speed": "w_wheel",
    "engaged_gear": "gear_engaged", "sleeve_position": "x_sleeve", "torque_demand": "T_demand",
    "gear_request": "gear_req", "motor_voltage": "u_motor", "gear_select": "gear_cmd",
    "sleeve_force": "F_sleeve", "shift_stage": "stage",
}  # fmt: skip


@pytest.fixture(scope="module")
def fmus(project_fmu_dir, project_fmi3_fmu_dir) -> dict[tuple[str, int], Path]:
    """(model, FMI version) -> the FMU: the FMI 3 builds made here in a child process."""
    out = project_fmi3_fmu_dir  # built once per session (conftest.py)
    found = {}
    for model in MODELS:
        found[model, 2] = project_fmu_dir / f"{model}.fmu"
        found[model, 3] = out / f"{model}-fmi3.fmu"
        assert found[model, 2].is_file() and found[model, 3].is_file()
    return found


def _scenario(folder: Path, name: str, plant: Path, controller: str, coupling: str,
              stop: float = 1.5, demand: float = 200.0) -> Path:  # fmt: skip
    path = folder / f"{name}.yaml"
    path.write_text(
        f"name: {name}\n"
        f"plant: {{fmu: {plant}}}\n"
        f"controller: {controller}\n"
        f"simulation: {{step: 1.0e-4, stop_time: {stop}, coupling: {coupling}}}\n"
        "initial: {gear: 1, vehicle_speed: 10.0}\n"
        f"driver: {{torque_demand: {demand}, shifts: [{{at: 0.1, gear: 2}}]}}\n"
        "record: {interval: 1.0e-4}\n"  # every communication point
    )
    return path


def _run(scenario: Path, out: Path, capsys) -> tuple[dict, dict, dict]:
    assert main(["run", str(scenario), "--out", str(out), "--quiet"]) == 0, capsys.readouterr().err
    manifest = json.loads((out / "run.json").read_text())
    return read_trace(out / "traces.csv"), json.loads((out / "metrics.json").read_text()), manifest


def _assert_same_traces(trace: dict, reference: dict) -> float:
    """Every column within 1e-12 of the reference (relative to the column's size); the
    largest difference found."""
    assert sorted(trace) == sorted(reference)
    worst = 0.0
    for name, column in reference.items():
        assert trace[name].shape == column.shape, name
        both_nan = np.isnan(trace[name]) & np.isnan(column)
        diff = np.where(both_nan, 0.0, np.abs(trace[name] - column))
        scale = max(1.0, float(np.nanmax(np.abs(column)))) if not both_nan.all() else 1.0
        assert np.max(diff) <= 1e-12 * scale, (name, float(np.max(diff)))
        worst = max(worst, float(np.max(diff)) / scale)
    return worst


@pytest.fixture(scope="module")
def fmi2_runs(fmus, tmp_path_factory) -> dict[str, tuple[dict, dict, dict]]:
    """The FMI 2 + FMI 2 reference runs, one per coupling."""
    folder = tmp_path_factory.mktemp("fmi2_reference")
    runs = {}
    for coupling in ("gauss-seidel", "jacobi"):
        controller = f"{{fmu: {fmus['ShiftController', 2]}, parameters: {{t_D: 0.2}}}}"
        scenario = _scenario(folder, f"ref_{coupling}", fmus["CamtPlant", 2], controller, coupling)
        out = folder / f"out_{coupling}"
        assert main(["run", str(scenario), "--out", str(out), "--quiet"]) == 0
        runs[coupling] = (read_trace(out / "traces.csv"),
                          json.loads((out / "metrics.json").read_text()),
                          json.loads((out / "run.json").read_text()))  # fmt: skip
    return runs


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("versions", [(3, 3), (3, 2), (2, 3), (2, 2)],
                         ids=["fmi3+fmi3", "fmi3 plant+fmi2 controller",
                              "fmi2 plant+fmi3 controller", "fmi2+fmi2 again"])  # fmt: skip
def test_every_pairing_gives_the_fmi2_traces_through_camt_run(versions, coupling, fmus, fmi2_runs,
                                                              tmp_path, capsys):  # fmt: skip
    plant, controller_fmu = fmus["CamtPlant", versions[0]], fmus["ShiftController", versions[1]]
    controller = f"{{fmu: {controller_fmu}, parameters: {{t_D: 0.2}}}}"
    scenario = _scenario(tmp_path, "pair", plant, controller, coupling)
    trace, metrics, manifest = _run(scenario, tmp_path / "out", capsys)
    reference, reference_metrics, _ = fmi2_runs[coupling]
    # the run is a whole shift, not a trivial agreement
    stage = reference["shift_stage"].astype(int)
    assert {1, 2, 3, 4, 5} <= set(stage) and stage[-1] == 0
    assert reference["engaged_gear"][0] == 1 and reference["engaged_gear"][-1] == 2
    assert len(trace["time"]) == 15001  # every communication point of 1.5 s
    _assert_same_traces(trace, reference)
    assert metrics["shifts"] == reference_metrics["shifts"]
    for role, model, version in (("plant", "CamtPlant", versions[0]),
                                 ("controller", "ShiftController", versions[1])):  # fmt: skip
        assert manifest["fmus"][role]["path"].endswith(
            f"{model}-fmi3.fmu" if version == 3 else f"{model}.fmu"
        )


@pytest.mark.parametrize("model,role", [("CamtPlant", "plant"),
                                        ("ShiftController", "controller")])  # fmt: skip
def test_check_fmu_reads_the_fmi3_fmus_and_finds_them_fitting(model, role, fmus, capsys):
    report = check_fmu(fmus[model, 3], role, probe=initial_point())
    assert report.ok, report.text()
    assert report.facts["fmiVersion"] == "3.0"
    assert [f for f in report.findings if f.severity != "note"] == [], report.text()
    # the same outputs after initialization as the FMI 2 build
    assert (
        report.facts["after initialization"]
        == check_fmu(fmus[model, 2], role, probe=initial_point()).facts["after initialization"]
    )
    assert main(["check-fmu", str(fmus[model, 3]), "--role", role]) == 0
    assert "fmiVersion: 3.0" in capsys.readouterr().out


def test_a_wrong_fmi3_type_at_a_port_is_refused_by_name(fmus, tmp_path):
    """The FMI 3 plant's Float64 motor_speed retyped to Float32: check-fmu and the slave
    both refuse it, naming the port and the type."""
    import zipfile

    source = fmus["CamtPlant", 3]
    bad = tmp_path / "Float32Plant.fmu"
    with zipfile.ZipFile(source) as z_in, zipfile.ZipFile(bad, "w") as z_out:
        for item in z_in.infolist():
            data = z_in.read(item)
            if item.filename == "modelDescription.xml":
                text = data.decode()
                start = text.index('<Float64 name="motor_speed"')
                end = text.index("/>", start)
                element = text[start:end].replace("<Float64", "<Float32")
                data = (text[:start] + element + text[end:]).encode()
            z_out.writestr(item, data)
    report = check_fmu(bad, "plant")
    assert not report.ok
    assert report.first_error().port == "motor_speed"
    assert report.first_error().message == "type Float32, the contract needs Real"
    with pytest.raises(SlaveError, match=r"variable 'motor_speed' is Float32: an FMI 3 port "
                       r"must be Float64 \(a contract Real\) or Int32"):  # fmt: skip
        FmuSlave(bad, "plant", {}, {}, "bad plant")


def test_early_return_is_refused_for_an_fmi2_fmu(fmus):
    with pytest.raises(SlaveError, match=r"early return needs an FMI 3\.0 FMU"):
        FmuSlave(fmus["CamtPlant", 2], "plant", {}, {}, "plant", early_return=True)


# ---------------------------------------------------------------------- a third party's FMI 3
def _build_third_party(tmp_path: Path, script: str, package: str) -> Path:
    """Plain pythonfmu / pythonfmu3, as the third party would (not camt.fmus.python_fmu)."""
    path = str(THIRD_PARTY / script)
    code = f"from {package}.builder import FmuBuilder; FmuBuilder.build_FMU({path!r}, dest='.')"
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, cwd=tmp_path)
    (fmu,) = tmp_path.glob(f"{Path(script).stem.title().replace('_', '')}.fmu")
    return fmu


@pytest.fixture(scope="module")
def third_party(tmp_path_factory) -> dict[str, Path]:
    pytest.importorskip("pythonfmu3", reason="pythonfmu3 is a dev dependency (pyproject.toml)")
    out = tmp_path_factory.mktemp("third_party_fmi3")
    (out / "controller_map.yaml").write_text(
        "".join(f"{k}: {v}\n" for k, v in CONTROLLER_MAP.items())
    )
    return {
        3: _build_third_party(out, "open_loop_shift_fmi3.py", "pythonfmu3"),
        2: _build_third_party(out, "open_loop_shift.py", "pythonfmu"),
        "map": out / "controller_map.yaml",
    }


def test_the_third_party_fmi3_controller_fits_through_its_port_map(third_party):
    fmu = third_party[3]
    assert not check_fmu(fmu, "controller").ok  # its own names: nothing matches
    report = check_fmu(fmu, "controller", CONTROLLER_MAP, probe=initial_point())
    assert report.ok, report.text()
    assert report.facts["fmiVersion"] == "3.0"
    assert report.facts["after initialization"] == "motor_voltage = 217.5, gear_select = 1"
    warnings = [f.message for f in report.findings if f.severity == "warning"]
    assert "no unit declared; taken to be rad/s" in warnings  # pythonfmu3 writes no units
    assert any(w.startswith("no dependencies declared") for w in warnings)


@pytest.mark.parametrize("plant_version", [3, 2], ids=["fmi3 plant", "fmi2 plant"])
def test_the_third_party_fmi3_controller_shifts_the_plant(plant_version, third_party, fmus,
                                                          tmp_path, capsys):  # fmt: skip
    """It shifts 1 -> 2 through all its phases, with what it lacks absent (NaN); the traces
    are those of the same algorithm as an FMI 2 pythonfmu FMU with the FMI 2 plant (its
    arithmetic is the same Python: equal to 1e-12)."""
    plant = fmus["CamtPlant", plant_version]
    runs = {}
    for version in (3, 2):
        controller = (f"{{fmu: {third_party[version]}, port_map: {third_party['map']}, "
                      "parameters: {ramp: 0.1}}")  # fmt: skip
        with_plant = plant if version == 3 else fmus["CamtPlant", 2]
        scenario = _scenario(tmp_path, f"swap{version}", with_plant, controller, "jacobi",
                             stop=1.2, demand=150.0)  # fmt: skip
        runs[version] = _run(scenario, tmp_path / f"out{version}", capsys)
    trace, metrics, manifest = runs[3]
    assert trace["engaged_gear"][0] == 1 and trace["engaged_gear"][-1] == 2  # the shift happened
    assert set(np.unique(trace["shift_stage"]).astype(int)) >= {1, 2, 3, 4, 5}
    assert np.max(np.abs(trace["motor_voltage"])) <= 360.0
    assert np.isnan(trace["torque_reference"]).all() and np.isnan(trace["speed_reference"]).all()
    assert manifest["absent_signals"] == ["torque_reference", "speed_reference"]
    assert manifest["fmus"]["controller"]["path"].endswith("OpenLoopShiftFmi3.fmu")
    assert [(s["from_gear"], s["to_gear"]) for s in metrics["shifts"]] == [(1, 2)]
    _assert_same_traces(trace, runs[2][0])
    assert metrics["shifts"] == runs[2][1]["shifts"]


def test_an_fmi3_slave_steps_in_the_c_exchange_and_segment_loop(fmus):
    """The FMI 3 FMUs take the FMI 2 ones' fast path (fmu_exchange.c with the fmi3 calls,
    the master's C segment loop); with early return they keep the Python calls (the
    aligned loop steps them one early return at a time)."""
    from camt.orchestration.cosim import native
    from camt.orchestration.cosim.native import segment_loop

    lib = segment_loop.library()
    if native.library() is None or lib is None:
        pytest.skip("no C compiler: the helpers are not built")
    fast = FmuSlave(fmus["CamtPlant", 3], "plant", {}, {}, "plant")
    early = FmuSlave(fmus["CamtPlant", 3], "plant", {}, {}, "plant", early_return=True)
    try:
        assert fast._exchange is not None and fast._exchange[0].fmi3 == 1
        assert segment_loop._side(fast, lib) is not None
        assert getattr(early, "_exchange", None) is None
        assert segment_loop._side(early, lib) is None
    finally:
        fast.terminate()
        early.terminate()
