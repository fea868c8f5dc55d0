"""The package as a user installs it (issue 20): a wheel built from this checkout, installed
into a fresh virtual environment outside the repository, runs `camt` in a folder of its own.

The wheel is built as pip builds it for `pip install <checkout>` (an isolated build
environment, setup.py's hook compiling the cores and the FMUs into it). The fresh
environment gets the wheel alone (`--no-deps`); its dependencies are the pinned ones this
test runs with, made visible by a path file rather than installed again (a second copy of
numpy, scipy, matplotlib, fmpy and dask costs ~2.5 min here). `pip check` then confirms
that the wheel's declared requirements are what those packages are. Nothing of the
repository is reachable from the commands: the working folder is a temporary one, HOME
and the cache are temporary too, and PYTHONPATH is unset.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
OLD_TOP_LEVEL = {"plant", "controller", "orchestration", "fmus", "camt_native"}

pytestmark = pytest.mark.integration


#: what of the checkout goes into the wheel's build (a copy: setuptools writes its build tree
#: next to the sources, and the checkout's own build/ and fmus/build/ must not leak in)
SOURCE_PARTS = ("pyproject.toml", "setup.py", "README.md", "LICENSE", "src", "fmus",
                "orchestration", "scenarios")  # fmt: skip
BUILD_OUTPUTS = shutil.ignore_patterns("build", "__pycache__", "*.egg-info", "*.so", "*.fmu")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    source = tmp_path_factory.mktemp("source")
    for part in SOURCE_PARTS:
        if (REPO / part).is_dir():
            shutil.copytree(REPO / part, source / part, ignore=BUILD_OUTPUTS)
        elif (REPO / part).is_file():
            shutil.copy2(REPO / part, source / part)
    dist = tmp_path_factory.mktemp("dist")
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", str(source), "--no-deps", "-q", "-w", str(dist)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout + proc.stderr
    (built,) = dist.glob("camt_cosim-*.whl")
    return built


@pytest.fixture(scope="module")
def installed(wheel, tmp_path_factory) -> dict:
    """A fresh venv with only the wheel installed; returns the environment to run it in."""
    root = tmp_path_factory.mktemp("user")
    venv = root / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    purelib = "import sysconfig; print(sysconfig.get_path('purelib'))"
    site = Path(subprocess.run([str(python), "-c", purelib], capture_output=True, text=True,
                               check=True).stdout.strip())  # fmt: skip
    # the dependencies of this interpreter, as a plain path (its .pth files, and with them the
    # editable install of this checkout, are not processed from there)
    (site / "camt_test_dependencies.pth").write_text(sysconfig.get_path("purelib") + "\n")
    pip = [sys.executable, "-m", "pip", "--python", str(python)]
    proc = subprocess.run([*pip, "install", "--no-deps", "--quiet", str(wheel)],
                          capture_output=True, text=True)  # fmt: skip
    assert proc.returncode == 0, proc.stdout + proc.stderr
    home = root / "home"
    home.mkdir()
    env = {
        k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "CAMT_", "VIRTUAL_ENV"))
    }
    env.update(HOME=str(home), XDG_CACHE_HOME=str(home / ".cache"), MPLBACKEND="Agg",
               PATH=f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}")  # fmt: skip
    work = root / "work"
    work.mkdir()
    return {"python": python, "site": site, "env": env, "work": work, "home": home, "pip": pip}


def _camt(installed, *args, cwd=None, ok=True):
    proc = subprocess.run([str(installed["python"].parent / "camt"), *args],
                          cwd=cwd or installed["work"], env=installed["env"],
                          capture_output=True, text=True, timeout=600)  # fmt: skip
    if ok:
        assert proc.returncode == 0, f"camt {' '.join(args)}:\n{proc.stdout}{proc.stderr}"
    return proc


def test_the_wheel_has_one_import_root_and_carries_the_compiled_core(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    top = {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")}
    assert top == {"camt"}, top
    assert not top & OLD_TOP_LEVEL
    for shipped in ("camt/native/lib/libcamt_plant.so", "camt/native/lib/libcamt_controller.so",
                    "camt/fmus/build/CamtPlant.fmu", "camt/fmus/build/ShiftController.fmu",
                    "camt/fmus/build/CamtPlant-fmi3.fmu", "camt/scenarios/upshift_1_2.yaml",
                    "camt/plant/native/plant.c"):  # fmt: skip
        assert shipped in names, shipped
    assert "linux_x86_64" in wheel.name or "macosx" in wheel.name, wheel.name  # a platform wheel


def test_installed_package_imports_from_the_venv_and_its_requirements_hold(installed):
    proc = subprocess.run([str(installed["python"]), "-c", "import camt, camt.plant; "
                           "print(camt.__file__); print(camt.__version__)"],
                          cwd=installed["work"], env=installed["env"], capture_output=True,
                          text=True, check=True)  # fmt: skip
    path, version = proc.stdout.split()
    assert Path(path).is_relative_to(installed["site"]), path
    assert not Path(path).is_relative_to(REPO)
    for old in OLD_TOP_LEVEL:
        assert not (installed["site"] / old).exists(), old
    check = subprocess.run([*installed["pip"], "check"], capture_output=True, text=True)
    assert check.returncode == 0, check.stdout + check.stderr
    assert _camt(installed, "--version").stdout.startswith(f"camt-cosim {version} (")


def test_a_user_project_runs_from_a_folder_of_its_own(installed):
    project = installed["work"] / "my_project"
    _camt(installed, "init", str(project))
    assert {p.name for p in project.iterdir()} == {"upshift.yaml", "sweep.yaml", "README.md"}
    again = _camt(installed, "init", str(project), ok=False)
    assert again.returncode == 2 and "exists" in again.stderr

    run = _camt(installed, "run", "upshift.yaml", "--out", "out/upshift", "--quiet", cwd=project)
    out = project / "out" / "upshift"
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["shifts"][0]["completed"], run.stdout
    manifest = json.loads((out / "run.json").read_text())
    assert manifest["versions"]["camt-cosim"] != "0+unknown"
    for role in ("plant", "controller"):
        fmu = Path(manifest["fmus"][role]["path"])
        assert fmu.is_relative_to(installed["site"]), fmu  # the FMUs the wheel ships
        assert len(manifest["fmus"][role]["sha256"]) == 64
    # nothing compiled or built on first use: the core and the FMUs came with the wheel
    assert not (installed["home"] / ".cache" / "camt").exists()

    _camt(installed, "fmus", "--out", "fmus", cwd=project)
    check = _camt(installed, "check-fmu", "fmus/CamtPlant.fmu", "--role", "plant", cwd=project)
    assert "fits" in check.stdout
    _camt(installed, "check-fmu", "fmus/ShiftController.fmu", "--role", "controller", cwd=project)
    _camt(installed, "export-ssp", "upshift.yaml", "-o", "out/upshift.ssp", cwd=project)
    _camt(installed, "export-fmu", "upshift.yaml", "-o", "out/upshift_system.fmu", cwd=project)
    assert (project / "out" / "upshift.ssp").stat().st_size > 0

    _camt(installed, "sweep", "sweep.yaml", "--out", "out/sweep", "--workers", "2", "--quiet",
          cwd=project)  # fmt: skip
    rows = (project / "out" / "sweep" / "results.csv").read_text().splitlines()
    assert len(rows) == 1 + 4, rows
