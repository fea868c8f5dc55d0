"""Real swaps, held to the contract (issue 19): a third party's controller FMU and a third
party's rigid plant FMU, each written with plain pythonfmu and none of this project's code
(tests/interop/third_party), each with only the ports the contract requires and its own
names, plugged in by port-map files; what `camt check-fmu` says of them, what `camt
validate` refuses, and the shifts they make."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from camt.orchestration.cli import main
from camt.orchestration.interop.conformance import check_fmu
from camt.orchestration.interop.init_probe import initial_point
from camt.orchestration.running.runner import read_trace
from camt.plant.ports import OUTPUT_PORTS as PLANT_OUTPUTS

pytestmark = pytest.mark.integration

HERE = Path(__file__).resolve().parent
#: the controller contract's required ports → the third party's names (no output_speed,
#: torque_reference, speed_reference: it has none)
CONTROLLER_MAP = {
    "motor_speed": "w_motor", "motor_current": "i_motor", "wheel_speed": "w_wheel",
    "engaged_gear": "gear_engaged", "sleeve_position": "x_sleeve", "torque_demand": "T_demand",
    "gear_request": "gear_req", "motor_voltage": "u_motor", "gear_select": "gear_cmd",
    "sleeve_force": "F_sleeve", "shift_stage": "stage",
}  # fmt: skip
PLANT_MAP = {"initial_gear": "gear0", "initial_vehicle_speed": "v0",
             "initial_motor_torque": "torque0", "initial_road_grade": "grade0"}  # fmt: skip
OPTIONAL_PLANT_OUTPUTS = [p.name for p in PLANT_OUTPUTS if not p.required]


def _build(script: str, out: Path) -> Path:
    """Plain pythonfmu, as the third party would (not camt.fmus.python_fmu)."""
    path = str(HERE / "third_party" / script)
    build = f"FmuBuilder.build_FMU({path!r}, dest={str(out)!r})"
    code = f"from pythonfmu.builder import FmuBuilder; {build}"
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, cwd=out)
    return out / (Path(script).stem.title().replace("_", "") + ".fmu")


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[str, Path]:
    """Both third-party FMUs and their port-map files, built once."""
    out = tmp_path_factory.mktemp("third_party")
    maps = {"controller_map": CONTROLLER_MAP, "plant_map": PLANT_MAP}
    for name, mapping in maps.items():
        (out / f"{name}.yaml").write_text("".join(f"{k}: {v}\n" for k, v in mapping.items()))
    return {
        "controller": _build("open_loop_shift.py", out),
        "plant": _build("rigid_plant.py", out),
        "controller_map": out / "controller_map.yaml",
        "plant_map": out / "plant_map.yaml",
    }


def _scenario(tmp_path: Path, name: str, plant: str = "", controller: str = "", **extra) -> Path:
    path = tmp_path / f"{name}.yaml"
    text = f"name: {name}\n"
    text += f"plant: {plant}\n" if plant else ""
    text += f"controller: {controller}\n" if controller else ""
    text += extra.get(
        "simulation", "simulation: {step: 1.0e-4, stop_time: 1.2, coupling: jacobi}\n"
    )
    text += "initial: {gear: 1, vehicle_speed: 10.0}\n"
    text += extra.get("driver", "driver: {torque_demand: 150.0, shifts: [{at: 0.1, gear: 2}]}\n")
    path.write_text(text)
    return path


def _notes(report) -> list[str]:
    return [f"[{f.port}] {f.message}" for f in report.findings if f.severity == "note"]


def test_the_controller_fits_through_its_port_map_with_notes_for_what_it_lacks(fmus):
    fmu = fmus["controller"]
    assert not check_fmu(fmu, "controller").ok  # its own names: nothing matches
    report = check_fmu(fmu, "controller", CONTROLLER_MAP, probe=initial_point())
    assert report.ok, report.text()
    assert _notes(report) == [
        "[output_speed] absent: the optional input Real 'output_speed' [rad/s] is not set",
        "[torque_reference] absent: the optional output Real 'torque_reference' [N.m] is "
        "recorded as absent (a NaN column, run.json absent_signals)",
        "[speed_reference] absent: the optional output Real 'speed_reference' [rad/s] is "
        "recorded as absent (a NaN column, run.json absent_signals)",
    ]
    warnings = [f.message for f in report.findings if f.severity == "warning"]
    assert "no unit declared; taken to be rad/s" in warnings  # pythonfmu writes no units
    assert any(w.startswith("no dependencies declared") for w in warnings)  # nor dependencies
    # fmpy's validator runs too, and its message is the report's
    assert (
        "fmpy validate: ModelStructure/InitialUnknowns does not contain the expected set of "
        "variables. Expected {F_sleeve, gear_cmd, stage, u_motor} but was {}."
    ) in warnings
    assert report.facts["after initialization"] == "motor_voltage = 217.5, gear_select = 1"


def test_a_port_map_key_that_is_no_contract_port_is_named_with_the_closest(fmus, tmp_path):
    report = check_fmu(fmus["controller"], "controller", {**CONTROLLER_MAP, "motor_volts": "x"})
    assert report.first_error().port == "motor_volts"
    assert report.first_error().message == (
        "port map key 'motor_volts' is not a controller contract port; did you mean "
        "'motor_voltage'?"
    )


def test_a_controller_that_leaves_0_V_in_initialization_mode_does_not_fit(fmus, tmp_path, capsys):
    fmu = fmus["controller"]
    controller = f"{{fmu: {fmu}, port_map: {fmus['controller_map']}, " \
                 "parameters: {ramp: 0.1, init_outputs: false}}"  # fmt: skip
    scenario = _scenario(tmp_path, "init0", controller=controller)
    args = ["check-fmu", str(fmu), "--role", "controller", "--scenario", str(scenario)]
    assert main(args) == 1
    out = capsys.readouterr().out
    assert (
        "ERROR [motor_voltage -> u_motor]: 0 V after initialization at motor_speed = 420 rad/s, "
        "torque_demand = 150 N.m: the outputs must be computed in initialization mode "
        "(docs/PORTS.md, Initialization); the plant's first step would get 0 V"
    ) in out
    assert "=> does not fit (1 errors," in out


def test_the_controller_shifts_the_projects_plant(fmus, tmp_path, capsys):
    controller = f"{{fmu: {fmus['controller']}, port_map: {fmus['controller_map'].name}, " \
                 "parameters: {ramp: 0.1}}"  # fmt: skip
    # the port map file is resolved relative to the scenario, like `fmu`
    scenario = _scenario(fmus["controller_map"].parent, "swap", controller=controller)
    assert main(["check-fmu", str(fmus["controller"]), "--role", "controller", "--scenario",
                 str(scenario)]) == 0  # fmt: skip
    out = tmp_path / "out"
    assert main(["run", str(scenario), "--out", str(out), "--quiet"]) == 0, capsys.readouterr().err
    t = read_trace(out / "traces.csv")
    assert t["engaged_gear"][0] == 1 and t["engaged_gear"][-1] == 2  # the shift happened
    assert np.max(np.abs(t["motor_voltage"])) <= 360.0
    assert set(np.unique(t["shift_stage"]).astype(int)) >= {1, 2, 3, 4, 5}
    # what it lacks is absent, not zero
    assert np.isnan(t["torque_reference"]).all() and np.isnan(t["speed_reference"]).all()
    manifest = json.loads((out / "run.json").read_text())
    assert manifest["absent_signals"] == ["torque_reference", "speed_reference"]
    assert manifest["fmus"]["controller"]["path"].endswith("OpenLoopShift.fmu")
    metrics = json.loads((out / "metrics.json").read_text())
    assert [(s["from_gear"], s["to_gear"]) for s in metrics["shifts"]] == [(1, 2)]


def test_the_rigid_plant_needs_its_initial_parameters_mapped(fmus):
    fmu = fmus["plant"]
    report = check_fmu(fmu, "plant")
    errors = [f"[{f.port}] {f.message}" for f in report.findings if f.severity == "error"]
    assert errors == [
        f"[{name}] missing: the plant contract needs parameter {type_} {name!r} [{unit}]: the "
        "run sets the initial operating point through it (map it with a port map)"
        for name, type_, unit in (("initial_gear", "Integer", "-"),
                                  ("initial_vehicle_speed", "Real", "m/s"),
                                  ("initial_motor_torque", "Real", "N.m"),
                                  ("initial_road_grade", "Real", "rad"))
    ]  # fmt: skip
    report = check_fmu(fmu, "plant", PLANT_MAP, probe=initial_point())
    assert report.ok, report.text()
    # every optional output is absent: a note each, nothing faked
    assert [n.split("]")[0][1:] for n in _notes(report)] == OPTIONAL_PLANT_OUTPUTS
    assert report.facts["after initialization"] == (
        "engaged_gear = 1, vehicle_speed = 10, motor_speed = 420"
    )


def test_a_plant_that_does_not_report_its_initial_state_does_not_fit(fmus):
    report = check_fmu(fmus["plant"], "plant", PLANT_MAP, probe=initial_point(),
                       parameters={"init_outputs": False})  # fmt: skip
    errors = [f"[{f.port}] {f.message}" for f in report.findings if f.severity == "error"]
    assert errors == [
        "[engaged_gear] 0 after initialization, initial_gear = 1: the outputs must be computed "
        "in initialization mode (docs/PORTS.md, Initialization); the controller initializes "
        "from them",
        "[vehicle_speed] 0 m/s after initialization, initial_vehicle_speed = 10 m/s: the "
        "outputs must be computed in initialization mode (docs/PORTS.md, Initialization); the "
        "controller initializes from them",
    ]


def test_scenario_parameters_are_checked_against_the_fmu_at_validate(fmus, tmp_path, capsys):
    plant = f"{{fmu: {fmus['plant']}, port_map: {fmus['plant_map']}, parameters: {{slip_tl: 0.5}}}}"
    scenario = _scenario(tmp_path, "typo", plant=plant)
    assert main(["validate", str(scenario)]) == 2
    assert capsys.readouterr().err == (
        f"camt validate: {scenario}: plant.parameters.slip_tl: RigidPlant.fmu has no parameter "
        "'slip_tl'; did you mean 'slip_tol'?\n"
    )
    assert main(["run", str(scenario), "--quiet"]) == 2  # refused before a run, no traceback
    assert "did you mean 'slip_tol'?" in capsys.readouterr().err
    assert main(["check-fmu", str(fmus["plant"]), "--role", "plant", "--scenario",
                 str(scenario)]) == 1  # fmt: skip
    assert (
        "ERROR [slip_tl]: RigidPlant.fmu has no parameter 'slip_tl'; did you mean 'slip_tol'?"
        in capsys.readouterr().out
    )


def test_a_shift_trigger_on_an_absent_signal_is_refused(fmus, tmp_path, capsys):
    plant = f"{{fmu: {fmus['plant']}, port_map: {fmus['plant_map']}}}"
    driver = ("driver: {torque_demand: 150.0, shifts: "
              "[{when: {signal: cone_torque, above: 1.0}, gear: 2}]}\n")  # fmt: skip
    scenario = _scenario(tmp_path, "trigger", plant=plant, driver=driver)
    assert main(["validate", str(scenario)]) == 2
    assert capsys.readouterr().err == (
        f"camt validate: {scenario}: driver.shifts[0].when.signal: 'cone_torque' is an optional "
        "output the plant FMU does not have (absent, NaN): the trigger could never fire; "
        "trigger on a signal it has\n"
    )
    assert main(["check-fmu", str(fmus["plant"]), "--role", "plant", "--scenario",
                 str(scenario)]) == 1  # fmt: skip
    assert (
        "  ERROR [cone_torque]: 'cone_torque' is an optional output the plant FMU does not have "
        "(absent, NaN): a shift trigger on it could never fire; trigger on a signal it has\n"
    ) in capsys.readouterr().out


def test_the_projects_controller_shifts_the_rigid_plant(fmus, tmp_path, capsys):
    # the FMU's own parameter under its own name; the initial point through the port map
    plant = (
        f"{{fmu: {fmus['plant']}, port_map: {fmus['plant_map']}, parameters: {{slip_tol: 0.4}}}}"
    )
    # this plant's "cone" lets the sleeve pass only below slip_tol = 0.4 rad/s and never
    # removes slip itself: no engagement slip (engage_slip, issue 15), synchronize to zero
    scenario = _scenario(tmp_path, "rigid", plant=plant,
                         controller="{parameters: {t_D: 0.1, engage_slip: 0.0}}",
                         simulation="simulation: {step: 1.0e-4, stop_time: 1.2}\n")  # fmt: skip
    assert main(["check-fmu", str(fmus["plant"]), "--role", "plant", "--scenario",
                 str(scenario)]) == 0  # fmt: skip
    out = tmp_path / "out"
    assert main(["run", str(scenario), "--out", str(out), "--quiet"]) == 0, capsys.readouterr().err
    t = read_trace(out / "traces.csv")
    assert t["engaged_gear"][0] == 1 and t["engaged_gear"][-1] == 2
    for name in OPTIONAL_PLANT_OUTPUTS:  # recorded as absent, not as zero
        assert np.isnan(t[name]).all(), name
    assert np.isfinite(t["vehicle_jerk"]).all() and np.isfinite(t["motor_voltage"]).all()
    manifest = json.loads((out / "run.json").read_text())
    assert manifest["absent_signals"] == OPTIONAL_PLANT_OUTPUTS
    # no energy account, so no energy check (neither passed nor failed)
    assert manifest["energy_balance"] == {
        "checked": False,
        "unavailable": "the plant FMU has no energy_input, energy_stored, energy_dissipated, "
        "energy_road_work (optional outputs)",
    }
    metrics = json.loads((out / "metrics.json").read_text())
    (shift,) = metrics["shifts"]
    assert (shift["from_gear"], shift["to_gear"], shift["completed"], shift["fault"]) == (
        1, 2, True, False,
    )  # fmt: skip
    assert not math.isnan(shift["duration"])


def test_both_third_party_fmus_shift_together(fmus, tmp_path, capsys):
    """Neither has output_speed: the plant's is absent and the controller does not read it."""
    plant = f"{{fmu: {fmus['plant']}, port_map: {fmus['plant_map']}}}"
    controller = f"{{fmu: {fmus['controller']}, port_map: {fmus['controller_map']}}}"
    scenario = _scenario(tmp_path, "both", plant=plant, controller=controller)
    out = tmp_path / "out"
    assert main(["run", str(scenario), "--out", str(out), "--quiet"]) == 0, capsys.readouterr().err
    t = read_trace(out / "traces.csv")
    assert t["engaged_gear"][0] == 1 and t["engaged_gear"][-1] == 2
    manifest = json.loads((out / "run.json").read_text())
    assert manifest["absent_signals"] == [*OPTIONAL_PLANT_OUTPUTS, "torque_reference",
                                          "speed_reference"]  # fmt: skip
