"""Walking-area mask (paper Fig. 3): keep only points inside a polygon.

The polygon is either given per sensor in its own frame, or once in the
reference frame (shared parameter ``walkway``) and mapped into each sensor's
frame through its extrinsics (p_s = T^-1 p_ref).
"""
from __future__ import annotations

import numpy as np

from leg_detector.frames import Pose2D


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
    in_box = np.all((pts >= lo) & (pts <= hi), axis=1)   # outside the bounding box = outside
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
