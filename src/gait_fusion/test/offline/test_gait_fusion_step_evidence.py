"""What the swing into each contact shows of the legs (steps.with_evidence), against a family
walker's truth: a hole in every sensor's data is flagged "gap bridged" on exactly the steps
whose swing it covers; 0.2 s of a standing leg's observations taken from an object 1 m aside
make the trajectory implausibly fast there; the steps of an unbroken walk have neither.

Bounds.  The simulated shin (family member 'sharp', 1.2 m/s) swings at <= ~4 m/s and
accelerates at <= ~25 m/s^2 (bench_gait_events' family: <= 5.1 m/s and 30 m/s^2 at 1.7 m/s),
three unsynchronised 10 Hz sensors leave <= 0.1 s between observations of a visible leg, and
the validity bounds (7 m/s, 80 m/s^2, 0.35 s) are 2-3x those.  Dropping the scans that start
in a 0.6 s hole leaves the legs unobserved for at least its last 0.5 s (the scan before it
sweeps on for one period).  The smoothing spline follows a 1 m jump for 0.2 s at ~9 m/s and
~120 m/s^2; it follows a 0.6 m jump for 0.2 s at only ~5.4 m/s and ~73 m/s^2 (a limit of
these bounds: docs/gait_fusion.md).
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from gait_fusion.core.combination import LEFT, RIGHT
from gait_fusion.core.steps import swing_window
from gait_fusion.core.validity import PlausibleStep, step_problems
from gait_fusion.offline.pipeline import FusionConfig, detect_fused, detectors_for, fuse, gait_from_trajectories
from gait_fusion.report.steptable import step_table
from gait_fusion.testing.evaluation import sim_setup, true_stances
from lidar_driver.sim.raycast import simulate
from lidar_driver.sim.scene import preset
from lidar_driver.sim.truth import walker_events

pytestmark = pytest.mark.slow

B = PlausibleStep()
HOLE = 0.6
SCAN_PERIOD = 0.1
EVIDENCE = ("gap bridged", "implausible leg speed", "implausible leg acceleration")


@pytest.fixture(scope="module")
def walk():
    sc = preset("triangle", "walk", "normal", seed=0, walker="sharp")
    shared, to_ref = sim_setup(sc)
    stances = [s for s in true_stances(walker_events(sc.walker)[0], to_ref) if s.walking]
    return list(simulate(sc)), shared, stances


def _gait(scans, shared, edit=None):
    poses = {s: shared.pose_of(s) for s in shared.sensors}
    fused, _, _ = detect_fused(scans, detectors_for(shared), poses)
    if edit is not None:
        fused = edit(fused)
    cfg = FusionConfig()
    _, _, trajectories = fuse(fused, cfg)
    return gait_from_trajectories(trajectories, cfg.steps)


def _problems(steps) -> np.ndarray:
    return step_problems(step_table(steps).columns)


def _evidence_problem(why: str) -> bool:
    return why.startswith(EVIDENCE)


def test_an_unbroken_walk_has_no_evidence_problem(walk) -> None:
    scans, shared, _ = walk
    contacts, steps, _ = _gait(scans, shared)
    stepped = [(st, why) for st, why in zip(steps, _problems(steps)) if math.isfinite(st.step_time)]
    assert len(stepped) >= 6
    for st, why in stepped:   # (the first contact's swing starts from standing, legs unseen: no step)
        assert not _evidence_problem(why), (st.t, why)
        assert st.unseen_time <= 2 * SCAN_PERIOD, (st.t, st.unseen_time)
        assert 0.5 < st.peak_leg_speed < 0.7 * B.max_leg_speed and st.peak_leg_acceleration < B.max_leg_acceleration / 2


def test_a_hole_in_the_data_is_flagged_on_the_steps_whose_swing_it_covers(walk) -> None:
    scans, shared, stances = walk
    mid = stances[len(stances) // 2]
    a = mid.fc_t - 0.3                            # the hole covers this stance's landing swing and FC
    b = a + HOLE
    contacts, steps, _ = _gait([s for s in scans if not a <= s.stamp < b], shared)
    why = _problems(steps)
    covered = 0
    for k, st, w in zip(sorted(contacts, key=lambda c: c.t), steps, why):
        lo, hi = swing_window(k)
        if lo < b and hi > a + SCAN_PERIOD:       # the swing window overlaps the unobserved part
            covered += 1
            assert st.unseen_time >= HOLE - SCAN_PERIOD, (st.t, st.unseen_time)
            assert w == "" or _evidence_problem(w) or "implausible" in w, (st.t, w)
            assert w != "", (st.t, "a step bridged over the hole is used")
        elif (hi < a - SCAN_PERIOD or lo > b + SCAN_PERIOD) and math.isfinite(st.step_time):
            assert not _evidence_problem(w), (st.t, w)
            assert st.unseen_time <= 2 * SCAN_PERIOD
    assert covered >= 1


def test_observations_of_another_object_make_a_leg_implausibly_fast(walk) -> None:
    scans, shared, stances = walk
    mid = stances[len(stances) // 2]
    a, b = mid.fc_t + 0.1, mid.fc_t + 0.3         # 0.2 s of the standing leg's observations 1 m aside
    code = LEFT if mid.side == "left" else RIGHT

    def jump(fused):
        moved = (fused.side == code) & (fused.t >= a) & (fused.t < b)
        centre = fused.centre.copy()
        centre[moved, 1] += 1.0
        assert moved.sum() >= 2
        return replace(fused, centre=centre)

    contacts, steps, _ = _gait(scans, shared, jump)
    why = _problems(steps)
    flagged = [(st.t, w) for st, w in zip(steps, why) if w.startswith(("implausible leg speed",
                                                                        "implausible leg acceleration"))]
    assert flagged, [(st.t, st.peak_leg_speed, st.peak_leg_acceleration) for st in steps]
    for k, st, w in zip(sorted(contacts, key=lambda c: c.t), steps, why):
        lo, hi = swing_window(k)
        if (hi < a - 0.3 or lo > b + 0.3) and math.isfinite(st.step_time):   # beyond the spline's reach
            assert st.peak_leg_speed < 0.7 * B.max_leg_speed, (st.t, st.peak_leg_speed)
            assert not _evidence_problem(w)
    assert all(math.isfinite(st.peak_leg_speed) for st in steps)
