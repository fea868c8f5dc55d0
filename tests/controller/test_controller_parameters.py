"""ControllerParameters: defaults, documentation, validation, construction from a plant."""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import pytest

from camt.controller import ControllerParameterError, ControllerParameters, parameter_table

PLANT_LIKE = dict(
    V_dc=400.0,
    I_max=500.0,
    R=0.03,
    L=0.3e-3,
    Ke=0.6,
    KT=0.6,
    c_m=0.003,
    J1=0.04,
    J2=0.02,
    gear_ratios=[3.5, 2.1, 1.3],
    final_drive=3.9,
)


def test_defaults_are_the_physics_brief_values():
    p = ControllerParameters()
    assert (p.V_dc, p.I_max, p.R, p.L, p.Ke, p.KT, p.c_m, p.J_m) == (
        360.0, 600.0, 0.025, 0.25e-3, 0.5, 0.5, 0.002, 0.06
    )  # fmt: skip
    assert p.gear_ratios == (3.0, 2.0, 1.4, 1.0) and p.final_drive == 4.2
    assert (p.omega_c, p.omega_s, p.zeta) == (2000.0, 150.0, 0.8)
    assert (p.t_release, p.t_speed, p.t_reinstate) == (0.2, 0.2, 0.2)
    assert p.sleeve_force_command == 500.0
    assert p.wheel_filter_time_constant == 0.010
    assert p.max_omega_c_h == 0.3
    assert p.auto_shift is False


def test_derived_gains():
    p = ControllerParameters()
    assert p.current_gains == (0.25e-3 * 2000.0, 0.025 * 2000.0)
    Kp, Ki = p.speed_gains
    assert Kp == pytest.approx(2 * 0.8 * 150.0 * 0.06, rel=1e-15)
    assert Ki == pytest.approx(150.0**2 * 0.06, rel=1e-15)
    assert p.max_torque == 300.0
    assert p.total_ratio(1) == pytest.approx(12.6) and p.total_ratio(4) == pytest.approx(4.2)
    with pytest.raises(ControllerParameterError, match=r"1\.\.4"):
        p.total_ratio(5)


def test_every_field_is_documented():
    rows = parameter_table()
    assert [r["name"] for r in rows] == [f.name for f in dataclasses.fields(ControllerParameters)]
    for r in rows:
        for key in ("unit", "description", "source", "rationale"):
            assert key in r, (r["name"], key)
        assert r["description"] and r["source"] and r["rationale"], r["name"]


def test_frozen():
    p = ControllerParameters()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.omega_c = 1.0  # type: ignore[misc]


@pytest.mark.parametrize(
    ("name", "value", "match"),
    [
        ("omega_c", -1.0, r"'omega_c' = -1.0 rad/s is out of range: allowed \(0, inf\)"),
        ("omega_c", 0.0, r"'omega_c' = 0.0"),
        ("L", math.nan, r"'L' = nan H is out of range"),
        ("t_speed", math.inf, r"'t_speed' = inf s"),
        ("zeta", 11.0, r"'zeta' = 11.0 1 is out of range: allowed \(0, 10\]"),
        ("R", "0.025", r"'R' must be a real number in Ohm, got '0.025' of type str"),
        ("KT", True, r"'KT' must be a real number"),
        ("c_m", -1e-3, r"'c_m' = -0.001"),
        ("gear_ratios", (3.0, 0.0), r"'gear_ratios'\[1\] = 0.0"),
        ("gear_ratios", (2.0, 3.0), r"strictly decreasing"),
        ("gear_ratios", (), r"non-empty"),
        ("gear_ratios", "3,2", r"non-empty sequence"),
        ("omega_s", 2500.0, r"'omega_s' = 2500.0 rad/s must be below 'omega_c'"),
        ("sleeve_neutral_position", 9e-3, r"must be below 'sleeve_engaged_position'"),
        ("auto_shift", 1, r"'auto_shift' must be true or false"),
        ("disengage_damping", 0.0, r"'disengage_damping' must be true or false"),
    ],
)
def test_invalid_values_name_field_value_and_range(name, value, match):
    with pytest.raises(ControllerParameterError, match=match):
        ControllerParameters.from_mapping({name: value})


