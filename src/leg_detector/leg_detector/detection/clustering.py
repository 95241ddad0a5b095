"""Clusters of consecutive points that can be one leg (or one cylinder).

1. Split the points, in acquisition order, wherever the distance between
   neighbours exceeds ``jump_min + jump_factor * r * dphi`` (dphi = the angle
   between the two samples, counting at most ``MAX_GAP_SAMPLES`` steps: a
   run of no-returns wider than that does not widen it; far ranges widen it as
   the point spacing grows).  ``jump_min`` still bridges the few cm between two
   legs side by side with no return between them: step 3 splits there.
2. Keep a cluster whose chord fits one circle of the known radius: at least
   ``min_points``, chord <= ``max_width`` and a known-radius fit (eq. 12),
   at the radius or ``SINGLE_RADII`` x it, whose RMS residual is <=
   ``max_residual_rms`` (walls and flat clutter fail it).
3. Any other cluster <= ``max_pair_width`` (two legs side by side, pressed
   together in stance, one half hidden behind the other) is split at the index
   where two known-radius fits explain it best, when the range profile has a
   notch there, or ``GAP_NOTCH_SAMPLES`` samples without a return, or
   (``split_model``) two circles explain it under the noise model and better
   than one (``_best_splits``).  Halves of a split without a notch are marked
   ``modelled``: the detector keeps them only where they are
   the tracked person's two legs (a standing pair pressed together, a leg half
   hidden behind the other), never as new candidates (furniture splits as well).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from leg_detector.detection.circle_fit import fit_circles_ls
from leg_detector.detection.scan_points import PointBatch, ScanPoints
from leg_detector.shared.chi_square import chi2_quantile
from leg_detector.shared.noise_model import NoiseModel

MAX_GAP_SAMPLES = 2
NOTCH_MIN = 0.01
NOTCH_PER_M = 0.005
"""Depth of the range notch between two pressed legs: at least 1 cm and five
range-noise standard deviations (k_d = 0.001) at the notch's range."""
GAP_NOTCH_SAMPLES = 2
"""Missing samples (no return, or masked) between two neighbours of a run that
separate two surfaces as a range notch does: the beams went between them.  The
jump threshold's ``jump_min`` bridges such a gap between two legs a few cm
apart (leg_tracker bags: 2-3 empty samples between two legs of 3-5 returns at
2.9-5.8 m, where the range profile shows no notch); a single dropped sample
inside a leg is not one."""
MAX_PAIR_DISTANCE = 0.5
"""m: the farthest apart the two centres of a split cluster may be."""
SINGLE_RADII = (1.0, 1.25)
"""Radii (x the leg radius) at which a cluster may fit one circle (step 2; the
last is tried where the first fails): a trousered leg is wider than the
0.055 m prior until the walker's radius is measured (leg_tracker bags:
0.06-0.08 m)."""
ONE_CIRCLE_RADII = (1.0, 1.25, 1.5)
"""Radii (x the leg radius) of the one-circle model a split is compared with."""
FIT_LIMIT = chi2_quantile(0.999, np.arange(400))
"""0.999 quantile of chi-square(dof), dof = 0..399 (the detector's chi-square
gate): the largest sum of squared residuals (in noise-model variances) of an
accepted two-circle fit without a notch."""


@dataclass(frozen=True)
class ClusteringParams:
    """Scan segmentation settings: the neighbour-distance break threshold, minimum points, maximum width, notch split."""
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
    split_model: bool = True
    """Also split a cluster without a range notch when two circles explain it
    under the noise model and better than one (``_best_splits``); its halves
    are ``ClusterBatch.modelled`` (docs/leg_detector.md, Sides through standing
    and turns)."""

    def check(self) -> str | None:
        """Why these settings are invalid, or None."""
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
        """Cartesian points (n, 2) in the sensor frame."""
        return self.points.xy

    @property
    def n_points(self) -> int:
        """Number of points."""
        return self.points.size

    @property
    def width(self) -> float:
        """Chord from the first to the last point (m)."""
        return chord(self.points.xy)


