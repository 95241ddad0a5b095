"""Initial calibration: the paper's conventional method (section III-C-1).

* eq. 12: the cylinder centre of every (sensor, position) by the least-squares
  known-radius fit (``leg_detector.detection.circle_fit.fit_circle_ls``);
* eq. 13: the closed-form 2-D rigid fit of each sensor's centres onto its
  parent's, over the positions both saw;
* generalised to N sensors by a maximum spanning tree of the sensor graph
  (edge = positions two sensors share, weight = how many), rooted at the
  reference, so a sensor sharing no position with the reference is chained
  through the others.

Also checks the geometry and raises :class:`CalibrationError` with what to do.
"""
from __future__ import annotations

import heapq
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from leg_detector.detection.circle_fit import fit_circle_ls
from leg_detector.shared.frames import Pose2D
from multi_calib.observation import CalibrationError, CylinderObservation

DEFAULT_MIN_SPREAD = 0.2
"""Positions closer together than this (m) count as coincident; a line of
positions with less perpendicular spread counts as collinear."""


@dataclass(frozen=True)
class Initialisation:
    """Initial guess of the joint solve: every sensor's pose and the cylinder centres in the reference frame."""
    poses: dict[str, Pose2D]
    """Every sensor's pose in the reference frame (the reference is the identity)."""
    centres: np.ndarray
    """(m, 2) cylinder centres in the reference frame, row k = position ``positions[k]``."""
    positions: list[int]
    local_centres: dict[tuple[str, int], np.ndarray]
    """eq. 12 centre of each (sensor, position) in that sensor's frame."""
    tree: list[tuple[str, str, int]]
    """Spanning-tree edges (parent, child, shared positions), in the order solved."""


def fit_rigid_2d(child_points: np.ndarray, parent_points: np.ndarray) -> Pose2D:
    """Closed-form least-squares rigid transform with parent = R child + T (eq. 13)."""
    a = np.asarray(child_points, dtype=np.float64)
    b = np.asarray(parent_points, dtype=np.float64)
    a_mean, b_mean = a.mean(axis=0), b.mean(axis=0)
    a0, b0 = a - a_mean, b - b_mean
    dot = float(np.sum(a0 * b0))
    cross = float(np.sum(a0[:, 0] * b0[:, 1] - a0[:, 1] * b0[:, 0]))
    yaw = float(np.arctan2(cross, dot))
    t = b_mean - Pose2D(0.0, 0.0, yaw).apply(a_mean)
    return Pose2D(float(t[0]), float(t[1]), yaw)


def local_centres(observations: Sequence[CylinderObservation], radius: float
                  ) -> dict[tuple[str, int], np.ndarray]:
    """eq. 12 for every observation."""
    out = {}
    for ob in observations:
        fit = fit_circle_ls(ob.points, radius)
        if fit is None or not fit.converged:
            raise CalibrationError(f"{ob.sensor} position {ob.position}: the known-radius circle fit "
                                   f"(eq. 12) failed on its {ob.n_points} points")
        out[(ob.sensor, ob.position)] = fit.centre
    return out


def _shared(seen: dict[str, set[int]], a: str, b: str) -> list[int]:
    return sorted(seen[a] & seen[b])


