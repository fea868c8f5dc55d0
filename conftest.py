"""Fixtures for the whole test suite (here, not in tests/: a conftest.py in tests/ would put
tests/ on sys.path, where tests/plant would shadow the plant package)."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def project_fmu_dir(tmp_path_factory) -> Path:
    """The project's FMUs (CamtPlant.fmu, ShiftController.fmu), built once per session into
    a temporary folder (a build costs ~10 s); tests read them and never write there."""
    from camt.orchestration.running.runner import build_fmus

    out = tmp_path_factory.mktemp("project_fmus")
    build_fmus(out)  # in a child process: no FMU module is imported into the test process
    return out


@pytest.fixture(scope="session")
def project_fmi3_fmu_dir(tmp_path_factory) -> Path:
    """The FMI 3.0 builds (CamtPlant-fmi3.fmu, ShiftController-fmi3.fmu), built once per
    session in a child process into a temporary folder; tests read them only."""
    import subprocess
    import sys

    out = tmp_path_factory.mktemp("project_fmi3_fmus")
    build = [sys.executable, "-m", "camt.fmus.build_fmi3", "--out", str(out)]
    proc = subprocess.run(build, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return out
