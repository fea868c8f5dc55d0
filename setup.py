"""Wheel build hook: the compiled C cores and the two FMUs go into the wheel.

pyproject.toml holds the metadata and the package mapping; this file adds one step to
``build_py`` for a (non-editable) wheel: after the sources are copied into the build tree,
a child interpreter imports ``camt`` from that tree and

* compiles the plant and controller cores and the master's two C helpers (exchange,
  segment loop) into ``camt/native/lib/`` (what :func:`camt.native.build.library` and
  ``camt.orchestration.cosim.native.build_helper`` load in an installed package),
* builds CamtPlant.fmu and ShiftController.fmu (FMI 2.0) and their FMI 3.0 builds into
  ``camt/fmus/build/`` (what a scenario that names no FMU uses),

so that ``pip install`` gives a ``camt`` that runs without a compiler on first use and
without the repository. An editable install (``make setup``) skips it: a checkout compiles
on first use into ``build/`` and ``fmus/build/`` as before. The wheel is platform-specific
(it carries shared libraries), hence the binary distribution below.
"""

import os
import subprocess
import sys
import tempfile
from pathlib import Path

from setuptools import Distribution, setup
from setuptools.command.build_py import build_py

_BUILD_NATIVE = r"""
import shutil, sys
from pathlib import Path
from camt.native import build as core
from camt.fmus import build, build_fmi3
from camt.orchestration.cosim.native import build_helper
lib, fmus = Path(sys.argv[1]), Path(sys.argv[2])
lib.mkdir(parents=True, exist_ok=True)
for component in sorted(core.SOURCES):
    shutil.copy2(core.library(component), lib / f"libcamt_{component}.so")
for source, stem in (("fmu_exchange.c", "exchange"), ("segment_loop.c", "segment_loop")):
    shutil.copy2(build_helper.path(source, stem), lib / f"libcamt_{stem}.so")
for spec in build.SPECS:
    print("built", build.build(spec, fmus))
for fmu in build_fmi3.build_all(fmus, None):
    print("built", fmu)
"""


class BuildPyWithNative(build_py):
    """build_py, then the compiled cores and the FMUs into the build tree."""

    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):
            return
        tree = Path(self.build_lib).resolve()
        with tempfile.TemporaryDirectory(prefix="camt-wheel-") as cache:
            env = dict(os.environ, PYTHONPATH=str(tree), CAMT_CACHE=cache,
                       CAMT_NATIVE_BUILD=str(Path(cache) / "native"))  # fmt: skip
            subprocess.run(
                [sys.executable, "-c", _BUILD_NATIVE, str(tree / "camt" / "native" / "lib"),
                 str(tree / "camt" / "fmus" / "build")],
                check=True, env=env, cwd=cache,
            )  # fmt: skip


class BinaryDistribution(Distribution):
    """The wheel carries shared libraries: tag it for this platform, not py3-none-any."""

    def has_ext_modules(self):
        return True


setup(cmdclass={"build_py": BuildPyWithNative}, distclass=BinaryDistribution)
