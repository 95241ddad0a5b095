"""Whether the sensor sees a still scene: the share of its bins whose range stays put
from one scan to the next.

A still sensor's background (walls, furniture) returns the same range scan after
scan; the walker covers a few bins.  A sensor on a moving robot sees every range
change.  Per scan, the share of the bins finite in both scans whose range changed by
less than ``STILL_STEP`` (m); the scene moves while the median share of the last
``WINDOW`` shares (one every ``EVERY`` scans) is below ``STILL_SHARE``.  Measured on the shared leg_tracker bags
(docs/leg_detector.md): still lasers 0.81-0.98 (10th percentile >= 0.81, median
>= 0.89: positive_1-7, demo_stationary_simple_environment), the three lasers of
negative_2_three_lasers (a moving robot) 0.14-0.52 (median 0.25-0.35).
"""
from __future__ import annotations

from collections import deque

import numpy as np

STILL_STEP = 0.03
"""m: a bin whose range changed less than this between two scans is still (noise is a few mm)"""
STILL_SHARE = 0.65
"""the median still share below which the scene moves (between the moving robot's 0.52 and the
still lasers' 0.81)"""
WINDOW = 8
"""shares the median takes (24 scans, 2.4-3.2 s at 7.5-10 Hz)"""
EVERY = 3
"""a share is taken on every EVERY-th scan"""
MAX_RANGE = 1e6
"""m: a larger range (inf) is no return"""


ScanRanges = tuple[np.ndarray, float, float]
"""A scan's ranges, range_min and range_max."""


def still_share(ranges: np.ndarray, previous: np.ndarray) -> float:
    """Share of the bins finite in both scans whose range changed by less than STILL_STEP (NaN: none)."""
    change = np.abs(ranges - previous)          # NaN where either has no return (NaN, not inf)
    n = int(np.count_nonzero(change == change))
    return float(np.count_nonzero(change < STILL_STEP)) / n if n else float("nan")


def still_shares(ranges: np.ndarray, previous: np.ndarray) -> list[float]:
    """:func:`still_share` of each row of ``ranges`` (k, n) against the same row of ``previous``."""
    change = np.abs(ranges - previous)
    finite = (change == change).sum(axis=1).tolist()
    still = (change < STILL_STEP).sum(axis=1).tolist()
    return [float(s) / n if n else float("nan") for s, n in zip(still, finite)]


class SceneMotion:
    """Per scan of one sensor, in order: ``update(ranges)``; ``moving`` tells whether the
    scene moves (a moving sensor); False until a share is known.  The share is taken on
    every ``EVERY``-th scan (against the scan before it): the scene's motion changes over
    seconds, and a share costs ~30 us (720 bins), a skipped scan nothing.  A batch of
    scans: ``planned_shares`` of all of them at once, then ``advance`` scan by scan."""

    def __init__(self) -> None:
        self._previous: ScanRanges | None = None
        """the last scan's"""
        self._shares: deque[float] = deque(maxlen=WINDOW)
        self.moving = False
        self.scans = 0
        """scans seen"""
        self.moving_scans = 0
        """of them, those after which the scene moved"""

    def update(self, ranges: np.ndarray, range_min: float = 0.0, range_max: float = np.inf) -> bool:
        """This scan's ranges (returns outside [range_min, range_max], or not finite, count as
        none): ``moving`` after it."""
        scan = (ranges, range_min, range_max)
        return self.advance(scan, self.planned_shares([scan])[0])

    def planned_shares(self, scans: list[ScanRanges]) -> list[float | None]:
        """The share ``update`` takes at each of the next ``scans`` (in order; None: none
        taken there), all of them in one batch per scan size."""
        pairs: dict[tuple[int, ...], list[tuple[int, ScanRanges, ScanRanges]]] = {}
        previous = self._previous
        for k, scan in enumerate(scans):
            if (self.scans + k) % EVERY == 0 and previous is not None and previous[0].shape == scan[0].shape:
                pairs.setdefault(scan[0].shape, []).append((k, scan, previous))
            previous = scan
        out: list[float | None] = [None] * len(scans)
        for group in pairs.values():
            if len(group) == 1:               # one scan (the live node's): no stacking
                (k, scan, previous), = group
                out[k] = still_share(_returns(*scan), _returns(*previous))
                continue
            now = _stacked_returns([scan for _, scan, _ in group])
            before = _stacked_returns([prev for _, _, prev in group])
            for (k, _, _), share in zip(group, still_shares(now, before)):
                out[k] = share
        return out

    def advance(self, scan: ScanRanges, share: float | None) -> bool:
        """:meth:`update` of ``scan`` given its planned share: ``moving`` after it."""
        self._previous = scan
        if share is not None and share == share:
            self._shares.append(share)
            ordered = sorted(self._shares)
            k = len(ordered)
            median = ordered[k // 2] if k % 2 else 0.5 * (ordered[k // 2 - 1] + ordered[k // 2])
            self.moving = median < STILL_SHARE
        self.scans += 1
        self.moving_scans += self.moving
        return self.moving


def _returns(ranges: np.ndarray, range_min: float, range_max: float) -> np.ndarray:
    """``ranges`` with NaN where there is no return (outside [range_min, range_max], not finite)."""
    r = np.asarray(ranges, dtype=np.float64)
    return np.where((r >= range_min) & (r <= min(range_max, MAX_RANGE)), r, np.nan)


def _stacked_returns(scans: list[ScanRanges]) -> np.ndarray:
    """(k, n) :func:`_returns` of ``scans`` (of one size)."""
    r = np.stack([np.asarray(ranges, dtype=np.float64) for ranges, _, _ in scans])
    lows = np.array([[lo] for _, lo, _ in scans], dtype=np.float64)
    highs = np.array([[min(hi, MAX_RANGE)] for _, _, hi in scans], dtype=np.float64)
    return np.where((r >= lows) & (r <= highs), r, np.nan)
