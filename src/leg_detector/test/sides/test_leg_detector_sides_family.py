"""Sides and publication of the live detectors (LegDetector fed scan by scan, one
per sensor) against the walker family's truth (lidar_driver.sim.gait_family):
a pivot turn (the shins swap places, the legs keep their identity), a stop in
mid-pass and standing.  Each published centre is matched to the true shin
within MATCH of it; its topic must be that shin's anatomical side."""
import numpy as np

from leg_detector.detection.detector import DetectorConfig, LegDetector
from lidar_driver.sim.raycast import simulate
from lidar_driver.sim.scene import preset

MATCH = 0.05
"""m: 10 x the centre's standard deviation at these ranges (paper noise: ~2-3 mm), half a
leg separation: a published centre this far from both shins is not a leg."""


def _published(member: str, **options):
    """(t, topic side, true leg index, activity label, confidence) of everything published."""
    scen = preset("triangle", "walk", "normal", 0, walker=member, walker_options=options or None)
    dets = {s.name: LegDetector(DetectorConfig(sensor=s.name)) for s in scen.sensors}
    spans = scen.walker.spans()
    rows = []
    for scan in simulate(scen):
        sensor = scen.sensor(scan.frame_id)
        c, s = np.cos(sensor.yaw), np.sin(sensor.yaw)
        for side, o in dets[scan.frame_id].detect(scan).publications():
            world = np.array(o.centre) @ np.array([[c, s], [-s, c]]) + [sensor.x, sensor.y]
            pos = scen.walker.positions(np.array([o.t]))
            d = [float(np.hypot(*(world - pos[leg][0]))) for leg in ("left", "right")]
            leg = int(np.argmin(d))
            label = next((sp.label for sp in spans if sp.t_begin <= o.t < sp.t_end), "stand")
            rows.append((o.t - scen.t0, side, leg if d[leg] < MATCH else -1, label, o.side_confidence))
    return rows, spans, scen.t0


def _right(rows):
    legs = [r for r in rows if r[2] >= 0]
    return sum(r[1] == ("left", "right")[r[2]] for r in legs), len(legs)


def test_pivot_turn_keeps_identities_while_standing_and_turning() -> None:
    """Pass, stand, 180 deg pivot on both feet (the shins swap places), stand, pass back:
    the legs published while standing or pivoting after the first walk are on their own
    (anatomical) side, and nearly all walking ones."""
    rows, spans, t0 = _published("pivot_turn")
    first_walk_end = next(sp.t_end for sp in spans if sp.label == "walk") - t0
    after = [r for r in rows if r[3] in ("stand", "turn") and r[0] > first_walk_end]
    right, n = _right(after)
    assert n > 30 and right >= 0.97 * n, (right, n)
    right, n = _right([r for r in rows if r[3] == "walk"])
    assert n > 300 and right >= 0.99 * n, (right, n)


def test_pivot_turn_walking_sides_meet_the_target() -> None:
    """>= 99.5 % of the walking observations on the right side, the first steps after the
    pivot included (the association's doubt carried into the belief, the sides
    re-established by the new direction when the walk resumes)."""
    rows, _, _ = _published("pivot_turn")
    right, n = _right([r for r in rows if r[3] == "walk"])
    assert right >= 0.995 * n, (right, n)


def test_stop_in_mid_pass_keeps_sides() -> None:
    """Walk, stand 2 s, walk on: the standing legs are published with the side from the
    walk (the identities hold through zero velocity), and every walking one."""
    rows, spans, t0 = _published("stop_mid")
    walks = [sp for sp in spans if sp.label == "walk"]
    pause = [r for r in rows if walks[0].t_end - t0 < r[0] < walks[1].t_begin - t0 and r[2] >= 0]
    right, n = _right(pause)
    assert n > 40 and right == n, (right, n)
    right, n = _right([r for r in rows if r[3] == "walk"])
    assert n > 200 and right == n, (right, n)


def test_standing_legs_keep_the_walks_confidence() -> None:
    """Standing legs keep the side's confidence from the last walk (min_confidence 0.9):
    at zero velocity the stance component of the continuity keeps the identities apart."""
    rows, spans, t0 = _published("stop_mid")
    walks = [sp for sp in spans if sp.label == "walk"]
    pause = [r for r in rows if walks[0].t_end - t0 < r[0] < walks[1].t_begin - t0 and r[2] >= 0]
    assert np.median([r[4] for r in pause]) >= 0.9


def test_a_walker_who_only_stands_is_not_published_as_sides() -> None:
    """A pair that never walked is indistinguishable from furniture: nothing is published
    on a side topic (the limit docs/leg_detector.md states)."""
    rows, _, _ = _published("standing", duration=4.0)
    assert not rows


def test_stepping_turn_sides() -> None:
    """Small steps through a 180 deg turn, then the pass back: every walking side right,
    nearly every standing or turning one after the first walk."""
    rows, spans, t0 = _published("stepping_turn")
    right, n = _right([r for r in rows if r[3] == "walk"])
    assert n > 300 and right == n, (right, n)
    first_walk_end = next(sp.t_end for sp in spans if sp.label == "walk") - t0
    right, n = _right([r for r in rows if r[3] in ("stand", "turn") and r[0] > first_walk_end])
    assert n >= 20 and right >= 0.95 * n, (right, n)


def _standing_coverage(rows, spans, t0, bin_s: float = 0.1) -> list[tuple[float, float, int]]:
    """Per standing span after the first walk: the share of its ``bin_s`` bins in which
    each leg was published on its own side (by any sensor), and how many standing legs
    were published on the other side."""
    first_walk_end = next(sp.t_end for sp in spans if sp.label == "walk") - t0
    out = []
    for sp in spans:
        a, b = sp.t_begin - t0, sp.t_end - t0
        if sp.label != "stand" or a < first_walk_end - 1e-6:
            continue
        bins = np.arange(a, b, bin_s)
        share = []
        for leg, side in enumerate(("left", "right")):
            ts = np.array([r[0] for r in rows if r[2] == leg and r[1] == side and a <= r[0] < b])
            share.append(float(np.mean([np.any((ts >= x) & (ts < x + bin_s)) for x in bins])))
        wrong = sum(1 for r in rows if a <= r[0] < b and r[2] >= 0 and r[1] != ("left", "right")[r[2]])
        out.append((share[0], share[1], wrong))
    return out


def test_a_walker_standing_after_walking_is_published() -> None:
    """The legs pressed together while the walker stands after a pass (one cluster without
    a range notch: the split of two circles near the tracked legs, clustering.split_model)
    are published through the stand on their sides: the end of a walk and the stands of a
    pivot turn (measured 100 % of the 0.1 s bins, 0.93 in the stand after the turn; without
    the split 0 % in three of the four stands)."""
    for member in ("sharp", "pivot_turn"):
        rows, spans, t0 = _published(member)
        stands = _standing_coverage(rows, spans, t0)
        assert stands, member
        for left, right, wrong in stands:
            assert left >= 0.9 and right >= 0.9 and wrong == 0, (member, stands)