def chord(xy: np.ndarray) -> float:
    """Distance from the first to the last of ``xy`` (m); 0 for fewer than two points."""
    return float(np.hypot(*(xy[-1] - xy[0]))) if len(xy) > 1 else 0.0


def ragged_rows(starts: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Concatenation of arange(starts[j], starts[j] + counts[j]) over j, without a loop."""
    counts = np.asarray(counts, dtype=np.intp)
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, dtype=np.intp)
    ends = counts.cumsum()
    shift = (np.asarray(starts, dtype=np.intp) - (ends - counts)).repeat(counts)
    return np.arange(total, dtype=np.intp) + shift


@dataclass(frozen=True)
class ClusterBatch:
    """Clusters of a PointBatch: cluster j is the points ``rows[k_j:k_j + counts[j]]``."""

    rows: np.ndarray
    counts: np.ndarray
    scan: np.ndarray
    """(m,) scan of each cluster in the batch."""
    split: np.ndarray
    """(m,) True for a half of a split two-leg cluster."""
    modelled: np.ndarray
    """(m,) for a half of a cluster split without a range notch (``split_model``) the
    index of that cluster's run (its two halves share it), else -1."""

    @property
    def size(self) -> int:
        """Number of clusters."""
        return int(self.counts.shape[0])

    def offsets(self) -> np.ndarray:
        """First row of each cluster in the batch's point arrays."""
        return np.concatenate(([0], self.counts.cumsum()[:-1])).astype(np.intp)


def jump_runs(points: PointBatch, jump_min: float, jump_factor: float) -> tuple[np.ndarray, np.ndarray]:
    """(order, run lengths): ``points`` rows regrouped into runs without a jump,
    scan after scan, each scan's runs in acquisition order.

    In a full turn the run through the last sample continues into the run from
    the first sample when they are neighbours (the 0/360 deg seam); that joined
    run comes first in its scan, as the last run's rows followed by the first's.
    """
    n = points.size
    if n == 0:
        return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
    xy, r, idx, scan = points.xy, points.ranges, points.indices, points.scan
    gap = np.hypot(*np.diff(xy, axis=0).T)
    dphi = np.minimum(np.diff(idx), MAX_GAP_SAMPLES) * points.angle_step[scan[1:]]
    threshold = jump_min + jump_factor * np.minimum(r[:-1], r[1:]) * dphi
    new_scan = np.concatenate(([True], scan[1:] != scan[:-1]))
    breaks = new_scan.copy()
    breaks[1:] |= gap > threshold
    starts = breaks.nonzero()[0]
    lengths = np.diff(np.append(starts, n))
    order = np.arange(n, dtype=np.intp)
    scan_first = new_scan.nonzero()[0]
    scan_last = np.append(scan_first[1:], n) - 1
    runs_in_scan = np.add.reduceat(breaks.astype(np.intp), scan_first)
    s = scan[scan_first]
    seam_dphi = np.minimum(idx[scan_first] + points.scan_size[s] - idx[scan_last], MAX_GAP_SAMPLES) * points.angle_step[s]
    seam_gap = np.hypot(*(xy.take(scan_first, axis=0) - xy.take(scan_last, axis=0)).T)
    seam_limit = jump_min + jump_factor * np.minimum(r[scan_first], r[scan_last]) * seam_dphi
    joined = points.full_turn[s] & (runs_in_scan > 1) & (seam_gap <= seam_limit)
    if not joined.any():
        return order, lengths
    run_of_first = np.searchsorted(starts, scan_first)
    keep_run = np.ones(len(starts), dtype=bool)
    for k in joined.nonzero()[0]:
        first, last = scan_first[k], scan_last[k] + 1
        j0, j1 = run_of_first[k], run_of_first[k] + runs_in_scan[k] - 1
        tail = starts[j1]
        order[first:last] = np.concatenate((np.arange(tail, last), np.arange(first, tail)))
        lengths[j0] += lengths[j1]
        keep_run[j1] = False
    return order, lengths[keep_run]


def _ls_residuals(xy: np.ndarray, counts: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """RMS residual (inf where no converged fit) and centre of the known-radius
    fit (eq. 12) of every ragged cluster of ``xy``."""
    fits = fit_circles_ls(xy, counts, radius)
    good = fits.ok & fits.converged
    return np.where(good, fits.residual_rms, np.inf), np.where(good[:, None], fits.centres, np.nan)


Group = tuple[np.ndarray, np.ndarray, float]
"""Runs (first rows, lengths) of ``xy`` and a factor of the known radius to fit them at."""


def _fits_at(xy: np.ndarray, groups: list[Group], radius: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """(RMS residual, centre) of the known-radius fits (eq. 12) of every group's
    runs at its factor x ``radius``, in one call: a run fitted at f x r is the
    run scaled by 1 / f about the sensor fitted at r, its RMS and centre scaled
    back by f (eq. 12 and its start, eq. 11, are equivariant under scaling)."""
    counts = np.concatenate([g[1] for g in groups]).astype(np.intp)
    scale = np.array([g[2] for g in groups]).repeat([len(g[0]) for g in groups])
    rows = xy.take(ragged_rows(np.concatenate([g[0] for g in groups]), counts), axis=0)
    rms, centre = _ls_residuals(rows / scale.repeat(counts)[:, None], counts, radius)
    rms, centre = rms * scale, centre * scale[:, None]
    out, at = [], 0
    for g in groups:
        out.append((rms[at:at + len(g[0])], centre[at:at + len(g[0])]))
        at += len(g[0])
    return out


def _best_splits(xy: np.ndarray, run_starts: np.ndarray, run_lengths: np.ndarray, radius: float,
                 p: ClusteringParams, sigma2: np.ndarray, samples: np.ndarray,
                 extra: Group | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split index k of every run (rows of ``xy``) into two legs, or -1 (see
    module docstring, step 3), and whether the split has no notch.

    Candidates: two circles of the known radius, one on each side of k (LS,
    eq. 12), each within ``max_residual_rms`` and with a chord <=
    ``max_width``, the centres 1.6 radii (two legs cannot overlap, so two
    halves of one slightly larger leg are not taken for two) to
    ``MAX_PAIR_DISTANCE`` apart, each behind its nearest point (an arc convex
    toward the sensor; a half-hidden leg's visible arc is one); SS_2 =
    k rms_a^2 + (n - k) rms_b^2.  The smallest SS_2 wins among the k where the
    range profile has a notch (one convex leg is U-shaped as seen from the
    sensor, two legs side by side W-shaped); then, marked modelled, among the k
    where ``GAP_NOTCH_SAMPLES`` or more samples are missing between rows k - 1
    and k (``samples``: each row's sample index).  With ``split_model``, without a
    notch (a leg half hidden behind the other, two legs pressed together) the smallest SS_2
    wins if the two circles explain the run under the noise model
    (``sigma2``, per run: the range variance at its range): SS_2 / sigma^2 <=
    the 0.999 quantile of chi-square(n - 4), and better than one circle by the
    Bayesian information criterion, (SS_1 - SS_2) / sigma^2 > 2 ln n (4
    centre coordinates and k against one circle's 3 parameters), SS_1 the
    best one-circle fit over the radii ``ONE_CIRCLE_RADII`` x the leg radius
    (a leg wider than the known radius, real trousers).

    Returns the split indices, the runs split without a notch and the RMS of
    ``extra``'s fits (runs fitted in the same call at their own factor of the radius).
    """
    n_runs = len(run_starts)
    best = np.full(n_runs, -1, dtype=np.intp)
    modelled = np.zeros(n_runs, dtype=bool)
    more: list[Group] = [extra] if extra is not None and len(extra[0]) else []
    if not n_runs:
        return best, modelled, (_fits_at(xy, more, radius)[0][0] if more else np.zeros(0))
    width = int(run_lengths.max())
    col = np.arange(width)
    inside = col[None, :] < run_lengths[:, None]
    rows = np.where(inside, run_starts[:, None] + col[None, :], 0)
    depth = np.where(inside, np.hypot(xy[:, 0].take(rows), xy[:, 1].take(rows)), np.inf)  # padded, (R, L)
    first, last = xy.take(run_starts, axis=0), xy.take(run_starts + run_lengths - 1, axis=0)
    k = col[None, :]
    usable = (k >= p.min_points) & (k <= run_lengths[:, None] - p.min_points)
    kc = np.where(usable, k, p.min_points)
    r_idx = np.arange(n_runs)[:, None]
    with np.errstate(invalid="ignore"):
        chord_a = np.hypot(*(xy.take(rows[r_idx, kc - 1], axis=0) - first[:, None, :]).transpose(2, 0, 1))
        chord_b = np.hypot(*(last[:, None, :] - xy.take(rows[r_idx, kc], axis=0)).transpose(2, 0, 1))
        low_a = np.minimum.accumulate(depth, axis=1)
        low_b = np.minimum.accumulate(depth[:, ::-1], axis=1)[:, ::-1]
        at_k, before_k = depth[r_idx, kc], depth[r_idx, kc - 1]
        notch = np.maximum(before_k, at_k) - np.maximum(low_a[r_idx, kc - 1], low_b[r_idx, kc])
        notched = notch >= np.maximum(NOTCH_MIN, NOTCH_PER_M * at_k)
        missing = samples.take(rows[r_idx, kc]) - samples.take(rows[r_idx, kc - 1]) - 1
        gapped = missing >= GAP_NOTCH_SAMPLES
        good = usable & (chord_a <= p.max_width) & (chord_b <= p.max_width) & (notched | p.split_model)
    run, kk = np.nonzero(good)
    start, n = run_starts[run], run_lengths[run]
    groups: list[Group] = [(np.column_stack((start, start + kk)).ravel(),
                            np.column_stack((kk, n - kk)).ravel(), 1.0)]      # halves a, b, a, b, ...
    if p.split_model and len(run):
        groups += [(run_starts, run_lengths, f) for f in ONE_CIRCLE_RADII]
    if not len(run) and not more:
        return best, modelled, np.zeros(0)
    fitted = _fits_at(xy, groups + more, radius)
    extra_rms = fitted[-1][0] if more else np.zeros(0)
    if not len(run):
        return best, modelled, extra_rms
    rms, centre = fitted[0]
    ra, rb, ca, cb = rms[0::2], rms[1::2], centre[0::2], centre[1::2]
    with np.errstate(invalid="ignore"):
        apart = np.hypot(*(ca - cb).T)
        behind = (np.hypot(*ca.T) > low_a[run, kk - 1]) & (np.hypot(*cb.T) > low_b[run, kk])
        valid = (ra <= p.max_residual_rms) & (rb <= p.max_residual_rms) & (apart >= 1.6 * radius) & (
            notched[run, kk] | ((apart <= MAX_PAIR_DISTANCE) & behind))
    cost = np.full(good.shape, np.inf)
    cost[run[valid], kk[valid]] = (kk * ra * ra + (n - kk) * rb * rb)[valid]
    runs = np.arange(n_runs)
    choice, take = _cheapest(cost, notched)
    best[take] = choice[take]
    choice, gap = _cheapest(cost, gapped)
    gap &= ~take
    best[gap], modelled[gap] = choice[gap], True
    take |= gap
    ask = (~take & np.isfinite(cost).any(axis=1)).nonzero()[0] if p.split_model else runs[:0]
    if len(ask):
        choice = np.argmin(cost[ask], axis=1)
        one = np.min([fitted[1 + j][0] for j in range(len(ONE_CIRCLE_RADII))], axis=0)[ask]
        ss1 = run_lengths[ask] * one * one
        ss2 = cost[ask, choice] / sigma2[ask]
        dof = np.clip(run_lengths[ask] - 4, 1, len(FIT_LIMIT) - 1)
        bic = ((ss1 / sigma2[ask] - ss2) > 2.0 * np.log(run_lengths[ask])) & (ss2 <= FIT_LIMIT[dof])
        best[ask[bic]] = choice[bic]
        modelled[ask[bic]] = True
    return best, modelled, extra_rms


def _cheapest(cost: np.ndarray, allowed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per run (row of ``cost``, inf where no valid split) the split index of least cost
    among the ``allowed`` ones, and whether there is one."""
    masked = np.where(allowed, cost, np.inf)
    choice = np.argmin(masked, axis=1)
    return choice, np.isfinite(masked[np.arange(len(cost)), choice])


def cluster_batch(points: PointBatch, radius: float, params: ClusteringParams = ClusteringParams(),
                  noise: NoiseModel | None = None) -> ClusterBatch:
    """Leg (or cylinder) clusters of radius ``radius`` in every scan of ``points``
    (already masked), all scans at once; clusters in each scan's run order, a
    split run giving its two halves in order."""
    p = params
    order, lengths = jump_runs(points, p.jump_min, p.jump_factor)
    xy = points.xy.take(order, axis=0)
    starts = np.concatenate(([0], lengths.cumsum()[:-1])).astype(np.intp) if len(lengths) else lengths
    last = starts + lengths - 1
    with np.errstate(invalid="ignore"):
        width = (np.hypot(*(xy.take(last, axis=0) - xy.take(starts, axis=0)).T) if len(lengths)
                 else np.zeros(0))
    candidate = (lengths >= p.min_points) & (width <= p.max_pair_width)
    one = (candidate & (width <= p.max_width)).nonzero()[0]
    single = np.zeros(len(lengths), dtype=bool)
    if len(one) and not np.isfinite(p.max_residual_rms):
        single[one] = True          # no residual gate (a caller that trims and gates its clusters itself)
    elif len(one):
        rms, _ = _ls_residuals(xy.take(ragged_rows(starts[one], lengths[one]), axis=0), lengths[one], radius)
        single[one] = rms <= p.max_residual_rms
    retry = one[~single[one]]
    two = (candidate & ~single & (lengths >= 2 * p.min_points)).nonzero()[0]
    k = np.full(len(lengths), -1, dtype=np.intp)
    modelled = np.zeros(len(lengths), dtype=bool)
    if len(two) or len(retry):
        at = np.hypot(*xy.take(starts[two] + lengths[two] // 2, axis=0).T)
        model = NoiseModel() if noise is None else noise
        sigma2 = model.range_std(at) ** 2
        k[two], modelled[two], wide = _best_splits(xy, starts[two], lengths[two], radius, p, sigma2,
                                                   points.indices.take(order),
                                                   (starts[retry], lengths[retry], SINGLE_RADII[-1]))
        single[retry] = wide <= p.max_residual_rms
        k[single] = -1
    pair = k >= 0
    # each kept run yields one cluster (single) or two (pair), in run order
    kept = (single | pair).nonzero()[0]
    n_out = np.where(pair[kept], 2, 1)
    c_start = starts[kept].repeat(n_out)
    c_len = lengths[kept].repeat(n_out)
    c_pair = pair[kept].repeat(n_out)
    c_modelled = (np.where(modelled & pair, np.arange(len(lengths)), -1)[kept]).repeat(n_out)
    second = np.zeros(len(c_start), dtype=bool)
    second[n_out.cumsum()[n_out == 2] - 1] = True
    kk = k[kept].repeat(n_out)
    c_start = np.where(second, c_start + kk, c_start)
    c_len = np.where(c_pair, np.where(second, c_len - kk, kk), c_len)
    rows = order[ragged_rows(c_start, c_len)]
    scan = points.scan[order[c_start]] if len(c_start) else np.zeros(0, dtype=np.intp)
    return ClusterBatch(rows, c_len.astype(np.intp), scan, c_pair, c_modelled)


def segment_clusters(points: ScanPoints, radius: float, params: ClusteringParams = ClusteringParams(),
                     scan_size: int = 0) -> list[Cluster]:
    """Leg (or cylinder) clusters of radius ``radius`` among ``points`` (already
    masked): :func:`cluster_batch` on a batch of one.

    ``scan_size`` (the scan's sample count) is needed only to join the 0/360 deg seam.
    """
    batch = PointBatch.of_scan_points(points, scan_size)
    clusters = cluster_batch(batch, radius, params)
    out, at = [], 0
    for n, split in zip(clusters.counts, clusters.split):
        out.append(Cluster(points.subset(clusters.rows[at:at + n]), bool(split)))
        at += n
    return out
