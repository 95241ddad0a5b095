"""A sensor's noise measured from its own scans (pure: numpy, no rclpy).

The paper's model (Duong & Suh 2021, eq. 1-4) gives each return a range error
of standard deviation ``R_d`` and a bearing error of standard deviation
``R_phi``.  A static surface seen along bearing ``phi`` at range ``r(phi)``
reads, scan after scan, ``r + e_d + r'(phi) e_phi`` (first order), so the
scan-to-scan variance of a static bin is

    s^2 = sigma_0^2 + k^2 r^2 + r'^2 R_phi^2                            (A)

with ``R_d^2 = sigma_0^2 + (k r)^2``.  :class:`NoiseEstimator` stacks windows
of ``window`` consecutive scans, keeps the bins that are static over the
window (returns in at least ``MIN_BIN_SAMPLES`` of its scans, away from range
jumps, spread within the chi-square gate of the current fit), takes each bin's
sample variance s^2 (chi-square with n_i - 2 dof about (A) for n_i returns,
after a straight line in time is removed), its mean range and the slope r' of
the mean profile, and solves (A) for (sigma_0^2, k^2, R_phi^2) by iteratively
reweighted non-negative least squares (weights dof / predicted^2, the variance
of a sample variance being 2 sigma^4 / dof).  The sampling errors come
from the same weighted normal equations.

It also reports the range quantisation (the coarsest step that every finite
range of a range band is a multiple of), the scan period from the stamps
(median difference; turns missed when a difference is ~ 2 periods or more) and
``scan_time`` against it.

Moving sensors see few static bins; then no estimate is given
(:meth:`NoiseEstimator.estimate` returns the last one or None) and
:func:`residual_scale` -- the chi-square per dof of circle fits under a noise
model -- says how far a model is from what the fits see.
"""
from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Protocol, cast

import numpy as np

from leg_detector.shared.chi_square import chi2_quantile
from leg_detector.shared.noise_model import NoiseModel

DEFAULT_WINDOW = 6
"""Scans per window: s^2 has window - 2 = 4 dof; a short window keeps people
who stand still for a moment from passing as static."""
MIN_BIN_SAMPLES = 4
"""Returns of a bin within a window needed for its spread (s^2 then has >= 2
dof): a sensor that drops returns at random (a YDLidar X4 misses 40 % of its
bins) still gives static bins."""
MIN_STATIC_BINS = 400
"""Static bin-windows needed before an estimate is given."""
EDGE_JUMP = 0.05
"""m: a bin whose mean range differs from a neighbour's by more than this plus
``EDGE_SLOPE`` x its range is at an edge (mixed pixels, occlusion): left out."""
EDGE_SLOPE = 0.03
MAX_ROWS = 20_000
"""Most recent static bin-windows kept for the fit (a bounded, tracking memory)."""
TRACKING_STRIDE = 3
"""Once measured, the static bins of one window in this many are taken (the cost of tracking)."""
FIT_ROWS = 5000
"""At most this many of them (an even subsample) enter one fit."""
QUANTISATION_STEPS = (0.0001, 0.0002, 0.0005, 0.001, 0.002, 0.004, 0.005, 0.008, 0.01, 0.016, 0.02)
"""Candidate range steps (m), finest first."""
QUANT_SCANS = 8
"""Scans kept for the quantisation check."""
RANGE_BANDS = (0.0, 1.0, 2.0, 4.0, 8.0, np.inf)


class ScanLike(Protocol):
    """What :meth:`NoiseEstimator.add_many` reads of a scan (lidar_driver.scan.Scan)."""

    ranges: np.ndarray
    angle_increment: float
    stamp: float
    scan_time: float
    range_min: float
    range_max: float


