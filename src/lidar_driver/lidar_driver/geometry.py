"""Ray/circle and ray/segment intersection: the geometry the simulator casts
and the calibration predicts ranges with."""
from __future__ import annotations

import numpy as np

_EPS = 1e-9


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def ray_circle_distances(origins: np.ndarray, directions: np.ndarray, centres: np.ndarray,
                         radii: np.ndarray) -> np.ndarray:
    """(n, m) distance along each unit ray to its first crossing of each circle
    (inf = miss; NaN centres = absent).  Centres are (m, 2) or per ray (n, m, 2)."""
    oc = origins[:, None, :] - (centres if centres.ndim == 3 else centres[None, :, :])
    b = np.einsum("nk,nmk->nm", directions, oc)
    c = np.einsum("nmk,nmk->nm", oc, oc) - radii[None, :] ** 2
    disc = b * b - c
    with np.errstate(invalid="ignore"):
        root = np.sqrt(disc)
        near, far = -b - root, -b + root
        t = np.where(near > _EPS, near, np.where(far > _EPS, far, np.inf))
    return np.where(np.isfinite(disc) & (disc >= 0.0), t, np.inf)


def ray_segment_distances(origins: np.ndarray, directions: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """(n, k) distance along each unit ray to each segment x1, y1, x2, y2 (inf = miss)."""
    a = segments[None, :, 0:2]
    e = segments[None, :, 2:4] - segments[None, :, 0:2]
    d = directions[:, None, :]
    ao = a - origins[:, None, :]
    denom = _cross(d, e)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = _cross(ao, e) / denom
        s = _cross(ao, d) / denom
    hit = (np.abs(denom) > _EPS) & (t > _EPS) & (s >= 0.0) & (s <= 1.0)
    return np.where(hit, t, np.inf)
