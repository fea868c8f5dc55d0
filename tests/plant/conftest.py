"""Shared runs of the plant for the physics tests (computed once per session)."""

from __future__ import annotations

import numpy as np
import pytest
from plant_runs import Run, run_scripted

from camt.plant import PlantParameters


@pytest.fixture(scope="session")
def params() -> PlantParameters:
    """The kinematic engagement model (PHYSICS.md §3): the scripted shifts here drive its
    timed servos, and the continuous reference (ReferencePlant) they are checked against
    integrates that model. The force model (§7, the default) has its own oracle
    (ForceReferencePlant) and invariants in test_engagement_force.py."""
    return PlantParameters(engagement_model=0.0)


@pytest.fixture(scope="session")
def shift_run(params) -> Run:
    """Upshift 1→2 then downshift 2→1 on a 3 % grade: every synchronizer event occurs."""
    return run_scripted(params, grade=np.arctan(0.03))