def spanning_tree(seen: dict[str, set[int]], reference: str) -> list[tuple[str, str, int]]:
    """Maximum spanning tree (Prim) over edges with >= 2 shared positions, rooted
    at ``reference``; raises CalibrationError naming the first sensor it cannot reach."""
    sensors = list(seen)
    for s in sensors:
        if not any(seen[s] & seen[o] for o in sensors if o != s):
            raise CalibrationError(
                f"sensor {s} is linked to no other: it never saw the cylinder at a position another "
                f"sensor also saw (it saw {len(seen[s])} position(s)); place the cylinder where {s} "
                "and a neighbour both see it")
    in_tree = {reference}
    edges: list[tuple[str, str, int]] = []
    heap: list[tuple[int, str, str]] = []

    def push(parent: str) -> None:
        for child in sensors:
            if child not in in_tree:
                n = len(_shared(seen, parent, child))
                if n >= 2:
                    heapq.heappush(heap, (-n, parent, child))

    push(reference)
    while heap:
        neg_n, parent, child = heapq.heappop(heap)
        if child in in_tree:
            continue
        in_tree.add(child)
        edges.append((parent, child, -neg_n))
        push(child)
    missing = [s for s in sensors if s not in in_tree]
    if missing:
        s = missing[0]
        pairs = [(o, len(_shared(seen, s, o))) for o in sensors if o != s and _shared(seen, s, o)]
        if any(o in in_tree for o, _ in pairs):
            detail = ", ".join(f"{s}-{o}: {n}" for o, n in pairs)
            raise CalibrationError(
                f"fewer than two positions for a sensor pair: {s} shares fewer than two cylinder "
                f"positions with every sensor linked to the reference {reference} ({detail}); "
                f"place the cylinder at two more positions that {s} and one of them both see")
        raise CalibrationError(
            f"sensors {missing} are linked only among themselves, to no sensor connected with the "
            f"reference {reference}; place the cylinder where one of them and a connected sensor both see it")
    return edges


def check_spread(points: np.ndarray, what: str, min_spread: float, collinear: bool) -> None:
    """Coincident (all within ``min_spread``) or, if ``collinear``, on one line."""
    p = np.asarray(points) - np.mean(points, axis=0)
    sv = np.linalg.svd(p, compute_uv=False) / np.sqrt(max(len(p), 1))
    extent = float(np.max(np.hypot(p[:, 0], p[:, 1]))) if len(p) else 0.0
    if extent < min_spread:
        raise CalibrationError(f"{what} are coincident: all within {extent:.3f} m of their mean "
                               f"(< {min_spread} m); spread the positions over the shared field of view")
    if collinear and (len(sv) < 2 or sv[1] < min_spread / 4):
        off = float(sv[1]) if len(sv) > 1 else 0.0
        raise CalibrationError(f"{what} are collinear: RMS distance from their line {off:.3f} m "
                               f"(< {min_spread / 4} m); move at least one position off the line")


def initialise(observations: Sequence[CylinderObservation], sensors: Sequence[str], reference: str,
               radius: float, min_spread: float = DEFAULT_MIN_SPREAD) -> Initialisation:
    """The conventional calibration (eq. 12 + 13 along the spanning tree)."""
    if reference not in sensors:
        raise CalibrationError(f"reference sensor {reference!r} is not one of {list(sensors)}")
    seen: dict[str, set[int]] = {s: set() for s in sensors}
    for ob in observations:
        if ob.sensor not in seen:
            raise CalibrationError(f"observation from unknown sensor {ob.sensor!r} (sensors: {list(sensors)})")
        seen[ob.sensor].add(ob.position)
    blind = [s for s in sensors if not seen[s]]
    if blind:
        raise CalibrationError(f"sensor(s) {blind} never saw the cylinder: they are linked to no other; "
                               "check their scans and place the cylinder in their field of view")
    positions = sorted(set().union(*seen.values()))
    local = local_centres(observations, radius)
    tree = spanning_tree(seen, reference)
    poses = {reference: Pose2D()}
    for parent, child, _ in tree:
        shared = _shared(seen, parent, child)
        child_pts = np.array([local[(child, k)] for k in shared])
        parent_pts = np.array([local[(parent, k)] for k in shared])
        check_spread(parent_pts, f"the {len(shared)} positions shared by {parent} and {child}",
                     min_spread, collinear=False)
        poses[child] = poses[parent].compose(fit_rigid_2d(child_pts, parent_pts))
    centres = np.zeros((len(positions), 2))
    for row, k in enumerate(positions):
        est = [poses[s].apply(local[(s, k)]) for s in sensors if k in seen[s]]
        centres[row] = np.mean(est, axis=0)
    check_spread(centres, f"all {len(positions)} cylinder positions", min_spread, collinear=True)
    return Initialisation({s: poses[s] for s in sensors}, centres, positions, local, tree)
