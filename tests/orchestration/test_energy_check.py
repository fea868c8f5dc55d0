"""The energy account check of a run (camt.orchestration.metrics.energy_check): run only when the
plant
has the account; a fake account that misses is caught."""

from __future__ import annotations

import numpy as np
import pytest

from camt.orchestration.metrics.energy_check import ACCOUNT, RELATIVE_TOLERANCE, energy_balance


def _columns(miss_J: float = 0.0) -> dict[str, np.ndarray]:
    t = np.linspace(0.0, 1.0, 101)
    e_in = 77e3 * t  # J
    road = 5e3 * t
    lost = 2e3 * t**2
    stored = e_in - road - lost - miss_J * t  # the account misses miss_J by the end
    return {"time": t, "energy_input": e_in, "energy_stored": stored,
            "energy_dissipated": lost, "energy_road_work": road}  # fmt: skip


def test_a_closed_account_passes():
    result = energy_balance(_columns())
    assert result["checked"] and result["ok"]
    assert result["relative_residual"] <= 1e-15 and result["tolerance"] == RELATIVE_TOLERANCE


def test_an_account_that_misses_1_7_J_of_77_kJ_fails():
    """The third party's approximated account of issue 19: 1.7 J of 77 kJ is 2.2e-5."""
    result = energy_balance(_columns(miss_J=1.7))
    assert result["checked"] and not result["ok"]
    assert result["max_residual_J"] == pytest.approx(1.7, rel=1e-9)
    assert result["relative_residual"] == pytest.approx(1.7 / 77e3, rel=1e-9)


def test_without_the_account_it_is_not_checked_and_says_why():
    columns = _columns()
    assert energy_balance(columns, absent=ACCOUNT[1:]) == {
        "checked": False,
        "unavailable": "the plant FMU has no energy_stored, energy_dissipated, "
        "energy_road_work (optional outputs)",
    }
    del columns["energy_input"]
    assert energy_balance(columns)["unavailable"] == (
        "the plant FMU has no energy_input (optional outputs)"
    )
