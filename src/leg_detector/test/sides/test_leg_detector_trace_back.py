"""A new person's legs followed back through the scans before its track began
(sides.trace_back, LegDetector._backfill): analytic candidate lists, and the walker
family's first step under realistic sensor effects against the simulator's truth."""
import numpy as np
import pytest

from leg_detector.detection.detector import DetectorConfig, LegDetector
from leg_detector.sides.trace_back import MAX_SHIN_SPEED, TRACE_GATE, trace_back
from lidar_driver.sim.effects import parse_effects
from lidar_driver.sim.raycast import simulate
from lidar_driver.sim.scene import preset

MATCH = 0.05
"""m: a published centre this far from both true shins is not a leg (as test_leg_detector_sides_family)."""


def test_a_swing_leaving_a_standing_leg_is_followed_to_where_they_part():
    """Scans 0.1 s apart, newest first: the swing leg 0.1 m per scan back toward the
    standing one, then one cluster where both stand (the nearer leg, the standing one,
    takes it and the swing leg's trace ends there)."""
    legs = [(1.30, 0.0), (1.00, 0.0)]
    earlier = [(0.9, [(1.20, 0.0), (1.00, 0.0)]), (0.8, [(1.10, 0.01), (1.00, 0.0)]),
               (0.7, [(1.00, 0.0)]), (0.6, [(1.00, 0.0), (3.0, 2.0)])]
    assert trace_back(legs, 1.0, earlier) == [[0, 1], [0, 1], [None, 0], [None, 0]]


def test_a_leg_unseen_in_a_scan_ends_its_trace():
    """No bridging: a scan without the leg ends it, though the leg is back before; a
    candidate beyond the gate (clutter 0.6 m away after 0.1 s) is not the leg."""
    reach = TRACE_GATE + MAX_SHIN_SPEED * 0.1
    legs = [(1.0, 0.0)]
    earlier = [(0.9, [(1.0 + reach + 0.01, 0.0)]), (0.8, [(1.0, 0.0)])]
    assert trace_back(legs, 1.0, earlier) == []
    assert trace_back(legs, 1.0, [(0.9, [(1.0 + reach - 0.01, 0.0)])]) == [[0]]


def test_two_legs_never_take_one_candidate():
    legs = [(1.0, 0.0), (1.02, 0.0)]
    assert trace_back(legs, 1.0, [(0.9, [(1.01, 0.0)])]) == [[0, None]]


def _first_published(sensor_name: str):
    """(first published time of each true leg, centres of the first 3 s off their true shin
    or side) of one detector on the sharp walker (normal speed, triangle) under realistic
    sensor effects."""
    scen = preset("triangle", "walk", "normal", 0, walker="sharp").with_effects(parse_effects("realistic", []))
    sensor = scen.sensor(sensor_name)
    det = LegDetector(DetectorConfig(sensor=sensor_name))
    c, s = np.cos(sensor.yaw), np.sin(sensor.yaw)
    first = {"left": np.inf, "right": np.inf}
    wrong = 0
    for scan in simulate(scen):
        if scan.frame_id != sensor_name:
            continue
        for side, o in det.detect(scan).publications():
            world = np.array(o.centre) @ np.array([[c, s], [-s, c]]) + [sensor.x, sensor.y]
            pos = scen.walker.positions(np.array([o.t]))
            d = {leg: float(np.hypot(*(world - pos[leg][0]))) for leg in ("left", "right")}
            if d[side] > MATCH and o.t - scen.t0 < 3.0:
                wrong += 1
            first[side] = min(first[side], o.t - scen.t0)
    return first, wrong, scen


def test_the_first_step_from_standing_is_published():
    """lidar2 sees the standing pair as one cluster until the first swing parts it (at
    1.84 s); a standing leg is clutter to the side classifier (sides.clutter), so the
    person is picked only when the second leg moves, and without the trace back the
    first legs published are those of 2.3 s, the first swing's last 0.13 s (its FC 2.43
    s).  Traced back, both legs are published from 2.1 s (the scan of 2.04 s: lidar2
    finds no candidate in the scan before it, and a trace never bridges a scan without
    its leg), every centre of the first 3 s on its own (anatomical) side's shin (one at
    6.1 s is on the wrong side with or without the trace).  FC of the walk's first
    stance: test_gait_fusion_initiation."""
    first, wrong, scen = _first_published("lidar2")
    fc = min(f.fc_t for f in scen.walker.footfalls() if f.bout >= 0) - scen.t0
    assert fc - first["right"] >= 0.3, (first, fc)    # the first swing's last 0.3 s at least
    assert abs(first["left"] - first["right"]) < 0.05, first
    assert wrong == 0


