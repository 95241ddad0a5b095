"""The leg radius from the data: free-radius circle fits of well-seen leg
clusters, pooled per leg of the tracked walker, the configured radius a prior.

Free fit (eq. 5-9 with the radius an unknown): z_i = r - ||s_i - c||, weights
1 / q_i (the radial variances of eq. 8) times the robust weights of
:mod:`leg_detector.detection.circle_fit`; Gauss-Newton on (c_x, c_y, r) from
the known-radius centre.  Its radius variance is [(J^T W J)^-1]_rr scaled by
max(1, chi2 / dof).

Pooling (:class:`LegRadiusEstimator`): per leg the median of the well-seen
scans' radii with standard error 1.2533 x (their MAD x 1.4826) / sqrt(N) -- the
scans' own scatter, since one leg's fits share their systematic errors --
combined with the prior N(r0, prior_std^2) by inverse variances.  The walker's
radius is the mean of the two legs' (one leg's when only one is well seen);
it is confident when both are from >= ``min_scans`` scans and its standard
deviation is <= ``confident_std``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from leg_detector.detection.circle_fit import (
    Q_FLOOR,
    Segments,
    huber_weights,
    radial_variances,
    tukey_weights,
)

WELL_SEEN_POINTS = 8
"""Points a cluster needs for its free radius to count."""
WELL_SEEN_ARC_DEG = 70.0
"""Arc between its first and last point, seen from the fitted centre."""
PLAUSIBLE = (0.02, 0.15)
"""m: free radii outside this are not a shin (merged legs, a wall piece)."""


def fit_free_radii(points: np.ndarray, point_covs: np.ndarray, counts: np.ndarray, centres: np.ndarray,
                   radius: float, iterations: int = 8, huber: float = 2.0, tukey: float = 4.685
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(radius, radius variance, well seen) of every cluster of a batch (rows
    end to end), Gauss-Newton on (c, r) from ``centres`` and ``radius``."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    seg = Segments.of_counts(counts)
    m = seg.size
    r = np.full(m, float(radius))
    c = np.array(centres, dtype=np.float64).reshape(m, 2)
    var = np.full(m, np.nan)
    if m == 0:
        return r, var, np.zeros(0, bool)
    owner = seg.owner()
    ok = np.isfinite(c).all(axis=1) & (seg.counts >= 4)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        for it in range(iterations + 1):
            diff = points - np.take(c, owner, axis=0)
            dist = np.maximum(np.hypot(diff[:, 0], diff[:, 1]), 1e-9)
            u = diff / dist[:, None]                   # dz/dc = u, dz/dr = 1
            z = np.take(r, owner) - dist
            w = 1.0 / np.maximum(radial_variances(-u, point_covs, dist), Q_FLOOR)
            if huber > 0:
                zn = z * np.sqrt(w)
                rw = huber_weights(zn, huber)
                if tukey > 0 and it >= 3:
                    rw = np.minimum(rw, tukey_weights(zn, tukey))
                w = w * rw
            terms, grad = _normal_terms(u[:, 0], u[:, 1], w, z)
            a, g = seg.sums(terms), seg.sums(grad)
            det = np.linalg.det(a)
            good = ok & np.isfinite(det) & (np.abs(det) > 1e-300)
            a[~good] = np.eye(3)
            if it == iterations:
                chi2 = seg.sums(w * z * z)
                inv = np.linalg.inv(a)
                dof = np.maximum(seg.counts - 3, 1)
                var = np.where(good, inv[:, 2, 2] * np.maximum(1.0, chi2 / dof), np.nan)
                break
            step = np.linalg.solve(a, -g[:, :, None])[:, :, 0]
            step[~good] = 0.0
            c += step[:, :2]
            r += step[:, 2]
            ok = good
        first = points[seg.starts] - c
        last = points[seg.starts + seg.counts - 1] - c
        arc = np.degrees(np.abs(np.arctan2(first[:, 0] * last[:, 1] - first[:, 1] * last[:, 0],
                                           (first * last).sum(axis=1))))
    well = (ok & np.isfinite(var) & (seg.counts >= WELL_SEEN_POINTS) & (arc >= WELL_SEEN_ARC_DEG)
            & (r >= PLAUSIBLE[0]) & (r <= PLAUSIBLE[1]))
    return r, var, well


def _normal_terms(u0: np.ndarray, u1: np.ndarray, w: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n, 3, 3) per-point J^T W J terms (j_p w) j_q and (n, 3) J^T W z terms (j_p w) z of
    the rows j = (u0, u1, 1), written in place (the products of the broadcast outer
    product, without its temporaries)."""
    jtj, jtz = np.empty((len(w), 3, 3)), np.empty((len(w), 3))
    jw = (u0 * w, u1 * w, w)                # j_p w; j_2 w = 1 w = w
    for p in range(3):
        np.multiply(jw[p], u0, out=jtj[:, p, 0])
        np.multiply(jw[p], u1, out=jtj[:, p, 1])
        jtj[:, p, 2] = jw[p]                # (j_p w) 1
        np.multiply(jw[p], z, out=jtz[:, p])
    return jtj, jtz


def _median(a: np.ndarray) -> float:
    """np.median of a 1-d float array (>= 1 element; reordered in place), the same
    value, without np.median's per-call overhead."""
    k = len(a) // 2
    if len(a) % 2:
        a.partition(k)
        return float(a[k])
    a.partition((k - 1, k))
    return float((a[k - 1] + a[k]) / 2.0)


@dataclass
class LegRadiusEstimator:
    """The walker's leg radii from well-seen scans, the configured radius a prior."""

    prior: float
    prior_std: float = 0.015
    min_scans: int = 15
    confident_std: float = 0.005
    keep: int = 200
    """Most recent well-seen radii kept per leg."""
    samples: dict[str, list[float]] = field(default_factory=lambda: {"left": [], "right": []})

    added: int = 0
    """Radii added so far."""

    def add(self, side: str, radius: float) -> None:
        """A well-seen free radius of the walker's leg ``side`` ('left' | 'right')."""
        self.added += 1
        s = self.samples[side]
        s.append(float(radius))
        if len(s) > self.keep:
            del s[0]

    def reset(self) -> None:
        """A new walker: forget the legs' samples (the prior stays)."""
        self.samples = {"left": [], "right": []}

    def leg(self, side: str) -> tuple[float, float, int]:
        """(posterior radius, its std, scans) of one leg."""
        s = np.array(self.samples[side])
        n = len(s)
        if n < 3:
            return self.prior, self.prior_std, n
        med = _median(s)
        sd = max(1.4826 * _median(np.abs(s - med)), 1e-4)
        se2 = (1.2533 * sd) ** 2 / n
        p2 = self.prior_std ** 2
        post = (self.prior / p2 + med / se2) / (1 / p2 + 1 / se2)
        return post, math.sqrt(1 / (1 / p2 + 1 / se2)), n

    def walker(self) -> tuple[float, float, bool]:
        """(radius, std, confident) of the walker: the mean of the legs seen well."""
        legs = [self.leg(side) for side in ("left", "right")]
        seen = [leg for leg in legs if leg[2] >= self.min_scans]
        if not seen:
            return self.prior, self.prior_std, False
        r = sum(leg[0] for leg in seen) / len(seen)
        std = math.sqrt(sum(leg[1] ** 2 for leg in seen)) / len(seen)
        return r, std, std <= self.confident_std
