"""Where the project's files are, in a git checkout and in an installed wheel alike.

A checkout keeps the repository's layout (``src/plant``, ``fmus``, ``scenarios`` …) and
writes what it builds into the repository (``fmus/build/``, ``build/native/``), as the
Makefile's targets expect. An installed wheel carries, under ``camt/``, the C sources, the
compiled cores (``camt/native/lib/``), the two FMUs built at wheel-build time
(``camt/fmus/build/``) and the shipped scenarios (``camt/scenarios/``); whatever it must
build later goes to a user cache folder, never into site-packages.
"""

from __future__ import annotations

import os
from importlib.util import find_spec
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent


def package_dir(name: str) -> Path:
    """The folder of the subpackage `name` ("plant", "controller", "native", "fmus",
    "orchestration"), found through the import system (so the mapping of a checkout and the
    layout of a wheel give the same answer) without importing it."""
    spec = find_spec(f"camt.{name}")
    if spec is None or not spec.submodule_search_locations:
        raise ModuleNotFoundError(f"camt.{name} is not an installed package")
    return Path(next(iter(spec.submodule_search_locations))).resolve()


def checkout() -> Path | None:
    """The repository root when running from a checkout (editable install or a tree on
    sys.path), else None."""
    root = package_dir("orchestration").parent
    if (root / "pyproject.toml").is_file() and (root / "src" / "plant").is_dir():
        return root
    return None


def cache_dir() -> Path:
    """Where an installed package builds what it did not ship: ``$CAMT_CACHE``, else
    ``$XDG_CACHE_HOME/camt`` (default ``~/.cache/camt``)."""
    env = os.environ.get("CAMT_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "camt"


def build_dir() -> Path:
    """Root of what is compiled on first use: ``build/`` of a checkout, else the cache."""
    root = checkout()
    return root / "build" if root else cache_dir()


def fmu_dir() -> Path:
    """The folder of the project's default FMUs: ``fmus/build`` of a checkout (``make fmus``
    writes it; missing or stale FMUs are rebuilt there), else the FMUs the wheel ships."""
    return package_dir("fmus") / "build"


def scenarios_dir() -> Path:
    """The shipped scenarios: ``scenarios/`` of a checkout, ``camt/scenarios`` of a wheel."""
    root = checkout()
    return root / "scenarios" if root else PACKAGE / "scenarios"


def default_fmu_dir() -> Path:
    """Where the master finds CamtPlant.fmu and ShiftController.fmu when a scenario names
    none: :func:`fmu_dir`, except in an installed package whose shipped FMUs are missing
    (deleted, or a build without them): then the cache, where they are built on first use."""
    shipped = fmu_dir()
    if checkout() or (shipped / "CamtPlant.fmu").is_file():
        return shipped
    return cache_dir() / "fmus"
