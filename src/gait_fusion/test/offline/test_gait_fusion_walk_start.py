"""The first contact of a walk from standing, against the walker family's truth, through the
whole offline chain (ray-cast scans of three LiDARs, the detectors, fusion, contacts).

The family's first swing ends in a hover before heel strike (docs/gait_fusion.md: the ends),
so the rule's FC lies 0.28-0.31 s before the true one and the contact would be a false one
beside a missed stance.  The double support puts it right (core.double_support: the trailing
foot lifts one double support after the leading foot lands), also for a fast start whose
trailing landing the rule puts after the leading foot's FO, and for a leg whose spline starts
a little faster than ``rest_speed`` although it does not move (steps.rested).  Measured FC
errors of the first contact: 0.11 s (sharp fast), 0.16 s (double normal), late by the
trailing foot's lift estimate; the bound is the match window's 0.1 s slack plus the double
support's MIN_DOUBLE_SUPPORT and that lift's 0.06-0.1 s lag.

The trailing foot's first landing at fast speed: its swing from standing peaks slower than a
steady one and its deceleration merges with the loading response after FC, so the rule's FC
came 94-114 ms late (sharp, plateau, double at fast, 159268d); it is taken at its swing peak plus
the leading foot's next stance's peak-to-FC time (core.double_support), measured +6 / +20 / +16 ms.
The bound, 0.05 s: that stance's FC error (steady fast stances +11 +- 23 ms through this chain)
plus the two swings' difference in shape."""
from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import pytest

from gait_fusion.offline.pipeline import FusionConfig, run
from gait_fusion.testing.evaluation import match_stances, score_events, shipped_config, sim_setup, true_stances
from lidar_driver.sim.raycast import simulate
from lidar_driver.sim.scene import preset
from lidar_driver.sim.truth import walker_events

pytestmark = pytest.mark.slow


@lru_cache(maxsize=4)
def _walk(member: str, speed: str, layout: str = "triangle") -> tuple[list, list, list]:
    """(walking true stances, their spans, the offline steps) of a ray-cast walk (triangle or line)."""
    scen = preset(layout, "walk", speed, seed=0, walker=member)
    shared, to_ref = sim_setup(scen)
    falls, spans = walker_events(scen.walker)
    stances = [s for s in true_stances(falls, to_ref) if s.walking]
    return stances, spans, run(list(simulate(scen)), shared, FusionConfig()).steps


@pytest.mark.parametrize("member,speed", [("sharp", "fast"), ("double", "normal")])
def test_the_first_contact_of_a_walk_is_found_and_none_is_false(member, speed):
    stances, spans, steps = _walk(member, speed)
    score = score_events(steps, stances, spans)
    assert score.found == score.true_stances and score.false_in_bouts == 0, score
    pairs = {j: i for i, j in match_stances(steps, stances, 0.1).items()}
    first = min(range(len(stances)), key=lambda j: stances[j].fc_t)
    fc_error = steps[pairs[first]].foot_contact_t - stances[first].fc_t
    assert abs(fc_error) <= 0.2, fc_error


@pytest.mark.parametrize("member", ["sharp", "plateau", "double"])
def test_the_trailing_foots_first_landing_at_fast_speed(member):
    stances, _, steps = _walk(member, "fast")
    pairs = {j: i for i, j in match_stances(steps, stances, 0.1).items()}
    second = sorted(range(len(stances)), key=lambda j: stances[j].fc_t)[1]
    assert second in pairs, stances[second]
    fc_error = steps[pairs[second]].foot_contact_t - stances[second].fc_t
    assert abs(fc_error) <= 0.05, fc_error


@lru_cache(maxsize=3)
def _line_walk(member: str, speed: str) -> tuple[list, list, list]:
    """(every true stance, the spans, the offline steps) of a ray-cast line walk through the
    shipped config/line.yaml (walkway, noise), as bench_gait_events runs it; its scoring
    matches the estimates against every stance (a contact may go to the standing one before
    the walk)."""
    scen = preset("line", "walk", speed, seed=0, walker=member)
    _, to_ref = sim_setup(scen)
    shared = shipped_config(Path(__file__).resolve().parents[4] / "config" / "line.yaml",
                            ("lidar1", "lidar2", "lidar3"))
    falls, spans = walker_events(scen.walker)
    return true_stances(falls, to_ref), spans, run(list(simulate(scen)), shared, FusionConfig()).steps


@pytest.mark.parametrize("member,speed", [("sharp", "normal"), ("asymmetric", "slow"), ("shuffle", "slow")])
def test_the_first_landing_of_a_line_walk_seen_by_one_far_sensor(member, speed):
    """At the line's start only lidar2 sees the walker, 3-3.5 m away nearly along its line of
    sight, so the legs press into one cluster as the first swing passes the standing leg; the
    detector keeps the two-circle split's halves where the tracked pair's legs are predicted
    (SideClassifier.pair_near_person), the identities survive and the pair is confirmed as its
    second swing begins, so the backfill holds the standing legs before the first push-off.
    With the halves dropped until confirmation the identities swapped across the 0.2-0.5 s
    without candidates, the gait check's lateral order failed until its window had passed, the
    pair was confirmed 1.6-2.1 s after the first FC and the first stance was missed (its
    contact matched the standing stance before the walk, or none).  Bound as the triangle's
    first contact above (0.2 s)."""
    stances, spans, steps = _line_walk(member, speed)
    pairs = {j: i for i, j in match_stances(steps, stances, 0.1).items()}
    first = min((j for j, s in enumerate(stances) if s.walking), key=lambda j: stances[j].fc_t)
    assert first in pairs, stances[first]
    fc_error = steps[pairs[first]].foot_contact_t - stances[first].fc_t
    assert abs(fc_error) <= 0.2, fc_error
    assert score_events(steps, stances, spans).false_in_bouts == 0
