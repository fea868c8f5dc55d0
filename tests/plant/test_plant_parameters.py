"""Plant parameters: PHYSICS.md §4 defaults, documentation, validation."""

from __future__ import annotations

import dataclasses
import math

import pytest

from camt.plant import ParameterError, PlantParameters, parameter_table


def test_defaults_are_physics_section_4():
    p = PlantParameters()
    assert (p.V_dc, p.Ke, p.KT, p.I_max, p.R, p.L, p.c_m, p.J1) == (
        360,
        0.5,
        0.5,
        600,
        0.025,
        0.25e-3,
        0.002,
        0.05,
    )
    assert (p.J2, p.K1, p.C1, p.Jeq, p.C_T) == (0.01, 1e4, 1.0, 0.15, 0.1)
    assert (p.K2, p.K4, p.C2, p.C4, p.J4, p.J6) == (1e4, 1e4, 20, 20, 1.0, 1.0)
    assert (p.K3, p.K5, p.C3, p.C5) == (1.5e4, 1.5e4, 200, 200)
    assert p.J5 == p.J7 == pytest.approx(67.5)
    assert p.gear_ratios == (3.0, 2.0, 1.4, 1.0) and p.final_drive == 4.2
    assert (p.mu_dynamic, p.mu_static, p.cone_radius) == (0.10, 0.12, 0.040)
    assert math.degrees(p.cone_angle) == pytest.approx(6.5)
    assert p.cone_torque_dynamic(500.0) == pytest.approx(17.7, abs=0.05)  # PHYSICS.md: 17.7 N·m
    assert (p.M, p.r_t, p.C_R, p.C_D, p.A_V, p.rho, p.g) == (
        1500,
        0.30,
        0.012,
        0.30,
        2.2,
        1.2,
        9.81,
    )
    assert pytest.approx(0.010) == p.L / p.R


def test_every_field_is_documented():
    for row in parameter_table():
        assert row["description"] and row["source"], row["name"]
        assert "unit" in row


def test_from_mapping_applies_overrides():
    p = PlantParameters.from_mapping({"M": 1800, "gear_ratios": [3.5, 2.0]})
    assert p.M == 1800.0 and isinstance(p.M, float)
    assert p.gear_ratios == (3.5, 2.0) and p.n_gears == 2


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"mass": 1500}, "unknown plant parameter 'mass'"),
        ({"J_1": 0.05}, "did you mean 'J1'"),
        ({"J1": -0.05}, r"'J1' = -0.05 kg.m2 is out of range: allowed \(0, inf\)"),
        ({"J1": 0.0}, "'J1' = 0.0"),
        ({"K1": math.nan}, "'K1' = nan is not finite"),
        ({"R": math.inf}, "'R' = inf is not finite"),
        ({"M": "1500"}, "'M' must be a real number"),
        ({"M": True}, "'M' must be a real number"),
        ({"mu_dynamic": 1.5}, "'mu_dynamic' = 1.5"),
        ({"Ke": 0.6}, "'Ke' = 0.6 .* and 'KT' = 0.5 .* must be equal"),
        ({"mu_static": 0.05}, "'mu_static' = 0.05 must be >= 'mu_dynamic'"),
        ({"gear_ratios": [2.0, 3.0]}, "strictly decreasing"),
        ({"gear_ratios": []}, "non-empty"),
        ({"gear_ratios": [3.0, -1.0]}, r"'gear_ratios'\[1\] \(gear 2\) = -1.0"),
        ({"gear_ratios": "3,2"}, "non-empty list"),
        ({"mesh_position": 0.02}, "free_fly_gap < mesh_position < sleeve_travel"),
        ({"C1": -1.0}, r"'C1' = -1.0 .* allowed \[0, inf\)"),
    ],
)
def test_invalid_overrides_name_field_value_and_range(overrides, message):
    with pytest.raises(ParameterError, match=message):
        PlantParameters.from_mapping(overrides)


def test_zero_damping_is_allowed():
    assert PlantParameters.from_mapping({"C1": 0.0, "c_m": 0.0}).C1 == 0.0


def test_mismatch_can_be_allowed_explicitly():
    p = PlantParameters.from_mapping({"Ke": 0.6, "allow_ke_kt_mismatch": True})
    assert p.Ke == 0.6


def test_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        PlantParameters().M = 1.0  # type: ignore[misc]


def test_total_ratio_checks_the_gear():
    p = PlantParameters()
    assert p.total_ratio(1) == pytest.approx(12.6)
    for bad in (0, 5, 1.0, True):
        with pytest.raises(ParameterError, match=r"gear must be an integer in 1\.\.4"):
            p.total_ratio(bad)
