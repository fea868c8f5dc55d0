"""The import layout (issue 20): the project is one import root, `camt`, and nothing imports
the old top-level names (`plant`, `controller`, `orchestration`, `fmus`, `camt_native`) that
an installed wheel does not have — in a checkout they would still resolve (the repository
root is on sys.path under pytest and `python -m`), so only this check catches a stray one."""

from __future__ import annotations

import ast
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
OLD_NAMES = {"plant", "controller", "orchestration", "fmus", "camt_native"}
#: scripts that run against the pure-Python reference tree of commit 46c2e2d (old layout)
REFERENCE_SCRIPTS = {"tests/golden/make_golden.py", "tests/plant/data/make_native_math_golden.py"}


def _python_files() -> list[str]:
    listed = subprocess.run(["git", "ls-files", "*.py"], cwd=REPO, capture_output=True,
                            text=True, check=True).stdout.split()  # fmt: skip
    return [f for f in listed if f not in REFERENCE_SCRIPTS and (REPO / f).is_file()]


def test_no_module_imports_an_old_top_level_name():
    offenders = []
    for name in _python_files():
        tree = ast.parse((REPO / name).read_text(), filename=name)
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                modules = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                modules = [node.module]
            else:
                continue
            offenders += [f"{name}:{node.lineno}: {m}" for m in modules
                          if m.split(".")[0] in OLD_NAMES]  # fmt: skip
    assert not offenders, "imports of the old layout:\n" + "\n".join(offenders)


def test_the_check_sees_an_old_import(tmp_path):
    """The walk above finds an import inside a function, where the old one was (the check
    is not vacuous)."""
    tree = ast.parse("def f():\n    from orchestration import slaves\n")
    found = [n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    assert found == ["orchestration"]
