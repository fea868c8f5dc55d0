"""pytest plugin (`-p camt.orchestration.safety.pytest_exit`, set in pyproject.toml): keep pytest's
exit
status when Python-written (pythonfmu) FMU binaries were loaded in-process.

pythonfmu binaries loaded into a Python host were seen to corrupt the heap while the
interpreter finalizes ("corrupted double-linked list", exit 134) — sporadically, after every
test had passed and been reported. Once pytest is done, exit with its own status and skip
the interpreter's teardown (camt.orchestration.cosim.slaves.exit_process); results are unaffected.
With
only native FMUs loaded (the project's own), pytest exits through the normal teardown.
"""

from __future__ import annotations

_STATUS = 0


def pytest_sessionfinish(session, exitstatus):
    global _STATUS
    _STATUS = int(exitstatus)


def pytest_unconfigure(config):
    import sys

    slaves = sys.modules.get("camt.orchestration.cosim.slaves")
    if slaves is not None and slaves.python_fmus_were_loaded():
        slaves.exit_process(_STATUS)
