"""Clusters of consecutive points that can be one leg (or one cylinder).

1. Split the points, in acquisition order, wherever the distance between
   neighbours exceeds ``jump_min + jump_factor * r * dphi`` (dphi = the angle
   between the two samples, counting at most ``MAX_GAP_SAMPLES`` steps: one
   dropped sample inside a leg is bridged, a run of no-returns between two
   legs is not; far ranges widen the threshold as the point spacing grows).
2. Keep a cluster whose chord fits one circle of the known radius: at least
   ``min_points``, chord <= ``max_width`` and a known-radius fit (eq. 12) whose
   RMS residual is <= ``max_residual_rms`` (walls and flat clutter fail it).
3. A cluster too wide for one leg but <= ``max_pair_width`` (two legs pressed
   together in stance or while crossing) is split at the index where two
   known-radius fits explain it best, if both halves pass step 2.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from leg_detector.circle_fit import fit_circle_ls
from leg_detector.scan_points import ScanPoints

MAX_GAP_SAMPLES = 2
NOTCH_MIN = 0.01
NOTCH_PER_M = 0.005
"""Depth of the range notch between two pressed legs: at least 1 cm and five
range-noise standard deviations (k_d = 0.001) at the notch's range."""


@dataclass(frozen=True)
class ClusteringParams:
    jump_min: float = 0.06
    """Fixed part of the neighbour-distance break threshold (m)."""
    jump_factor: float = 3.0
    """Multiple of the nominal point spacing r * dphi added to the threshold."""
    min_points: int = 3
    max_width: float = 0.17
    """Largest chord of a single-leg cluster (m)."""
    max_pair_width: float = 0.40
    """Largest chord of a cluster that may be two legs pressed together (m)."""
    max_residual_rms: float = 0.015
    """Largest RMS of r - ||s_i - c|| for a known-radius fit to count as a circle (m)."""

    def check(self) -> str | None:
        if not (self.jump_min > 0 and self.jump_factor >= 0):
            return "jump_min must be > 0 and jump_factor >= 0"
        if self.min_points < 2:
            return "min_points must be >= 2 (a centre needs two points)"
        if not 0 < self.max_width <= self.max_pair_width:
            return "need 0 < max_width <= max_pair_width"
        if not self.max_residual_rms > 0:
            return "max_residual_rms must be > 0"
        return None


@dataclass(frozen=True)
class Cluster:
    """Points of one leg (or cylinder) candidate; arrays as in ScanPoints."""

    points: ScanPoints
    split: bool
    """True when it is one half of a split two-leg cluster."""

    @property
    def xy(self) -> np.ndarray:
        return self.points.xy

    @property
    def n_points(self) -> int:
        return self.points.size

    @property
    def width(self) -> float:
        return chord(self.points.xy)


def chord(xy: np.ndarray) -> float:
    return float(np.hypot(*(xy[-1] - xy[0]))) if len(xy) > 1 else 0.0


def split_at_jumps(xy: np.ndarray, ranges: np.ndarray, indices: np.ndarray, angle_step: float,
                   jump_min: float, jump_factor: float, full_turn: bool = False,
                   scan_size: int = 0) -> list[np.ndarray]:
    """Index arrays (into the given points) of runs without a jump.

    In a full turn the run through the last sample continues into the run from
    the first sample when they are neighbours (the 0/360 deg seam).
    """
    n = len(xy)
    if n == 0:
        return []
    gap = np.hypot(*np.diff(xy, axis=0).T)
    dphi = np.minimum(np.diff(indices), MAX_GAP_SAMPLES) * angle_step
    threshold = jump_min + jump_factor * np.minimum(ranges[:-1], ranges[1:]) * dphi
    breaks = np.flatnonzero(gap > threshold) + 1
    runs = np.split(np.arange(n), breaks)
    if full_turn and len(runs) > 1:
        seam_dphi = min(indices[0] + scan_size - indices[-1], MAX_GAP_SAMPLES) * angle_step
        seam_gap = float(np.hypot(*(xy[0] - xy[-1])))
        if seam_gap <= jump_min + jump_factor * min(ranges[0], ranges[-1]) * seam_dphi:
            runs = [np.concatenate((runs[-1], runs[0]))] + runs[1:-1]
    return runs


def _circle_fit(xy: np.ndarray, radius: float) -> tuple[float, np.ndarray]:
    """RMS residual (inf if no fit) and centre of the known-radius fit (eq. 12)."""
    fit = fit_circle_ls(xy, radius)
    if fit is None or not fit.converged:
        return np.inf, np.full(2, np.nan)
    return fit.residual_rms, fit.centre


def _circle_residual(xy: np.ndarray, radius: float) -> float:
    return _circle_fit(xy, radius)[0]


def _is_circle(xy: np.ndarray, radius: float, p: ClusteringParams) -> bool:
    return (len(xy) >= p.min_points and chord(xy) <= p.max_width
            and _circle_residual(xy, radius) <= p.max_residual_rms)


def split_two_legs(xy: np.ndarray, radius: float, p: ClusteringParams) -> int | None:
    """Index k such that xy[:k] and xy[k:] are two circles, or None.

    The two centres must be at least 1.6 radii apart: two legs cannot overlap,
    so two halves of one (slightly larger) leg are not taken for two.  And the
    range profile must have a notch at k: one convex leg is U-shaped as seen
    from the sensor (no interior maximum), two legs side by side are W-shaped;
    without this a leg whose taped radius is too small looks like two.
    """
    n = len(xy)
    depth = np.hypot(xy[:, 0], xy[:, 1])
    best, best_cost = None, np.inf
    for k in range(p.min_points, n - p.min_points + 1):
        a, b = xy[:k], xy[k:]
        if chord(a) > p.max_width or chord(b) > p.max_width:
            continue
        notch = max(depth[k - 1], depth[k]) - max(depth[:k].min(), depth[k:].min())
        if notch < max(NOTCH_MIN, NOTCH_PER_M * depth[k]):
            continue
        (ra, ca), (rb, cb) = _circle_fit(a, radius), _circle_fit(b, radius)
        if ra > p.max_residual_rms or rb > p.max_residual_rms or not np.hypot(*(ca - cb)) >= 1.6 * radius:
            continue
        cost = k * ra * ra + (n - k) * rb * rb
        if cost < best_cost:
            best, best_cost = k, cost
    return best


def segment_clusters(points: ScanPoints, radius: float, params: ClusteringParams = ClusteringParams(),
                     scan_size: int = 0) -> list[Cluster]:
    """Leg (or cylinder) clusters of radius ``radius`` among ``points`` (already masked).

    ``scan_size`` (the scan's sample count) is needed only to join the 0/360 deg seam.
    """
    runs = split_at_jumps(points.xy, points.ranges, points.indices, points.angle_step,
                          params.jump_min, params.jump_factor, points.full_turn, scan_size)
    out: list[Cluster] = []
    for run in runs:
        if len(run) < params.min_points:
            continue
        xy = points.xy[run]
        width = chord(xy)
        if width > params.max_pair_width:
            continue
        if width <= params.max_width and _is_circle(xy, radius, params):
            out.append(Cluster(points.subset(run), False))
            continue
        if len(run) >= 2 * params.min_points:
            k = split_two_legs(xy, radius, params)
            if k is not None:
                out.append(Cluster(points.subset(run[:k]), True))
                out.append(Cluster(points.subset(run[k:]), True))
    return out
