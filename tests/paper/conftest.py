"""The session's shared runs (paper_runs.Runs): each scenario runs once."""

from __future__ import annotations

import pytest
from paper_runs import Runs


@pytest.fixture(scope="session")
def runs(tmp_path_factory) -> Runs:
    return Runs(tmp_path_factory.mktemp("paper_runs"))
