"""Whether the sensor sees a still scene: the share of its bins whose range stays put
from one scan to the next.

A still sensor's background (walls, furniture) returns the same range scan after
scan; the walker covers a few bins.  A sensor on a moving robot sees every range
change.  Per scan, the share of the bins finite in both scans whose range changed by
less than ``STILL_STEP`` (m); the scene moves while the median share of the last
``WINDOW`` scans is below ``STILL_SHARE``.  Measured on the shared leg_tracker bags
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
"""scans whose shares the median takes (~1 s at 7.5-10 Hz)"""


def still_share(ranges: np.ndarray, previous: np.ndarray) -> float:
    """Share of the bins finite in both scans whose range changed by less than STILL_STEP (NaN: none)."""
    with np.errstate(invalid="ignore"):
        change = np.abs(ranges - previous)
        both = np.isfinite(change)
        n = int(np.count_nonzero(both))
        return float(np.count_nonzero(change[both] < STILL_STEP)) / n if n else float("nan")


class SceneMotion:
    """Per scan of one sensor, in order: ``update(ranges)``; ``moving`` tells whether the
    scene moves (a moving sensor); False until a share is known."""

    def __init__(self) -> None:
        self._previous: np.ndarray | None = None
        self._shares: deque[float] = deque(maxlen=WINDOW)
        self.moving = False
        self.scans = 0
        """scans seen"""
        self.moving_scans = 0
        """of them, those after which the scene moved"""

    def update(self, ranges: np.ndarray, range_min: float = 0.0, range_max: float = np.inf) -> bool:
        """This scan's ranges (returns outside [range_min, range_max] count as none): ``moving`` after it."""
        r = np.asarray(ranges, dtype=np.float64)
        with np.errstate(invalid="ignore"):
            r = np.where((r >= range_min) & (r <= range_max), r, np.nan)
        prev, self._previous = self._previous, r
        if prev is not None and prev.shape == r.shape:
            share = still_share(r, prev)
            if share == share:
                self._shares.append(share)
                self.moving = float(np.median(self._shares)) < STILL_SHARE
        self.scans += 1
        self.moving_scans += self.moving
        return self.moving
