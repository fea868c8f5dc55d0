"""Smoke test of `make paper`'s code (camt.orchestration.studies.paper) on a tiny, shortened
subset."""

from __future__ import annotations

import pytest
from paper_runs import single_upshift_yaml

from camt.orchestration.studies import paper


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """Two release durations and two speed-phase durations, one 1→2 upshift each, named as
    the study names them, through the report on the monolithic backend."""
    tmp = tmp_path_factory.mktemp("paper_report")
    specs = {
        "paper_release_20ms": (0.02, 0.2, 0.02),
        "paper_release_400ms": (0.4, 0.2, 0.4),
        "paper_speedphase_50ms": (0.2, 0.05, 0.2),
        "paper_speedphase_200ms": (0.2, 0.2, 0.2),
    }
    paths = []
    for name, (rel, spd, rei) in specs.items():
        p = tmp / f"{name}.yaml"
        p.write_text(single_upshift_yaml(name, rel, spd, rei))
        paths.append(p)
    out = tmp / "report"
    code, runs = paper.build_report(paths, out, backend="monolithic")
    return code, runs, out


def test_the_report_is_written(report):
    code, runs, out = report
    assert code == 0
    assert [r.kind for r in runs] == ["release", "release", "speed", "speed"]
    text = (out / "README.md").read_text()
    for name in ("paper_release_20ms", "paper_speedphase_50ms"):
        assert f"### {name}" in text
        assert (out / f"{name}.png").stat().st_size > 10_000
        assert (out / "runs" / name / "metrics.json").exists()
    assert (out / "comparison.png").stat().st_size > 10_000
    for heading in ("### 1.", "### 2.", "### 3.", "Table 1", "PHYSICS.md §4"):
        assert heading in text
    # the metrics tables carry the measured numbers
    s = runs[0].shifts[0]
    assert f"| {s['peak_jerk']:.1f} |" in text


def test_the_report_checks_the_invariants_it_can(report):
    _, runs, _ = report
    found = {c.name.split()[0]: c for c in paper.checks(runs)}
    assert found["11"].ok is True  # 20 ms vs 400 ms release
    assert found["12"].ok is True  # 50 ms vs 200 ms speed phase
    assert found["10"].ok is True  # the 400 ms release
    assert found["13"].ok is None  # no t_D = 0.4 s figure run in this subset
    assert found["14"].ok is True  # the t_D = 0.2 s speed-phase run


def test_a_broken_trend_is_reported_as_not_holding(report):
    """The checks can fail: swap the release runs' jerks and invariant 11 must not hold."""
    import dataclasses

    _, runs, _ = report
    fast, slow = runs[0], runs[1]
    swapped = [
        dataclasses.replace(fast, shifts=slow.shifts),
        dataclasses.replace(slow, shifts=fast.shifts),
        *runs[2:],
    ]
    found = {c.name.split()[0]: c for c in paper.checks(swapped)}
    assert found["11"].ok is False
    assert "does not hold" in paper._verdict(found["11"])
