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

import pytest

from gait_fusion.offline.pipeline import FusionConfig, run
from gait_fusion.testing.evaluation import match_stances, score_events, sim_setup, true_stances
from lidar_driver.sim.raycast import simulate
from lidar_driver.sim.scene import preset
from lidar_driver.sim.truth import walker_events

pytestmark = pytest.mark.slow


@lru_cache(maxsize=4)
def _walk(member: str, speed: str) -> tuple[list, list, list]:
    """(walking true stances, their spans, the offline steps) of a ray-cast triangle walk."""
    scen = preset("triangle", "walk", speed, seed=0, walker=member)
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
