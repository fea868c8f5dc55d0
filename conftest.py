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


#: the project's controller FMU builder on another adapter file (argv: adapter, model, out)
_BUILD_ADAPTER = """
import sys
from dataclasses import dataclass
from pathlib import Path
from camt.fmus.build import FmuSpec, build

@dataclass(frozen=True)
class Spec(FmuSpec):
    source: str = ""

    @property
    def adapter(self):
        return Path(self.source)

adapter = Path(sys.argv[1])
print(build(Spec(sys.argv[2], adapter.stem, "controller", "ports", source=str(adapter)),
            Path(sys.argv[3])))
"""


@pytest.fixture(scope="session")
def controller_variant_fmu():
    """A function (folder, model, module, extra) -> Path of an FMU built from the project's
    controller adapter (fmus/shift_controller.py) with `extra` appended — a subclass named
    `model` that misbehaves on purpose — as folder/module.py, into folder/build, in a child
    process (the builder instantiates the adapter: no FMU module enters the test process)."""
    import subprocess
    import sys

    def build(folder: Path, model: str, module: str, extra: str) -> Path:
        adapter = folder / f"{module}.py"
        adapter.write_text(
            (Path(__file__).parent / "fmus" / "shift_controller.py").read_text() + extra
        )
        out = folder / "build"
        subprocess.run([sys.executable, "-c", _BUILD_ADAPTER, str(adapter), model, str(out)],
                       check=True, capture_output=True, cwd=folder)  # fmt: skip
        return out / f"{model}.fmu"

    return build
