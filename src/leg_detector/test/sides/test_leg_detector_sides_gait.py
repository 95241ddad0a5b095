"""The gait check (sides.gait) against analytic truth: the walking shins of
testing.synthetic.gait_legs pass at slow, normal and fast speeds in any
heading; a rigid pair (furniture seen from a robot that drives and turns), a
walker's leg paired with a still object, and a pair whose identities jump
between unrelated objects fail; too few scans give no verdict."""
from __future__ import annotations

import math

import numpy as np
import pytest

from leg_detector.sides import GaitCheck, SideParams
from leg_detector.testing.synthetic import gait_legs

P = SideParams()
NOISE = 0.01
"""m: per-axis noise of a fitted centre (real legs: a few mm to 1 cm)."""


def _check() -> GaitCheck:
    return GaitCheck(P.gait_window, P.gait_swing, P.gait_travel, P.gait_lateral, P.gait_lateral_share)


def _verdict(a: np.ndarray, b: np.ndarray, t: np.ndarray, d: tuple[float, float],
             a_seen: np.ndarray | None = None) -> bool | None:
    """The check's verdict after the scans ``t``; ``a_seen``: the scans in which ``a`` is seen (default all)."""
    g = _check()
    for k, (tk, ak, bk) in enumerate(zip(t, a, b)):
        seen = a_seen is None or a_seen[k]
        g.add(float(tk), (float(ak[0]), float(ak[1])) if seen else None, (float(bk[0]), float(bk[1])))
    return g.walking(d)


@pytest.mark.parametrize("speed", [0.6, 1.2, 1.8])
@pytest.mark.parametrize("heading", [0.0, 2.0, -2.5])
def test_walking_shins_pass(speed: float, heading: float) -> None:
    rng = np.random.default_rng(int(10 * speed))
    t = np.arange(0.0, 6.0, 0.1)
    legs = gait_legs(t, np.array([-2.0, 1.0]), heading, speed) + rng.normal(0.0, NOISE, (len(t), 2, 2))
    d = (math.cos(heading), math.sin(heading))
    assert _verdict(legs[:, 0], legs[:, 1], t, d) is True
    assert _verdict(legs[:, 1], legs[:, 0], t, d) is True      # the identities' order is irrelevant