@pytest.mark.parametrize("member", ["stepping_turn", "pivot_turn"])
def test_a_standing_walkers_legs_after_a_turn_are_published_on_their_sides(member):
    """After a turn in place the sides are in doubt until the walk resumes; the detector
    holds the confirmed pair's legs (LegDetector._hold_unsure) and, once the sides are
    confident, publishes them labelled by their geometry about the new line of
    progression.  lidar1 (triangle, normal, seed 0), the 2 s after the turn ends (20 scans):
    40 (stepping_turn) and 28 (pivot_turn) legs published, at least one per scan, every one
    within 5 cm of its own side's true shin (without the hold 2 and 0: the legs of a pair
    whose sides are not confident have no best guess); each side's stamps never go back."""
    from lidar_driver.sim.truth import walker_events

    scen = preset("triangle", "walk", "normal", 0, walker=member)
    (_, end), = [(s.t_begin, s.t_end) for s in walker_events(scen.walker)[1] if s.label == "turn"]
    sensor = scen.sensor("lidar1")
    det = LegDetector(DetectorConfig(sensor="lidar1"))
    assert det.held_from() == np.inf                    # holding, nothing held yet
    c, s = np.cos(sensor.yaw), np.sin(sensor.yaw)
    after = wrong = scans = 0
    last = {"left": -np.inf, "right": -np.inf}
    for scan in simulate(scen):
        if scan.frame_id != "lidar1":
            continue
        scans += end < scan.stamp < end + 2.0
        for side, o in det.detect(scan).publications():
            if side in last:
                assert o.t >= last[side], (side, o.t, last)
                last[side] = o.t
            if not end < o.t < end + 2.0:
                continue
            world = np.array(o.centre) @ np.array([[c, s], [-s, c]]) + [sensor.x, sensor.y]
            after += 1
            wrong += side not in last or float(np.hypot(*(world - scen.walker.positions(np.array([o.t]))[side][0]))) > MATCH
    assert scans >= 15 and after >= scans, (after, scans)
    assert wrong == 0


def test_a_pressed_pair_keeps_its_identities_before_it_is_confirmed():
    """Line layout, sharp walker at normal speed, paper noise: lidar2 alone sees the walk's
    start, 3-3.5 m away and nearly along its line of sight, so the first swing passing the
    standing leg presses the two into one cluster (2.5-2.7 s).  The two-circle split's halves
    are kept where the tracked pair's legs are predicted, confirmed or not
    (SideClassifier.pair_near_person), so the identities do not swap across those scans, the
    pair is confirmed at 2.7 s and the backfill reaches the standing legs before the first
    push-off (the right foot's FO, 2.01 s).  With the halves dropped until confirmation the
    identities swapped there, the gait check's lateral order failed until its window had
    passed, the pair was confirmed at 4.04 s and its first legs published were those of
    2.17 s, mid-swing.  Every published centre of the first 4.5 s on its own side's shin."""
    scen = preset("line", "walk", "normal", 0, walker="sharp")
    sensor = scen.sensor("lidar2")
    det = LegDetector(DetectorConfig(sensor="lidar2"))
    c, s = np.cos(sensor.yaw), np.sin(sensor.yaw)
    first, wrong, confirmed = {"left": np.inf, "right": np.inf}, 0, np.inf
    for scan in simulate(scen):
        if scan.frame_id != "lidar2" or scan.stamp - scen.t0 > 4.5:
            continue
        pubs = det.detect(scan).publications()
        if pubs:
            confirmed = min(confirmed, scan.stamp - scen.t0)
        for side, o in pubs:
            world = np.array(o.centre) @ np.array([[c, s], [-s, c]]) + [sensor.x, sensor.y]
            wrong += float(np.hypot(*(world - scen.walker.positions(np.array([o.t]))[side][0]))) > MATCH
            first[side] = min(first[side], o.t - scen.t0)
    push_off = min(f.fo_t for f in scen.walker.footfalls() if np.isfinite(f.fo_t)) - scen.t0
    assert confirmed < 3.0, confirmed
    assert max(first.values()) < push_off, (first, push_off)
    assert wrong == 0
