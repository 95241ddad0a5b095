"""Full time stamps for missing legs (paper Algorithm 1).

A leg that is not seen in scan i (occlusion) gets the time of its previous
stamp plus the sampling period T_s, so that downstream can evaluate the leg's
trajectory at every scan.
"""
from __future__ import annotations

import math

import numpy as np


def full_stamps(times: np.ndarray, period: float) -> np.ndarray:
    """Algorithm 1, vectorised: ``times`` (N,) with NaN for a missing leg.

    tau_i = t_i where observed, else tau_{i-1} + T_s.  Leading missing entries
    (before the first observation, which Algorithm 1 assumes away) are filled
    backwards, tau_i = tau_{i+1} - T_s.  All missing -> all NaN.
    """
    t = np.asarray(times, dtype=np.float64)
    if not (np.isfinite(period) and period > 0.0):
        raise ValueError(f"sampling period must be > 0, got {period}")
    seen = np.isfinite(t)
    if not seen.any():
        return np.full_like(t, np.nan)
    i = np.arange(t.size)
    last = np.maximum.accumulate(np.where(seen, i, -1))
    first = int(np.argmax(seen))
    base = np.where(last >= 0, last, first)
    return t[base] + (i - base) * period


class FullStampTracker:
    """Algorithm 1 online: one call per scan and leg."""

    def __init__(self, period: float) -> None:
        if not (np.isfinite(period) and period > 0.0):
            raise ValueError(f"sampling period must be > 0, got {period}")
        self.period = period
        self._last: float | None = None

    def update(self, observed_time: float | None, scan_time: float) -> float:
        """tau for this scan: the observed time, else previous tau + T_s
        (the scan's own time when nothing came before)."""
        if observed_time is not None and math.isfinite(observed_time):
            self._last = float(observed_time)
        elif self._last is None:
            self._last = float(scan_time)
        else:
            self._last += self.period
        return self._last
