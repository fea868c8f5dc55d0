"""The environment a non-Python FMI host needs to run Python-written (pythonfmu) FMUs.

The project's own two FMUs are native C and need none of this; third parties' pythonfmu
FMUs, the template of ``templates/python_controller`` and the fault-injection FMU of the
tests do.

A pythonfmu FMU embeds no interpreter: its binary links against libpython and imports the
FMU's Python code, numpy and scipy at instantiation. A Python host (fmpy, ecospy,
libcosimpy) already has all of that loaded; a native host (the `ecos` CLI, an FMU checker, a
commercial tool) crashes unless

* libpython is preloaded (LD_PRELOAD), because the FMU binary does not link it itself;
* PYTHONHOME names the installation whose standard library to use;
* PYTHONPATH holds the site-packages with numpy and scipy (this project's .venv).
"""

from __future__ import annotations

import os
import shlex
import site
import sys
import sysconfig


def fmu_environment() -> dict[str, str]:
    """Variable → value for running the FMUs in a non-Python host with this interpreter."""
    libdir = sysconfig.get_config_var("LIBDIR")
    library = sysconfig.get_config_var("LDLIBRARY")
    libpython = os.path.join(libdir, library)
    if not os.path.exists(libpython) or not library.endswith(".so"):
        raise RuntimeError(
            f"this Python has no shared libpython ({libpython}); pythonfmu FMUs need one "
            "(build Python with --enable-shared)"
        )
    paths = [p for p in site.getsitepackages() if os.path.isdir(p)]
    return {
        "LD_PRELOAD": libpython,
        "PYTHONHOME": sys.base_prefix,
        "PYTHONPATH": os.pathsep.join(paths),
    }


def render(env: dict[str, str], fmt: str = "sh") -> str:
    """`export NAME=value` lines (sh) or NAME=value lines (env file)."""
    if fmt == "sh":
        return "\n".join(f"export {k}={shlex.quote(v)}" for k, v in env.items())
    return "\n".join(f"{k}={v}" for k, v in env.items())