@dataclass(frozen=True)
class NoiseEstimate:
    """A sensor's measured noise: eq. (A)'s parameters with their standard errors."""

    range_noise_per_m: float
    """k of R_d^2 = sigma_0^2 + (k d)^2."""
    range_noise_floor: float
    """sigma_0 (m): the range-independent part (quantisation, electronics)."""
    angle_noise_deg: float
    """R_phi (deg)."""
    range_noise_per_m_se: float
    range_noise_floor_se: float
    angle_noise_deg_se: float
    static_bins: int
    """Static bin-windows the fit used."""
    range_span: tuple[float, float]
    """(min, max) mean range of the static bins (m): where the model was measured."""
    range_steps: dict[str, float] = field(default_factory=dict)
    """Range band 'lo-hi' (m) -> quantisation step (m), 0 when finer than 0.1 mm."""
    scan_period: float = float("nan")
    """Median stamp difference of consecutive scans (s)."""
    missed_turns: int = 0
    scan_time_reported: float = float("nan")
    """The scans' own ``scan_time`` (s), to compare with ``scan_period``."""

    def model(self, floor: bool = True) -> NoiseModel:
        """The measured :class:`NoiseModel` (without ``floor``: k and R_phi only)."""
        k = max(self.range_noise_per_m, 1e-6)
        return NoiseModel(k, self.angle_noise_deg, self.range_noise_floor if floor else 0.0)

    def as_dict(self) -> dict[str, object]:
        """JSON-ready figures (summaries, diagnostics)."""
        return {"range_noise_per_m": self.range_noise_per_m, "range_noise_per_m_se": self.range_noise_per_m_se,
                "range_noise_floor_m": self.range_noise_floor, "range_noise_floor_se": self.range_noise_floor_se,
                "angle_noise_deg": self.angle_noise_deg, "angle_noise_deg_se": self.angle_noise_deg_se,
                "static_bins": self.static_bins, "range_span_m": list(self.range_span),
                "range_steps_m": dict(self.range_steps), "scan_period_s": self.scan_period,
                "missed_turns": self.missed_turns, "scan_time_reported_s": self.scan_time_reported}


def static_bin_rows(ranges: np.ndarray, angle_increment: float, min_samples: int = MIN_BIN_SAMPLES) -> np.ndarray:
    """(m, 5) rows (s^2, mean range, slope^2, dof, complete) of the bins static over a window.

    ``ranges`` is (window, n): the same bins of consecutive scans; s^2 is the
    variance of a bin's returns about their straight line in time (n_i - 2 dof
    for n_i returns), so a sensor that moves smoothly (a robot) still measures
    its noise.  A bin is a candidate when it and both neighbours have at least
    ``min_samples`` returns in the window (all of a shorter window; a sensor
    that drops returns at random still gives static bins) and its mean range
    is within ``EDGE_JUMP + EDGE_SLOPE r`` of both neighbours' (the slope r' =
    dr/dphi comes from those neighbours' means; its own noise, s_l^2 / n_l +
    s_r^2 / n_r over 4 dphi^2, is subtracted from r'^2).  ``complete`` is 1
    where the three bins returned in every scan.  Moving objects are left to
    the caller's variance gate."""
    r = np.asarray(ranges, dtype=np.float64)
    return static_bin_rows_many(r[None], [angle_increment], min_samples)[0]


