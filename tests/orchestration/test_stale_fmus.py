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


def test_a_scenario_naming_the_fmi3_builds_rebuilds_them(builds):
    runner.ensure_default_fmus(load(ROOT / "scenarios" / "fmi3" / "upshift_1_2_align.yaml"), True)
    assert builds == ["fmi3"]


def test_the_default_fmus_are_rebuilt_for_a_scenario_that_uses_them(builds):
    runner.ensure_default_fmus(load(ROOT / "scenarios" / "upshift_1_2.yaml"), True)
    assert builds == ["fmi2"]


def test_a_third_partys_fmu_is_never_rebuilt(builds):
    s = load(ROOT / "scenarios" / "upshift_1_2.yaml")
    elsewhere = ROOT / "tests" / "interop" / "third_party"
    plant = dataclasses.replace(s.plant, fmu=elsewhere / "Rigid.fmu", default_fmu=False)
    ctl = dataclasses.replace(s.controller, fmu=elsewhere / "Open.fmu", default_fmu=False)
    runner.ensure_default_fmus(dataclasses.replace(s, plant=plant, controller=ctl), True)
    assert builds == []