def test_zero_allowed_where_inclusive():
    p = ControllerParameters(c_m=0.0, wheel_filter_time_constant=0.0)
    assert p.c_m == 0.0 and p.wheel_filter_time_constant == 0.0


def test_unknown_name_is_rejected_with_a_suggestion():
    with pytest.raises(ControllerParameterError, match=r"unknown controller parameter 'omega_cc'"):
        ControllerParameters.from_mapping({"omega_cc": 1.0})
    with pytest.raises(ControllerParameterError, match=r"did you mean 't_speed'"):
        ControllerParameters.from_mapping({"t_sped": 0.1})


def test_t_D_sets_all_three_durations():
    p = ControllerParameters.from_mapping({"t_D": 0.4})
    assert (p.t_release, p.t_speed, p.t_reinstate) == (0.4, 0.4, 0.4)
    q = p.replace(t_D=0.02)
    assert (q.t_release, q.t_speed, q.t_reinstate) == (0.02, 0.02, 0.02)
    r = p.replace(t_speed=0.1)
    assert (r.t_release, r.t_speed, r.t_reinstate) == (0.4, 0.1, 0.4)
    with pytest.raises(ControllerParameterError, match="do not combine it with 't_speed'"):
        ControllerParameters.from_mapping({"t_D": 0.4, "t_speed": 0.1})
    with pytest.raises(ControllerParameterError, match=r"'t_release' = -0\.1"):
        ControllerParameters.from_mapping({"t_D": -0.1})


def test_from_plant_copies_the_motor_and_driveline_model():
    p = ControllerParameters.from_plant(SimpleNamespace(**PLANT_LIKE), omega_s=100.0, t_D=0.3)
    assert (p.V_dc, p.I_max, p.R, p.L, p.Ke, p.KT, p.c_m) == (
        400.0, 500.0, 0.03, 0.3e-3, 0.6, 0.6, 0.003
    )  # fmt: skip
    assert p.J_m == pytest.approx(0.06, rel=1e-15)
    assert p.gear_ratios == (3.5, 2.1, 1.3) and p.final_drive == 3.9
    assert p.omega_s == 100.0 and p.t_speed == 0.3


def test_from_plant_names_a_missing_attribute():
    incomplete = SimpleNamespace(**{k: v for k, v in PLANT_LIKE.items() if k != "J2"})
    with pytest.raises(ControllerParameterError, match=r"has no attribute 'J2'"):
        ControllerParameters.from_plant(incomplete)


def test_from_plant_with_the_real_plant_parameters():
    plant = pytest.importorskip("camt.plant")
    pp = plant.PlantParameters()
    p = ControllerParameters.from_plant(pp)
    assert p.J_m == pytest.approx(pp.J1 + pp.J2, rel=1e-15)
    assert p.gear_ratios == pp.gear_ratios
    assert (p.V_dc, p.I_max, p.R, p.L, p.Ke, p.KT) == (pp.V_dc, pp.I_max, pp.R, pp.L, pp.Ke, pp.KT)
    # the defaults are the nominal plant, so from_plant(nominal) changes nothing but J_m's sum
    assert p.replace(J_m=0.06) == ControllerParameters()


def test_schedule_is_checked_only_when_enabled():
    # a 3-speed gearbox with the 4-speed default schedule is fine while the schedule is off
    ControllerParameters(gear_ratios=(3.0, 2.0, 1.0))
    with pytest.raises(ControllerParameterError, match="n_gears - 1 = 2 entries"):
        ControllerParameters(gear_ratios=(3.0, 2.0, 1.0), auto_shift=True)
    with pytest.raises(ControllerParameterError, match="needs hysteresis"):
        ControllerParameters(auto_shift=True, downshift_wheel_speeds=(30.0, 60.0, 65.0))
    with pytest.raises(ControllerParameterError, match="strictly increasing"):
        ControllerParameters(auto_shift=True, upshift_wheel_speeds=(40.0, 40.0, 85.0))
    assert ControllerParameters(auto_shift=True).auto_shift
