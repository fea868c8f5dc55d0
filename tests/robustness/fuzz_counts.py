"""The fuzz modules' case count: each module counts its cases in a Counter and prints one
line at its end (the figure `make fuzz` reports), with whether any of its tests failed."""

from __future__ import annotations

from collections import Counter
from pathlib import Path


def report_cases(request, cases: Counter, module_file: str):
    """Generator body of a module-scoped autouse fixture: yield, then print the count."""
    failed_before = request.session.testsfailed
    yield
    failed = request.session.testsfailed - failed_before
    total = sum(v for k, v in cases.items() if k.endswith(":cases"))
    details = ", ".join(f"{k} {v}" for k, v in sorted(cases.items()))
    outcome = "no unexpected exception" if not failed else f"{failed} FAILED tests"
    line = f"{Path(module_file).name}: {total} fuzz cases, {outcome} ({details})"
    reporter = request.config.pluginmanager.get_plugin("terminalreporter")
    capture = request.config.pluginmanager.get_plugin("capturemanager")
    if reporter is not None and capture is not None:
        with capture.global_and_fixture_disabled():
            reporter.write_line("\n" + line)
