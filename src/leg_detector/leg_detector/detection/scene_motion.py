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


def still_share(ranges: np.ndarray, previous: np.ndarray) -> float:
    """Share of the bins finite in both scans whose range changed by less than STILL_STEP (NaN: none)."""
    change = np.abs(ranges - previous)          # NaN where either has no return (NaN, not inf)
    n = int(np.count_nonzero(change == change))
    return float(np.count_nonzero(change < STILL_STEP)) / n if n else float("nan")


class SceneMotion:
    """Per scan of one sensor, in order: ``update(ranges)``; ``moving`` tells whether the
    scene moves (a moving sensor); False until a share is known.  The share is taken on
    every ``EVERY``-th scan (against the scan before it): the scene's motion changes over
    seconds, and a share costs ~30 us (720 bins), a skipped scan nothing."""

    def __init__(self) -> None:
        self._previous: tuple[np.ndarray, float, float] | None = None
        """the last scan's ranges, range_min, range_max"""
        self._shares: deque[float] = deque(maxlen=WINDOW)
        self.moving = False
        self.scans = 0
        """scans seen"""
        self.moving_scans = 0
        """of them, those after which the scene moved"""

    def update(self, ranges: np.ndarray, range_min: float = 0.0, range_max: float = np.inf) -> bool:
        """This scan's ranges (returns outside [range_min, range_max], or not finite, count as
        none): ``moving`` after it."""
        previous, self._previous = self._previous, (ranges, range_min, range_max)
        if self.scans % EVERY == 0 and previous is not None and previous[0].shape == ranges.shape:
            share = still_share(_returns(ranges, range_min, range_max), _returns(*previous))
            if share == share:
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