def static_bin_rows_many(ranges: np.ndarray, angle_increments: Sequence[float],
                         min_samples: int = MIN_BIN_SAMPLES) -> list[np.ndarray]:
    """:func:`static_bin_rows` of each window of ``ranges`` (windows, window, n), in one
    pass over all of them (each bin's arithmetic is its own: the same rows)."""
    r = np.asarray(ranges, dtype=np.float64)
    k, w, n = r.shape
    if w < 3 or n < 3:
        return [np.zeros((0, 5)) for _ in range(k)]
    finite = np.isfinite(r)
    count = finite.sum(axis=1)
    enough = count >= max(3, min(min_samples, w))
    t = np.arange(w, dtype=np.float64) - 0.5 * (w - 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        filled = np.where(finite, r, 0.0)
        mean = np.where(enough, filled.sum(axis=1) / count, np.nan)
        t_bar = (t @ finite) / count               # 0 where every scan returned; one product per window
        trend = ((t @ filled) - count * t_bar * mean) / (((t * t) @ finite) - count * t_bar * t_bar)
        resid = np.where(finite, filled - mean[:, None, :] - (t[None, :, None] - t_bar[:, None, :])
                         * trend[:, None, :], 0.0)
        var = np.where(enough, (resid * resid).sum(axis=1) / (count - 2), np.nan)
        left, right = mean[:, :-2], mean[:, 2:]
        mid = mean[:, 1:-1]
        tol = EDGE_JUMP + EDGE_SLOPE * mid
        smooth = (np.abs(left - mid) <= tol) & (np.abs(right - mid) <= tol)
        scaled = var * (w / count)                          # var x window / n_i: var where every scan returned
    dphi = [abs(float(a)) for a in angle_increments]
    slope = (right - left) / np.array([2.0 * d for d in dphi])[:, None]
    v = var[:, 1:-1]
    slope_noise = (scaled[:, :-2] + scaled[:, 2:]) / np.array([4.0 * w * d * d for d in dphi])[:, None]
    keep = smooth & np.isfinite(v) & np.isfinite(slope) & (mid > 0.0)
    g2 = np.maximum(slope[keep] ** 2 - slope_noise[keep], 0.0)
    full = count == w
    complete = full[:, :-2] & full[:, 1:-1] & full[:, 2:]
    rows = np.column_stack((v[keep], mid[keep], g2, count[:, 1:-1][keep] - 2.0, complete[keep]))
    return np.split(rows, np.cumsum(np.count_nonzero(keep, axis=1))[:-1])


def fit_noise_rows(rows: np.ndarray, gate: float = 0.999, iterations: int = 4
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Eq. (A) by iteratively reweighted NNLS over rows (s^2, r, r'^2, dof, ...):
    (theta = (sigma_0^2, k^2, R_phi^2 in rad^2), their covariance, the rows kept),
    or None when too few rows.  A row's weight is dof / predicted^2 relative
    to the largest dof's (the variance of a sample variance is 2 sigma^4 /
    dof); rows whose s^2 exceeds the ``gate`` quantile of predicted x
    chi2(dof) / dof (something moved) are dropped."""
    if len(rows) < 10:
        return None
    s2, r, g2, dof = rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3]
    upper = _chi2_per_dof_rows(gate, dof)
    relative = dof / dof.max()
    design = np.column_stack((np.ones_like(r), r * r, g2))
    keep = s2 <= _middle(s2, quantile=True) * 4.0    # a start free of the movers
    theta = np.zeros(3)
    for _ in range(iterations):
        if keep.sum() < 10:
            return None
        a, b = np.compress(keep, design, axis=0), s2[keep]      # np.compress: the rows' gather, faster
        pred = a @ theta if theta.any() else np.full(len(b), max(_middle(b), 1e-12))
        theta = _weighted_nnls(a, b, relative[keep] / np.maximum(pred, 1e-12) ** 2)
        pred_all = design @ theta
        keep = s2 <= upper * np.maximum(pred_all, 1e-12)
    a = np.compress(keep, design, axis=0)
    pred = np.maximum(a @ theta, 1e-12)
    info = (a / pred[:, None] ** 2 * (dof[keep] / 2.0)[:, None]).T @ a
    try:
        cov = np.linalg.inv(info)
    except np.linalg.LinAlgError:
        cov = np.full((3, 3), np.nan)
    return theta, cov, keep


def _middle(x: np.ndarray, quantile: bool = False) -> float:
    """``np.median(x)`` (``quantile``: ``np.quantile(x, 0.5)``) of a 1-d array of finite
    floats, the same value from one partition: for odd n both are the middle value, for
    even n the middle pair (a, b) gives the median's (a + b) / 2 and the quantile's
    linear interpolation b - (b - a) * 0.5."""
    n = len(x)
    k = (n - 1) // 2
    if n % 2:
        return float(np.partition(x, k)[k])
    pair = np.partition(x, (k, k + 1))
    a, b = float(pair[k]), float(pair[k + 1])
    return b - (b - a) * 0.5 if quantile else (a + b) / 2.0


def _chi2_per_dof_rows(gate: float, dof: np.ndarray) -> np.ndarray:
    """Per row, the ``gate`` quantile of chi-square(dof) / dof (dof small integers)."""
    d = dof.astype(np.int64)
    table = np.array([_chi2_per_dof(gate, int(k)) if k > 0 else np.inf for k in range(int(d.max()) + 1)])
    return table[d]


@lru_cache(maxsize=64)
def _chi2_per_dof(gate: float, dof: int) -> float:
    """The ``gate`` quantile of chi-square(dof) / dof."""
    return float(chi2_quantile(gate, dof)) / dof


def _weighted_nnls(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """argmin over theta >= 0 of sum w (a theta - b)^2, from the weighted normal
    equations G theta = h alone, so the cost does not grow with the rows."""
    aw = a * w[:, None]
    g = aw.T @ a
    h = aw.T @ b
    scale = np.sqrt(np.maximum(g.diagonal(), 1e-300))
    gs = g / (scale[:, None] * scale[None, :]) + _ridge(len(g))   # equilibrated: the columns differ by orders of magnitude
    try:
        np.linalg.cholesky(gs)
    except np.linalg.LinAlgError:
        return np.zeros(a.shape[1])
    return nonnegative_quadratic_minimum(gs, h / scale) / scale


@lru_cache(maxsize=8)
def _ridge(k: int) -> np.ndarray:
    """1e-12 I_k, the equilibrated normal matrix's ridge (read-only, shared)."""
    out = 1e-12 * np.eye(k)
    out.flags.writeable = False
    return out


def nonnegative_quadratic_minimum(g: np.ndarray, h: np.ndarray) -> np.ndarray:
    """argmin over theta >= 0 of theta^T G theta - 2 h^T theta for a small positive
    definite G (NNLS in normal-equation form), exactly: the minimum is the
    unconstrained one on its support S (theta_S = G_SS^-1 h_S >= 0), so it is the
    best of the feasible ones over every support, 2^k solves of size <= k (k = 3
    here: 7 tiny solves in one stacked call per size, no iteration)."""
    k = len(h)
    solved: dict[int, tuple[np.ndarray, bool]] = {}       # mask -> (theta_S, any of it negative)
    for masks, rows, cols in _supports_by_size(k):
        theta = np.linalg.solve(g[rows, cols], h[rows])[:, :, 0]
        negatives = cast(list[bool], (theta < 0.0).any(axis=1).tolist())
        solved.update(zip(masks, zip(theta, negatives)))
    best, best_cost, best_s = None, 0.0, None
    for mask, s in _supports(k):
        theta_s, negative = solved[mask]
        if negative:
            continue
        cost = -float(h.take(s) @ theta_s)        # theta^T G theta - 2 h^T theta at theta_S
        if cost < best_cost:
            best_cost, best, best_s = cost, theta_s, s
    out = np.zeros(k)
    if best is not None:
        out[best_s] = best
    return out


@lru_cache(maxsize=8)
def _supports(k: int) -> tuple[tuple[int, np.ndarray], ...]:
    """(mask, its support's indices) of every non-empty support of k variables, masks in order."""
    return tuple((mask, np.array(_support(mask, k))) for mask in range(1, 1 << k))


def _support(mask: int, k: int) -> list[int]:
    """The indices of the set bits of ``mask`` (a support of k variables)."""
    return [i for i in range(k) if mask >> i & 1]


@lru_cache(maxsize=8)
def _supports_by_size(k: int) -> tuple[tuple[tuple[int, ...], np.ndarray, np.ndarray], ...]:
    """Per support size m: (the supports' masks, (n, m, m) row and column indices of
    their G_SS blocks), for stacked solves."""
    out = []
    for m in range(1, k + 1):
        masks = tuple(mask for mask in range(1, 1 << k) if mask.bit_count() == m)
        idx = np.array([_support(mask, k) for mask in masks])
        out.append((masks, idx[:, :, None], idx[:, None, :]))
    return tuple(out)


def _se_of_root(value: float, var: float) -> float:
    """Standard error of sqrt(x) from that of x (delta method; at x = 0 the
    square root of the bound)."""
    if not np.isfinite(var):
        return float("nan")
    sd = np.sqrt(max(var, 0.0))
    return float(sd / (2.0 * np.sqrt(value))) if value > sd else float(np.sqrt(sd))


def range_steps(ranges: np.ndarray) -> dict[str, float]:
    """Per range band, the coarsest of ``QUANTISATION_STEPS`` that >= 99 % of the
    band's finite ranges are multiples of (float32 rounding allowed); 0 = none."""
    return steps_of_counts(*range_step_counts(ranges))


def range_step_counts(ranges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(per range band the finite positive ranges (bands,), of them the multiples of
    each of ``QUANTISATION_STEPS`` (bands, steps)): counts, so the scans of a check
    are counted once each and summed (:func:`steps_of_counts`)."""
    r = np.asarray(ranges, dtype=np.float64)
    r = np.sort(r[np.isfinite(r) & (r > 0)])
    steps = np.array(QUANTISATION_STEPS)
    frac = r[None, :] / steps[:, None]          # every candidate step at once
    multiple = np.abs(frac - np.round(frac)) < 0.02 + 1e-6 * frac
    ends = np.searchsorted(r, np.array(RANGE_BANDS[1:]), side="left")    # band i: [RANGE_BANDS[i], RANGE_BANDS[i+1])
    starts = np.concatenate(([0], ends[:-1]))
    counts = np.array([np.count_nonzero(multiple[:, a:b], axis=1) for a, b in zip(starts.tolist(), ends.tolist())])
    return ends - starts, counts


def steps_of_counts(sizes: np.ndarray, counts: np.ndarray) -> dict[str, float]:
    """:func:`range_steps` from :func:`range_step_counts` (summed over scans): a band of
    at least 50 ranges gets the coarsest step whose share of multiples is >= 99 %."""
    out: dict[str, float] = {}
    for lo, hi, n, count in zip(RANGE_BANDS[:-1], RANGE_BANDS[1:], sizes.tolist(), counts):
        if n < 50:
            continue
        fits = np.flatnonzero(count / n >= 0.99)
        out[f"{lo:g}-{hi:g}"] = QUANTISATION_STEPS[fits[-1]] if len(fits) else 0.0
    return out


def scan_period(stamps: np.ndarray) -> tuple[float, int]:
    """(median stamp difference, number of missed turns) of consecutive scans."""
    d = np.diff(np.asarray(stamps, dtype=np.float64))
    d = d[d > 0]
    if not len(d):
        return float("nan"), 0
    period = float(np.median(d))
    missed = int(np.sum(np.maximum(np.round(d / period) - 1, 0)))
    return period, missed


class StaticRows:
    """Static bin-windows, the most recent ``max_rows`` of them (a bounded, tracking memory)."""

    def __init__(self, max_rows: int) -> None:
        self.max_rows = max_rows
        self._blocks: deque[np.ndarray] = deque()
        self.size = 0

    def add(self, rows: np.ndarray) -> None:
        """One window's rows; the oldest windows go while the rest hold ``max_rows``."""
        if not len(rows):
            return
        self._blocks.append(rows)
        self.size += len(rows)
        while self.size - len(self._blocks[0]) >= self.max_rows:
            self.size -= len(self._blocks.popleft())

    def stacked(self) -> np.ndarray:
        """All rows held, oldest first."""
        return np.concatenate(list(self._blocks)) if self._blocks else np.zeros((0, 5))


class NoiseEstimator:
    """Streaming estimate of one sensor's noise: ``add(ranges, angle_increment,
    stamp)`` per scan, ``estimate()`` whenever wanted.  Scans of a different
    size start a new window."""

    def __init__(self, window: int = DEFAULT_WINDOW, min_static_bins: int = MIN_STATIC_BINS,
                 max_rows: int = MAX_ROWS) -> None:
        self.window, self.min_static_bins, self.max_rows = window, min_static_bins, max_rows
        self._scans: list[np.ndarray] = []
        self._limits: list[tuple[float, float]] = []
        """(range_min, range_max) of each of ``_scans``."""
        self._ready: list[tuple[int, list[np.ndarray], list[tuple[float, float]], float]] = []
        """(window number, scans, their limits, angle increment) of the completed windows
        whose static bins are still to be found (``_ingest``)."""
        self._increment = 0.0
        self._rows = StaticRows(max_rows)
        """The rows of bins that returned in every scan of their window."""
        self._partial = StaticRows(max_rows)
        """The rows of bins with ``MIN_BIN_SAMPLES`` or more returns but not all."""
        self._stamps: deque[float] = deque(maxlen=2000)
        self._quant: deque[tuple[np.ndarray, np.ndarray]] = deque(maxlen=QUANT_SCANS)
        """range_step_counts of the scans kept for the quantisation check."""
        self._scan_time = float("nan")
        self.windows = 0
        """Complete windows seen."""
        self._cached: NoiseEstimate | None = None
        self._dirty = False
        self._quant_added = 0
        self._steps_of = -1
        self._steps: dict[str, float] = {}

    def add(self, ranges: np.ndarray, angle_increment: float, stamp: float, scan_time: float = float("nan"),
            range_min: float = 0.0, range_max: float = np.inf) -> bool:
        """One scan; True when it completed a window (new rows for the fit).
        Ranges outside [range_min, range_max] count as no return."""
        done = self._push(ranges, angle_increment, stamp, scan_time, range_min, range_max)
        if self._ready:
            self._ingest()
        return done

    def add_many(self, scans: Iterator[ScanLike], due: Callable[[int], bool]) -> tuple[int, bool]:
        """:meth:`add` of the scans ``scans`` gives, in order, up to and including the
        first one that completes a window for which ``due(windows)`` holds (the caller
        estimates there, before the next scan): (scans taken, whether it stopped at such
        a window).  The static bins of the windows it completes are found in one pass
        over all of them."""
        taken, stopped = 0, False
        for s in scans:
            taken += 1
            if self._push(s.ranges, s.angle_increment, s.stamp, s.scan_time, s.range_min, s.range_max) \
                    and due(self.windows):
                stopped = True
                break
        if self._ready:
            self._ingest()
        return taken, stopped

    def _push(self, ranges: np.ndarray, angle_increment: float, stamp: float, scan_time: float,
              range_min: float, range_max: float) -> bool:
        """One scan into the current window; True when it completed one (kept in
        ``_ready`` unless tracking leaves it out: TRACKING_STRIDE)."""
        r = np.asarray(ranges, dtype=np.float64)
        self._stamps.append(float(stamp))
        self._scan_time = float(scan_time)
        scans = self._scans
        if scans and (len(r) != len(scans[0]) or angle_increment != self._increment):
            scans = self._scans = []
            self._limits = []
        self._increment = float(angle_increment)
        scans.append(r)
        self._limits.append((max(range_min, 1e-6), range_max))
        if len(scans) < self.window:
            return False
        self.windows += 1
        if self._cached is None or not self.windows % TRACKING_STRIDE:
            self._ready.append((self.windows, scans, self._limits, self._increment))
        self._scans, self._limits = [], []   # measured: one window in TRACKING_STRIDE keeps the model tracked
        return True

    def _ingest(self) -> None:
        """The static bins of the ``_ready`` windows into the fit's rows, in order (the
        windows of one scan size in one pass), and their first scans into the
        quantisation check."""
        ready, self._ready = self._ready, []
        while ready:
            n = len(ready[0][1][0])
            same = 1
            while same < len(ready) and len(ready[same][1][0]) == n:
                same += 1
            group, ready = ready[:same], ready[same:]
            w = len(group[0][1])
            stack = np.concatenate([r for _, scans, _, _ in group for r in scans]).reshape(len(group), w, n)
            lo, hi = np.array([limits for _, _, limits, _ in group]).transpose(2, 0, 1)
            with np.errstate(invalid="ignore"):         # out of [range_min, range_max]: no return
                outside = ~((stack >= lo[:, :, None]) & (stack <= hi[:, :, None]))
            if outside.any():
                stack = np.where(outside, np.inf, stack)
            found = static_bin_rows_many(stack, [increment for _, _, _, increment in group])
            for (windows, _, _, _), first, rows in zip(group, stack[:, 0], found):
                if len(self._quant) < QUANT_SCANS or windows % 16 == 0:
                    self._quant.append(range_step_counts(first))
                    self._quant_added += 1
                if len(rows):
                    complete = rows[:, 4] > 0.0
                    self._rows.add(rows.compress(complete, axis=0))
                    self._partial.add(rows.compress(~complete, axis=0))
                    self._dirty = True

    @property
    def static_rows(self) -> int:
        """Static bin-windows held."""
        return self._rows.size + self._partial.size

    def estimate(self) -> NoiseEstimate | None:
        """The current estimate (None until ``min_static_bins`` static bins fit).
        Bins with a return in every scan of their window are used alone while
        they are the majority; where they are not (a sensor that drops returns
        at random), the bins with ``MIN_BIN_SAMPLES`` returns join them."""
        if not self._dirty:
            return self._cached
        self._dirty = False
        rows = self._rows.stacked()
        if 2 * len(rows) < self._rows.size + self._partial.size:
            rows = np.concatenate((rows, self._partial.stacked()))
        fitted = self._fit(rows)
        if fitted is None:
            return self._cached
        rows, theta, cov, keep = fitted
        period, missed = scan_period(np.array(self._stamps))
        r_kept = rows[keep, 1]
        if self._steps_of != self._quant_added:
            self._steps = steps_of_counts(np.sum([n for n, _ in self._quant], axis=0),
                                          np.sum([c for _, c in self._quant], axis=0)) if self._quant else {}
            self._steps_of = self._quant_added
        steps = self._steps
        floor2, k2, phi2 = (float(v) for v in theta)
        self._cached = NoiseEstimate(
            range_noise_per_m=float(np.sqrt(k2)), range_noise_floor=float(np.sqrt(floor2)),
            angle_noise_deg=float(np.rad2deg(np.sqrt(phi2))),
            range_noise_per_m_se=_se_of_root(k2, cov[1, 1]),
            range_noise_floor_se=_se_of_root(floor2, cov[0, 0]),
            angle_noise_deg_se=float(np.rad2deg(_se_of_root(phi2, cov[2, 2]))),
            static_bins=int(keep.sum()), range_span=(float(r_kept.min()), float(r_kept.max())),
            range_steps=steps, scan_period=period, missed_turns=missed, scan_time_reported=self._scan_time)
        return self._cached

    def _fit(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """(rows fitted, theta, covariance, rows kept) of eq. (A) over an even
        subsample of at most ``FIT_ROWS`` of ``rows`` (the fit's cost stays
        bounded), or None when fewer than ``min_static_bins`` of them fit."""
        if len(rows) > FIT_ROWS:
            rows = rows[:: -(-len(rows) // FIT_ROWS)]
        fitted = fit_noise_rows(rows)
        if fitted is None or fitted[2].sum() < self.min_static_bins:
            return None
        return (rows, *fitted)


def estimate_noise(ranges: np.ndarray, angle_increment: float, stamps: np.ndarray | None = None,
                   window: int = DEFAULT_WINDOW, min_static_bins: int = MIN_STATIC_BINS,
                   scan_time: float = float("nan")) -> NoiseEstimate | None:
    """Offline: the estimate over (scans, n) ``ranges`` of one sensor (consecutive scans)."""
    est = NoiseEstimator(window, min_static_bins, max_rows=10**9)
    stamps = np.arange(len(ranges), dtype=np.float64) if stamps is None else np.asarray(stamps)
    for r, t in zip(np.asarray(ranges), stamps):
        est.add(r, angle_increment, float(t), scan_time)
    return est.estimate()


def residual_scale(chi2: np.ndarray, n_points: np.ndarray) -> float:
    """Median over circle fits of chi2 / (n - 2), divided by the median of a
    chi-square per dof (so 1 when the noise model is right, s^2 when the real
    noise is s times the model's): how far a model is from what the fits see."""
    dof = np.asarray(n_points) - 2
    c = np.asarray(chi2, dtype=np.float64)
    ok = (dof >= 1) & np.isfinite(c)
    if not ok.any():
        return float("nan")
    per_dof = c[ok] / dof[ok]
    median_ref = chi2_quantile(0.5, dof[ok]) / dof[ok]
    return float(np.median(per_dof) / np.median(median_ref))
