"""Walking-area mask (paper Fig. 3): keep only points inside a polygon.

The polygon is either given per sensor in its own frame, or once in the
reference frame (shared parameter ``walkway``) and mapped into each sensor's
frame through its extrinsics (p_s = T^-1 p_ref).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from leg_detector.shared.frames import Pose2D


def polygon_from_flat(flat: list[float] | np.ndarray) -> np.ndarray:
    """x1, y1, x2, y2, ... -> (m, 2); empty input -> (0, 2) (no mask)."""
    arr = np.asarray(flat, dtype=np.float64).reshape(-1)
    if arr.size == 0:
        return np.zeros((0, 2))
    if arr.size % 2 or arr.size < 6 or not np.all(np.isfinite(arr)):
        raise ValueError("a polygon needs at least three finite vertices x1, y1, x2, y2, x3, y3, ...")
    return arr.reshape(-1, 2)


def polygon_in_sensor_frame(reference_polygon: np.ndarray, sensor_pose: Pose2D) -> np.ndarray:
    """Map a reference-frame polygon into the frame of a sensor at ``sensor_pose``."""
    return sensor_pose.inverse().apply(reference_polygon) if len(reference_polygon) else reference_polygon


def inside_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """(n,) bool: even-odd rule, vectorised over points and edges; no polygon = all inside."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(polygon) < 3:
        return np.ones(len(pts), dtype=bool)
    lo, hi = polygon.min(axis=0), polygon.max(axis=0)
    px, py = pts[:, 0], pts[:, 1]
    in_box = (px >= lo[0]) & (px <= hi[0]) & (py >= lo[1]) & (py <= hi[1])   # outside the box = outside
    if not in_box.all():
        out = np.zeros(len(pts), dtype=bool)
        out[in_box] = inside_polygon(pts[in_box], polygon)
        return out
    x, y = pts[:, 0:1], pts[:, 1:2]
    x0, y0 = polygon[:, 0], polygon[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    straddles = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    crossings = straddles & (x < x_cross)
    return (np.count_nonzero(crossings, axis=1) % 2) == 1


BOUNDS_MARGIN_RAD = 1e-4
BOUNDS_MARGIN_M = 1e-6
"""Slack of the polar pre-test, far above the rounding of r, a -> (x, y)."""
RAY_EDGE_SLACK = 1e-6
"""Edges are lengthened by this (m, per m of distance from the sensor) for the ray
test: a ray through a vertex hits both its edges whatever the rounding of s."""
RAY_PARALLEL = 1e-8
"""sin of the angle below which an edge counts as parallel to a ray (rad)."""


@dataclass(frozen=True)
class PolarBounds:
    """A bearing interval and a range interval, seen from the sensor, that hold
    the whole polygon: a conservative pre-test on raw samples (range, bearing),
    so that only the few samples that may fall inside are turned into points
    and given the exact even-odd test."""

    bearing: float
    """Middle of the bearing interval (rad)."""
    half_width: float
    """Half its width, margin included (rad)."""
    r_min: float
    r_max: float
    polygon: np.ndarray | None = field(default=None, compare=False, repr=False)
    """The polygon itself (sensor frame), for :meth:`ray_ranges`."""

    def bearing_inside(self, angles: np.ndarray) -> np.ndarray:
        """Bearings within the interval."""
        return np.abs(np.remainder(angles - self.bearing + np.pi, 2.0 * np.pi) - np.pi) <= self.half_width

    def range_inside(self, ranges: np.ndarray) -> np.ndarray:
        """Ranges within the interval."""
        with np.errstate(invalid="ignore"):
            return (ranges >= self.r_min) & (ranges <= self.r_max)

    def ray_ranges(self, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) per bearing: the ranges along the ray at ``angles`` (k,) that
        may lie in the polygon, between its first and last crossing of an edge
        (every crossing between them too: a superset for a non-convex polygon),
        widened by the rounding margins; lo > hi where the ray misses it.

        Ray r*u and edge p0 + s*e meet at r = (p0 x e)/(u x e),
        s = (p0 x u)/(u x e).  An edge within ``RAY_PARALLEL`` rad of the ray's
        direction (ill-conditioned there) counts with both its ends when one of
        them lies on the ray's line."""
        if self.polygon is None:
            n = len(angles)
            return np.full(n, self.r_min), np.full(n, self.r_max)
        ux, uy = np.cos(angles)[:, None], np.sin(angles)[:, None]
        p0 = self.polygon
        e = np.roll(p0, -1, axis=0) - p0
        x0, y0, ex, ey = p0[:, 0], p0[:, 1], e[:, 0], e[:, 1]
        den = ux * ey - uy * ex
        length = np.hypot(ex, ey)
        solid = np.abs(den) > RAY_PARALLEL * length
        with np.errstate(divide="ignore", invalid="ignore"):
            r = (x0 * ey - y0 * ex) / den
            s = (x0 * uy - y0 * ux) / den
        slack = RAY_EDGE_SLACK * (1.0 + np.hypot(x0, y0)) / np.maximum(length, 1e-300)   # in units of s
        hit = solid & (s >= -slack) & (s <= 1.0 + slack)
        lo = np.where(hit, r, np.inf).min(axis=1)
        hi = np.where(hit, r, -np.inf).max(axis=1)
        p1 = p0 + e
        ends = (~solid) & ((np.abs(ux * y0 - uy * x0) <= BOUNDS_MARGIN_M) | (np.abs(ux * p1[:, 1] - uy * p1[:, 0])
                                                                             <= BOUNDS_MARGIN_M))
        if ends.any():
            d0, d1 = np.hypot(x0, y0), np.hypot(p1[:, 0], p1[:, 1])
            lo = np.minimum(lo, np.where(ends, np.minimum(d0, d1), np.inf).min(axis=1))
            hi = np.maximum(hi, np.where(ends, np.maximum(d0, d1), -np.inf).max(axis=1))
        slack = BOUNDS_MARGIN_M * (1.0 + np.where(np.isfinite(hi), np.abs(hi), 0.0))
        return lo - slack, hi + slack

    def grid_rays(self, angle_min: float, angle_increment: float, size: int
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(columns, lo, hi) of an angle grid: the sample indices whose bearing is
        within the interval and whose ray crosses the polygon, with their
        :meth:`ray_ranges`.  Kept per grid (a sensor's scans share one)."""
        cache = self.__dict__.setdefault("_grid_rays", {})
        key = (angle_min, angle_increment, size)
        if key not in cache:
            cols = np.arange(size)
            cols = np.flatnonzero(self.bearing_inside(angle_min + angle_increment * cols))
            lo, hi = self.ray_ranges(angle_min + angle_increment * cols)      # the points' own angles
            crossed = lo <= hi
            if len(cache) >= 16:                     # a sensor that changes its grid often
                cache.clear()
            cache[key] = (cols[crossed], lo[crossed], hi[crossed])
        return cache[key]

    def may_contain(self, ranges: np.ndarray, angles: np.ndarray) -> np.ndarray:
        """Boolean mask (broadcast of ``ranges`` and ``angles``) of samples that may be inside."""
        return self.bearing_inside(angles) & self.range_inside(ranges)


def polar_bounds(polygon: np.ndarray) -> PolarBounds | None:
    """Bounds of ``polygon`` (sensor frame) seen from the origin; None when the
    polygon surrounds or touches the sensor (every bearing may be inside) or
    there is no polygon."""
    if len(polygon) < 3:
        return None
    a, b = polygon, np.roll(polygon, -1, axis=0)
    edge = b - a
    along = np.clip(np.einsum("ij,ij->i", -a, edge) / np.maximum(np.einsum("ij,ij->i", edge, edge), 1e-300), 0, 1)
    nearest = float(np.min(np.hypot(*(a + along[:, None] * edge).T)))
    if nearest <= BOUNDS_MARGIN_M or inside_polygon(np.zeros((1, 2)), polygon)[0]:
        return None
    bearing = np.arctan2(polygon[:, 1], polygon[:, 0])
    step = np.remainder(np.diff(np.append(bearing, bearing[0])) + np.pi, 2.0 * np.pi) - np.pi
    unwrapped = bearing[0] + np.concatenate(([0.0], np.cumsum(step[:-1])))
    lo, hi = float(unwrapped.min()), float(unwrapped.max())
    if hi - lo >= 2.0 * np.pi - 2.0 * BOUNDS_MARGIN_RAD:
        return None
    r_max = float(np.max(np.hypot(polygon[:, 0], polygon[:, 1])))
    return PolarBounds(0.5 * (lo + hi), 0.5 * (hi - lo) + BOUNDS_MARGIN_RAD,
                       nearest - BOUNDS_MARGIN_M, r_max + BOUNDS_MARGIN_M, np.array(polygon, dtype=np.float64))
