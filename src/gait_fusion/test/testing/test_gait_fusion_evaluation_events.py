"""The walkway-event scoring (testing.evaluation) against walkers whose truth is known exactly:
perfect estimates score zero, known perturbations score what they are, false and missed
contacts are counted where they fall."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from gait_fusion.testing.evaluation import (
    compare_events,
    contact_view,
    event_time,
    match_stances,
    score_events,
    true_stances,
)
from leg_detector.shared.frames import Pose2D
from lidar_driver.sim.gait_family import Route, family_walker

WALKER = family_walker("stop_mid", Route((0.0, 0.0), 0.3, 8.0), 1.2, seed=2)
FRAME = Pose2D(1.0, -2.0, 0.7)


def perfect(stances) -> list[dict]:
    return [{"side": s.side, "t": s.fc_t + 0.15, "foot_contact_t": s.fc_t, "foot_off_t": s.fo_t, "x": s.foot_x,
             "y": s.foot_y, "foot_x": s.foot_x, "foot_y": s.foot_y, "step_length": s.step_length}
            for s in stances if s.walking]


def test_true_stances_carry_the_walkway_steps_in_any_frame() -> None:
    st = true_stances(WALKER.footfalls(), FRAME)
    walkway = {round(s.t, 9): s.step_length for s in WALKER.steps()}
    mine = {round(s.fc_t, 9): s.step_length for s in st if s.walking}
    firsts = {t for t in mine if t not in walkway}
    assert walkway.keys() <= mine.keys() and len(firsts) == 2          # each bout's first contact: no step
    assert all(math.isnan(mine[t]) for t in firsts)
    for t, length in walkway.items():
        assert mine[t] == pytest.approx(length, abs=1e-9, nan_ok=True)
    heel = next(f for f in WALKER.footfalls() if math.isfinite(f.fc_t))
    assert (st[0].foot_x, st[0].foot_y) == pytest.approx(tuple(FRAME.apply(np.array([heel.foot_x, heel.foot_y]))))
    assert {s.bout for s in st if s.walking} == {0, 1}


def test_perfect_estimates_score_zero() -> None:
    st = true_stances(WALKER.footfalls(), FRAME)
    sc = score_events(perfect(st), st, WALKER.spans())
    assert sc.found == sc.true_stances == sum(s.walking for s in st)
    assert sc.false_in_bouts == sc.false_outside == 0
    assert sc.fc_rmse == 0.0 and sc.fo_rmse == 0.0 and sc.step_length_rmse == 0.0
    assert sc.fc_within == sc.fo_within == 1.0
    assert sc.distance_error == pytest.approx(0.0, abs=1e-12)
    assert sc.fo_count == sum(s.walking and math.isfinite(s.fo_t) for s in st)


def test_known_errors_are_measured() -> None:
    st = true_stances(WALKER.footfalls(), FRAME)
    est = perfect(st)
    late = [{**e, "foot_contact_t": e["foot_contact_t"] + 0.02, "step_length": e["step_length"] + 0.005} for e in est]
    sc = score_events(late, st, WALKER.spans())
    assert sc.fc_rmse == pytest.approx(0.02, abs=1e-9) and sc.step_length_rmse == pytest.approx(0.005, abs=1e-9)
    # every other FC 30 ms late: half of them within the 25 ms bound, the FOs all
    odd = [{**e, "foot_contact_t": e["foot_contact_t"] + 0.03 * (k % 2)} for k, e in enumerate(est)]
    sc = score_events(odd, st, WALKER.spans())
    assert sc.fc_within == pytest.approx(sum(k % 2 == 0 for k in range(len(est))) / len(est)) and sc.fo_within == 1.0
    pause = WALKER.spans()[2]
    extra = est[:3] + [dict(est[3])] + est[3:] + [{**est[0], "t": (pause.t_begin + pause.t_end) / 2,
                                                    "foot_contact_t": (pause.t_begin + pause.t_end) / 2}]
    sc = score_events(extra[:-1] + extra[-1:], st, WALKER.spans())
    # the duplicate is false inside a bout, the contact while standing false outside
    assert (sc.found, sc.false_in_bouts, sc.false_outside) == (len(est), 1, 1)
    sc = score_events(est[1:], st, WALKER.spans())
    assert sc.found == len(est) - 1 and sc.false_in_bouts == 0
    # stretched footprints: the walking distance error is the stretch of the matched span
    stretched = [{**e, "foot_x": 1.01 * e["foot_x"], "foot_y": 1.01 * e["foot_y"]} for e in est]
    assert score_events(stretched, st, WALKER.spans()).distance_error > 0.01


def test_contact_view_and_matching_by_contact_time() -> None:
    st = true_stances(WALKER.footfalls(), FRAME)
    est = perfect(st)
    view = contact_view(est)
    assert all("foot_contact_t" not in v for v in view) and event_time(view[0]) == est[0]["t"]
    sc = score_events(view, st, WALKER.spans())
    assert sc.found == len(est) and sc.fc_rmse == pytest.approx(0.15, abs=1e-9) and sc.fo_count == 0
    # an FC estimate far off is still that stance's when its contact time lies in the stance
    off = [{**est[0], "foot_contact_t": est[0]["foot_contact_t"] - 0.3}]
    assert match_stances(off, st) == {0: next(j for j, s in enumerate(st) if s.walking)}


def test_compare_events_pairs_and_measures() -> None:
    st = true_stances(WALKER.footfalls(), FRAME)
    a = perfect(st)
    agree = compare_events(a, a)
    assert (agree.paired, agree.only_first, agree.only_second, agree.max_dt) == (len(a), 0, 0, 0.0)
    b = [dict(e) for e in a[1:]]
    b[2] = {**b[2], "foot_contact_t": b[2]["foot_contact_t"] + 0.004, "x": b[2]["x"] + 0.003}
    agree = compare_events(a, b)
    assert (agree.paired, agree.only_first, agree.only_second) == (len(a) - 1, 1, 0)
    assert agree.max_dt == pytest.approx(0.004, abs=1e-9) and agree.max_position == pytest.approx(0.003, abs=1e-9)
    assert agree.max_fo_dt == 0.0 and agree.labels_differ == 0
    b[3] = {**b[3], "foot_off_t": b[3]["foot_off_t"] - 0.006, "bout": b[3].get("bout", 0) + 1}
    agree = compare_events(a, b)
    assert agree.max_fo_dt == pytest.approx(0.006, abs=1e-9) and agree.labels_differ == 1
    b[4] = {**b[4], "foot_off_t": float("nan")}
    assert compare_events(a, b).max_fo_dt == float("inf")


def test_classic_walker_scores_against_its_contacts() -> None:
    from lidar_driver.sim.scene import preset
    from lidar_driver.sim.truth import walker_events

    scen = preset("triangle", "walk", "normal", seed=1)
    falls, spans = walker_events(scen.walker)
    st = true_stances(falls, Pose2D(), "min_speed_t")
    assert all(s.fc_t == pytest.approx(c.t) for s, c in zip([s for s in st if s.walking], scen.walker.contacts()))
    est = [{"side": c.side, "t": c.t, "x": c.x, "y": c.y, "step_length": s.step_length}
           for c, s in zip(scen.walker.contacts(), [replace(s) for s in st if s.walking])]
    sc = score_events(est, st, spans)
    assert sc.found == len(scen.walker.contacts()) and sc.fc_rmse == 0.0 and sc.false_in_bouts == 0


def test_stances_out_of_reach_are_not_counted() -> None:
    from gait_fusion.testing.evaluation import within_reach

    st = true_stances(WALKER.footfalls(), FRAME)
    start = FRAME.apply(np.array([0.0, 0.0]))
    near = within_reach(st, start[None, :], 3.0)
    expected = [bool(np.hypot(s.foot_x - start[0], s.foot_y - start[1]) <= 3.0) for s in st]
    assert [s.seen for s in near] == expected and 0 < sum(expected) < len(st)
    sc = score_events(perfect(st), near, WALKER.spans())
    # the estimates of stances out of reach match those stances: neither found nor false
    assert sc.true_stances == sum(s.walking for s in near) == sc.found
    assert sc.false_in_bouts == sc.false_outside == 0 and sc.other == len(perfect(st)) - sc.found
