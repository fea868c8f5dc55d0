"""A run never uses a stale packed copy of the project's FMUs: the default ones and the ones a
scenario names by their path in the build folder (the FMI 3.0 scenarios) are rebuilt when
older than their sources (runner.ensure_default_fmus)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from camt.orchestration.running import runner
from camt.orchestration.scenario.language import load

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def builds(monkeypatch):
    calls = []
    monkeypatch.setattr(runner, "_stale", lambda fmus: True)  # as if a source changed
    monkeypatch.setattr(runner, "_build_default_fmus", lambda folder, quiet: calls.append("fmi2"))
    monkeypatch.setattr(runner, "_build_fmi3_fmus", lambda folder, quiet: calls.append("fmi3"))
    return calls


def _named(fmus: tuple[Path, Path]):
    """scenarios/upshift_1_2.yaml with its plant and controller FMUs named by path (they need
    not exist: load() checks a named file, the staleness check only compares paths)."""
    s = load(ROOT / "scenarios" / "upshift_1_2.yaml")
    plant = dataclasses.replace(s.plant, fmu=fmus[0], default_fmu=False)
    ctl = dataclasses.replace(s.controller, fmu=fmus[1], default_fmu=False)
    return dataclasses.replace(s, plant=plant, controller=ctl)


def test_a_scenario_naming_the_fmi3_builds_rebuilds_them(builds):
    folder = runner.DEFAULT_FMUS["plant"].parent  # as scenarios/fmi3/*.yaml name them
    runner.ensure_default_fmus(_named(tuple(folder / n for n in runner.FMI3_NAMES)), True)
    assert builds == ["fmi3"]


def test_the_default_fmus_are_rebuilt_for_a_scenario_that_uses_them(builds):
    runner.ensure_default_fmus(load(ROOT / "scenarios" / "upshift_1_2.yaml"), True)
    assert builds == ["fmi2"]


def test_a_third_partys_fmu_is_never_rebuilt(builds):
    elsewhere = ROOT / "tests" / "interop" / "third_party"
    runner.ensure_default_fmus(_named((elsewhere / "Rigid.fmu", elsewhere / "Open.fmu")), True)
    assert builds == []
