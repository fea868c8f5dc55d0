"""PHYSICS.md §6 invariants 10–14 (the paper's findings) and the synchronizer friction energy
of a speed-synchronized engagement (the paper's conclusion 3), on this model."""

from __future__ import annotations

import itertools

import pytest

from camt.orchestration.studies.paper import (
    slow_release_jerk,
    sync_energy_bound,
    unsynchronized_energy,
)


def only_shift(metrics: dict) -> dict:
    (s,) = metrics["shifts"]
    assert (s["from_gear"], s["to_gear"], s["completed"], s["fault"]) == (1, 2, True, False)
    return s


def test_peak_jerk_strictly_decreases_as_release_and_reinstatement_grow(runs):
    """Invariant 11 / conclusion 1: only t_release = t_reinstate varied, t_speed = 0.2 s."""
    jerks = [
        only_shift(runs.file(f"paper_release_{ms}ms")[0])["peak_jerk"] for ms in (20, 200, 400)
    ]
    assert all(b < a for a, b in itertools.pairwise(jerks)), jerks
    # and not by a hair: the paper's point is a large effect (measured 109 / 67.4 / 31.5).
    # From 200 to 400 ms the peak halves with 1/t_D (invariant 10); at 20 ms the release is
    # shorter than the shuffle period and the peak is the damped ringing's (the anti-jerk's:
    # 179 without it), no longer ~1/t_D, so the first step is the smaller one
    assert jerks[0] > 1.5 * jerks[1] and jerks[1] > 2 * jerks[2], jerks


def test_speed_phase_duration_moves_only_the_shift_time(runs):
    """Invariant 12 / conclusion 2: only t_speed varied (50 / 200 / 400 ms). The shift time is
    taken net of the engagement teeth's alignment (second bump and blocking: 0 to 60 ms here,
    set by where the teeth happen to meet, PHYSICS.md §7), which the speed phase does not
    control; the alignment is reported, not hidden: it is part of the duration."""
    from camt.orchestration.studies.paper import net_duration

    shifts = {ms: only_shift(runs.file(f"paper_speedphase_{ms}ms")[0]) for ms in (50, 200, 400)}
    ref = shifts[200]
    for ms, s in shifts.items():
        assert s["stages"]["speed_sync"] == pytest.approx(ms / 1e3, abs=5e-3)  # really varied
        assert abs(s["peak_jerk"] / ref["peak_jerk"] - 1) < 0.01, (ms, s["peak_jerk"])
        moved = net_duration(s) - net_duration(ref)
        assert abs(moved - (ms - 200) / 1e3) <= 0.020, (ms, moved)
        assert s["duration"] >= net_duration(s)


def test_speed_phase_files_differ_only_in_t_speed():
    """The controlled experiment is controlled: the three files are the same but for t_speed
    (and their names)."""
    from paper_runs import SCENARIOS

    from camt.orchestration.scenario.language import load

    loaded = [load(SCENARIOS / f"paper_speedphase_{ms}ms.yaml") for ms in (50, 200, 400)]
    assert [s.controller.parameters["t_speed"] for s in loaded] == [0.05, 0.2, 0.4]
    for s in loaded:
        assert s.controller.parameters["t_release"] == s.controller.parameters["t_reinstate"] == 0.2
        assert (s.initial_gear, s.initial_speed, s.torque_demand) == (1, 10.0, 200.0)
    loaded = [load(SCENARIOS / f"paper_release_{ms}ms.yaml") for ms in (20, 200, 400)]
    assert [s.controller.parameters["t_release"] for s in loaded] == [0.02, 0.2, 0.4]
    for s in loaded:
        p = s.controller.parameters
        assert p["t_release"] == p["t_reinstate"] and p["t_speed"] == 0.2
        assert (s.initial_gear, s.initial_speed, s.torque_demand) == (1, 10.0, 200.0)


def test_upshift_at_td_400ms_has_the_papers_jerk_magnitude(runs):
    """Invariant 13: 1→2 upshift at 200 N·m, t_D = 0.4 s: peak jerk 15–60 m/s³ (paper ≈ 30)."""
    s = only_shift(runs.upshift(0.4, 0.4, 0.4)[0])
    assert 15.0 <= s["peak_jerk"] <= 60.0, s["peak_jerk"]


def test_slow_release_peak_jerk_matches_the_rigid_estimate_at_td_400ms(runs):
    """Invariant 10: peak jerk within −5 % / +30 % of 2.17·T0·i_A/(t_D r_t M_eff).
    Measured: 31.5 vs 28.0 m/s³ (+12.5 %)."""
    metrics, params = runs.upshift(0.4, 0.4, 0.4)
    s = only_shift(metrics)
    predicted = slow_release_jerk(params, 1, 0.4, 200.0)
    assert predicted == pytest.approx(27.97, abs=0.05)  # the formula, by hand from §4
    assert -0.05 <= s["peak_jerk"] / predicted - 1 <= 0.30, (s["peak_jerk"], predicted)


def test_every_shift_at_td_200ms_completes_in_under_a_second(runs):
    """Invariant 14 on the full Figure 5 sequence (1→2→3→4→3→2→1)."""
    metrics, _ = runs.file("paper_fig5_td200")
    shifts = metrics["shifts"]
    pairs = [(s["from_gear"], s["to_gear"]) for s in shifts]
    assert pairs == [(1, 2), (2, 3), (3, 4), (4, 3), (3, 2), (2, 1)]
    for s in shifts:
        assert s["completed"] and not s["fault"]
        assert s["duration"] < 1.0, s


def test_speed_synchronized_engagement_leaves_little_cone_friction_work(runs):
    """Conclusion 3: the motor's speed loop ends stage 3 with the slip in its window around
    the engagement slip s* (engage_slip = 2 rad/s: (0, 4) rad/s), so the cone removes at most
    that slip from the motor side: ≤ ½(J1+J2)·(|s*| + w)² = 0.48 J, against hundreds of J for
    the whole speed change."""
    for stem in ("paper_fig6_td20", "paper_release_20ms", "paper_speedphase_50ms"):
        metrics, params = runs.file(stem)
        bound = sync_energy_bound(params)
        assert bound == pytest.approx(0.5 * (params.J1 + params.J2) * 4.0**2)
        for s in metrics["shifts"]:
            assert 0.0 <= s["sync_friction_energy"] <= bound, (stem, s)
    # the comparison the bound is made against: a 1→2 upshift at 10 m/s without speed control
    s = dict(only_shift(runs.file("paper_release_20ms")[0]), _wheel_speed=10.0 / 0.3)
    assert unsynchronized_energy(params, s) > 100.0
