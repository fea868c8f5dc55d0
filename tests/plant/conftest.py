"""Shared runs of the plant for the physics tests (computed once per session)."""

from __future__ import annotations

import numpy as np
import pytest
from plant_runs import Run, run_scripted

from camt.plant import PlantParameters


@pytest.fixture(scope="session")
def params() -> PlantParameters:
    return PlantParameters()


@pytest.fixture(scope="session")
def shift_run(params) -> Run:
    """Upshift 1→2 then downshift 2→1 on a 3 % grade: every synchronizer event occurs."""
    return run_scripted(params, grade=np.arctan(0.03))
