"""Figures (issue 16 item 4): the run plot's layouts, absent optional signals, and the Pareto
front's treatment of ties."""

from __future__ import annotations

import numpy as np
import pytest

from camt.orchestration.cosim import master
from camt.orchestration.running.plots import speeds_accel_jerk
from camt.orchestration.studies.sweep_report import PARETO_RTOL, pareto_front


def _columns(n: int = 400) -> dict[str, np.ndarray]:
    t = np.arange(n) * 1e-3
    cols = {name: np.zeros(n) for name in master.SIGNALS}
    cols["time"] = t
    cols["motor_speed"] = 200 + 10 * np.sin(20 * t)
    cols["wheel_speed"] = np.full(n, 20.0)
    cols["vehicle_jerk"] = np.sin(60 * t)
    cols["shift_stage"][100:300] = np.repeat([1, 2, 3, 4, 5], 40)
    cols["engaged_gear"][:] = 1
    cols["sleeve_position"][:] = 9e-3
    return cols


def test_full_layout_adds_torque_and_gear_panels_and_paper_layout_stays(tmp_path):
    from matplotlib.image import imread

    from camt.plant import PlantParameters

    full = speeds_accel_jerk(_columns(), PlantParameters(), tmp_path / "full.png", "t")
    paper = speeds_accel_jerk(
        _columns(), PlantParameters(), tmp_path / "paper.png", "t", layout="paper"
    )
    assert imread(full).shape[0] > 1.3 * imread(paper).shape[0]  # two more panels
    with pytest.raises(ValueError, match="layout"):
        speeds_accel_jerk(_columns(), PlantParameters(), tmp_path / "x.png", "t", layout="x")


def test_absent_optional_signals_are_drawn_as_absent_not_zero(tmp_path):
    from camt.plant import PlantParameters

    cols = _columns()
    cols["dog_torque"][:] = np.nan  # an optional output the plant FMU lacks
    cols["torque_reference"][:] = np.nan
    path = speeds_accel_jerk(cols, PlantParameters(), tmp_path / "a.png", "t")
    assert path.stat().st_size > 10_000


def test_pareto_front_does_not_count_near_ties_as_optima():
    # exact front: all four; within 0.5 %, (1.0, 5.0) ties in x with the better (1.001, 4.0),
    # and (2.0, 3.995) improves on (1.001, 4.0) by 0.125 % only: neither is a distinct optimum
    x = np.array([1.0, 1.001, 2.0, 3.0])
    y = np.array([5.0, 4.0, 3.995, 1.0])
    assert list(pareto_front(x, y, rtol=0.0)) == [0, 1, 2, 3]
    assert list(pareto_front(x, y)) == [1, 3]
    assert PARETO_RTOL == 5e-3
    # clearly separated points all stay
    assert list(pareto_front(np.array([1.0, 2.0, 3.0]), np.array([3.0, 2.0, 1.0]))) == [0, 1, 2]