def _chair_pair(seed: int) -> tuple[np.ndarray, np.ndarray, tuple[float, float], np.random.Generator]:
    """(centres (n, 2, 2), times, walking direction of their midpoint, the generator) of two
    chair legs 0.4 m apart in the frame of a robot driving at 0.5-1.5 m/s and turning at up
    to 0.5 rad/s: the pair moves like a walker's midpoint but keeps its separation."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 6.0, 0.1)
    v, w = rng.uniform(0.5, 1.5), rng.uniform(-0.5, 0.5)
    yaw = w * t
    pos = np.column_stack((np.cumsum(v * np.cos(yaw)) * 0.1, np.cumsum(v * np.sin(yaw)) * 0.1))
    chair = np.array([[3.0, 0.5], [3.0 + 0.4 * math.cos(rng.uniform(0, math.pi)), 0.9]])
    rot = np.stack([np.stack([np.cos(yaw), np.sin(yaw)], -1), np.stack([-np.sin(yaw), np.cos(yaw)], -1)], 1)
    seen = np.einsum("nij,nkj->nki", rot, chair[None] - pos[:, None]) + rng.normal(0.0, NOISE, (len(t), 2, 2))
    mid = seen.mean(axis=1)
    d = mid[-1] - mid[-20]
    d = tuple(d / np.hypot(*d))
    return seen, t, d, rng


@pytest.mark.parametrize("seed", range(4))
def test_rigid_pair_from_a_moving_robot_fails(seed: int) -> None:
    """The chair pair of _chair_pair: its separation never changes sign."""
    seen, t, d, _ = _chair_pair(seed)
    assert _verdict(seen[:, 0], seen[:, 1], t, d) is False


@pytest.mark.parametrize("speed", [0.6, 1.2, 1.8])
def test_walking_shins_seen_along_the_walk_pass(speed: float) -> None:
    """A walker comes straight at the sensor (the positions' origin): with a step width
    of 0.10 m the rear shin lies within a shin diameter of the front one's line of sight,
    in its shadow; here leg ``a`` is hidden whenever it is the rear one (the sensor a
    little to ``b``'s side), so the scans with both legs show one fore-aft order only;
    ``a``'s hidden track shows the other."""
    rng = np.random.default_rng(int(100 * speed))
    t = np.arange(0.0, 4.0, 0.1)                      # still 0.8 m short of the sensor at 1.8 m/s
    legs = gait_legs(t, np.array([8.0, 0.0]), math.pi, speed) + rng.normal(0.0, NOISE, (len(t), 2, 2))
    a, b = legs[:, 0], legs[:, 1]
    hidden = np.hypot(a[:, 0], a[:, 1]) > np.hypot(b[:, 0], b[:, 1])
    assert hidden.any() and not hidden.all()
    d = (-1.0, 0.0)
    f_seen = ((a - b) @ np.array(d))[~hidden]
    assert (f_seen > -0.5 * P.gait_swing).all()       # the pair scans alone never show b ahead
    assert _verdict(a, b, t, d, a_seen=~hidden) is True


@pytest.mark.parametrize("seed", range(4))
def test_rigid_pair_with_a_member_hidden_fails(seed: int) -> None:
    """The chair pair of _chair_pair with one leg hidden in
    runs of 0.3-1 s: its interpolated track keeps the pair's fore-aft order."""
    seen, t, d, rng = _chair_pair(seed)
    shown = np.ones(len(t), bool)
    k = 0
    while k < len(t):
        k += int(rng.integers(3, 8))
        gap = int(rng.integers(3, 11))
        shown[k:k + gap] = False
        k += gap
    assert _verdict(seen[:, 0], seen[:, 1], t, d, a_seen=shown) is False


def test_leg_paired_with_a_still_object_fails() -> None:
    t = np.arange(0.0, 6.0, 0.1)
    legs = gait_legs(t, np.array([-2.0, 1.0]), 0.0, 1.2)
    still = np.broadcast_to(legs[30, 1] + np.array([0.0, 0.15]), (len(t), 2))
    assert _verdict(legs[:, 0], still, t, (1.0, 0.0)) is False


def test_identities_jumping_between_objects_fail() -> None:
    """Each scan pairs two of eight random still objects within a leg separation."""
    rng = np.random.default_rng(3)
    objects = rng.uniform(-1.0, 1.0, (8, 2))
    t = np.arange(0.0, 6.0, 0.1)
    a, b = [], []
    for _ in t:
        i, j = rng.choice(8, 2, replace=False)
        a.append(objects[i])
        b.append(objects[j])
    assert _verdict(np.array(a), np.array(b), t, (1.0, 0.0)) is False


def test_too_few_scans_give_no_verdict() -> None:
    t = np.arange(0.0, 0.3, 0.1)
    legs = gait_legs(t, np.array([-2.0, 1.0]), 0.0, 1.2)
    assert _verdict(legs[:, 0], legs[:, 1], t, (1.0, 0.0)) is None
    assert _check().walking(None) is None


def _people(walkers: list[tuple[tuple[float, float], float]], clutter: np.ndarray, seed: int = 0) -> tuple[int, int]:
    """(walker_scans, several_scans) of a SideClassifier fed the true shin centres (+ noise) of
    ``walkers`` ((start, heading) at 1.2 m/s) and still ``clutter`` at 10 Hz for 6 s."""
    from leg_detector.sides import SideClassifier
    rng = np.random.default_rng(seed)
    sc = SideClassifier()
    for t in np.arange(0.0, 6.0, 0.1):
        legs = [gait_legs(np.array([t]), np.array(s), h, 1.2)[0] for s, h in walkers]
        pts = np.vstack([*legs, clutter]) + rng.normal(0.0, NOISE, (2 * len(walkers) + len(clutter), 2))
        sc.classify(pts[rng.permutation(len(pts))], float(t))
    return sc.walker_scans, sc.several_scans


def test_a_second_walker_is_counted() -> None:
    """Two people walking 2 m apart: a second walker in view in most of the first's scans;
    one walker beside a chair and a standing pair: never."""
    walker, several = _people([((-3.0, 1.0), 0.0), ((3.0, -1.0), math.pi)], np.zeros((0, 2)))
    assert walker > 30 and several >= 0.5 * walker, (walker, several)
    clutter = np.array([[0.5, 2.6], [0.9, 2.6], [2.0, -2.0], [2.1, -2.1]])
    walker, several = _people([((-3.0, 1.0), 0.0)], clutter)
    assert walker > 30 and several == 0, (walker, several)


def test_stood_still_needs_every_identity_still_for_the_duration() -> None:
    """A standing pair (1 cm scatter) has stood still once both identities span the duration;
    a walking pair never has; one identity unseen, or seen only 0.5 s, is not evidence."""
    rng = np.random.default_rng(0)
    t = np.arange(0.0, 3.0, 0.1)
    standing = np.array([[1.0, 0.0], [1.0, 0.2]]) + rng.normal(0.0, NOISE, (len(t), 2, 2))
    walking = gait_legs(t, np.array([-2.0, 1.0]), 0.0, 1.0) + rng.normal(0.0, NOISE, (len(t), 2, 2))
    for legs, still_from in ((standing, P.progression_window), (walking, np.inf)):
        g = _check()
        for tk, (a, b) in zip(t, legs):
            g.add(float(tk), (float(a[0]), float(a[1])), (float(b[0]), float(b[1])))
            assert g.stood_still(P.progression_window, P.min_progression) == (tk >= still_from - 1e-9), tk
    g = _check()
    for tk, (a, b) in zip(t, standing):
        g.add(float(tk), (float(a[0]), float(a[1])), (float(b[0]), float(b[1])) if tk >= 2.5 else None)
    assert not g.stood_still(P.progression_window, P.min_progression)      # B seen for 0.4 s only
