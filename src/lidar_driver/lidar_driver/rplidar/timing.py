"""Per-sample acquisition times from packet receive times (pure, numpy).

The device samples at a fixed period T (its crystal; the motor speed only
changes how many samples a turn has), so the last sample of packet p, with
running sample index g_p, was acquired at ``t0 + T g_p`` and its packet
reaches the host at

    rx_p = t0 + T g_p + D + L_p,      L_p >= 0,

D the device's fixed output delay (SDK delay model, reference §1.12: one
period of filtering, half a period to the sample's centre, the packet's
transmission time at the baud rate) and L_p the host's transport latency
(USB/pty, OS wake-up, GIL), which is never negative.  A least-squares fit
of rx against g would carry the mean latency; the *lower envelope* carries
only the smallest latency seen over the window, which over many packets
tends to the transport's floor.  Once the window spans MIN_SPAN seconds the
slope is refined by the linear-programming skew estimate (the lower convex
hull's edge over the window's mean index), accepted within the crystal
tolerance of the nominal period; over a shorter window the latency floor's
jitter would tilt it, so the nominal period is used.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PERIOD_TOLERANCE = 0.02   # crystal + firmware rounding of us_per_sample: reject fits beyond 2 %
MIN_BLOCKS = 4            # block minima per block of the window (x ``blocks``) for the hull
MIN_SPAN = 2.0            # s of samples before the period is refined from the envelope


@dataclass
class EnvelopeFit:
    """Lower-envelope fit of packet arrivals: t0 of running index 0, sample period, packets used."""
    t0: float        # acquisition time of running index 0 (output delay removed)
    period: float    # sample period T
    packets: int     # packets the fit used


class SampleClock:
    """Lower-envelope fit of receive time vs running sample index over a
    sliding window of packets; gives the acquisition time of any sample."""

    def __init__(self, nominal_period: float, output_delay: float, window: int = 4000,
                 blocks: int = 16) -> None:
        if nominal_period <= 0:
            raise ValueError(f"sample period must be > 0, got {nominal_period}")
        self.nominal_period = nominal_period
        self.output_delay = output_delay
        self.window = window
        self.blocks = blocks
        self._g = np.zeros(0, dtype=np.int64)
        self._rx = np.zeros(0)
        self._fit: EnvelopeFit | None = None

    def reset(self) -> None:
        """Forget the history (samples were lost: the running index no longer counts time)."""
        self._g = np.zeros(0, dtype=np.int64)
        self._rx = np.zeros(0)
        self._fit = None

    def add_packets(self, last_index: np.ndarray, rx_time: np.ndarray) -> None:
        """Record packets by the running index of their last sample and their receive time."""
        self._g = np.concatenate((self._g, np.asarray(last_index, dtype=np.int64)))[-self.window:]
        self._rx = np.concatenate((self._rx, np.asarray(rx_time, dtype=np.float64)))[-self.window:]
        self._fit = None

    @property
    def fit(self) -> EnvelopeFit:
        """The current envelope fit (computed once per batch of packets, output delay removed)."""
        if self._fit is None:
            self._fit = lower_envelope_fit(self._g, self._rx, self.nominal_period, self.blocks)
            self._fit.t0 -= self.output_delay
        return self._fit

    def times(self, index: np.ndarray) -> np.ndarray:
        """Acquisition time of the samples with these running indices."""
        f = self.fit
        return f.t0 + f.period * np.asarray(index, dtype=np.float64)


def lower_envelope_fit(g: np.ndarray, rx: np.ndarray, nominal_period: float, blocks: int = 16,
                       min_span: float = MIN_SPAN) -> EnvelopeFit:
    """Line ``rx = c + T g`` below every point, touching the lowest ones.

    T: the linear-programming estimate of one-way-delay clock skew (Moon, Skelly &
    Towsley 1999): of all lines below every point, the one with the least summed
    distance to them, i.e. the lower convex hull's edge over the mean index.  Taken
    only when the window spans ``min_span`` seconds (an envelope over a short window
    tilts with the latency floor's jitter: slope error ~ jitter / span) and the slope
    is within the crystal tolerance of the nominal period; else the nominal T."""
    if g.size == 0:
        raise ValueError("no packets to fit")
    period = nominal_period
    g0 = g[0]
    x = (g - g0).astype(np.float64)
    y = rx - rx[0]
    if x[-1] * nominal_period >= min_span and g.size >= blocks * MIN_BLOCKS:
        xs, ys = _block_minima(x, y - nominal_period * x, blocks * MIN_BLOCKS)
        slope = nominal_period + _hull_slope_at(xs, ys, float(np.mean(x)))
        if abs(slope / nominal_period - 1.0) <= PERIOD_TOLERANCE:
            period = slope
    c = float(np.min(y - period * x))
    return EnvelopeFit(rx[0] + c - period * g0, period, int(g.size))


def _block_minima(x: np.ndarray, resid: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """The lowest point of each of ``count`` equal runs of packets: the only
    candidates of each run for the lower hull (the slope is near nominal)."""
    k = x.size // count
    xr = x[:k * count].reshape(count, k)
    rr = resid[:k * count].reshape(count, k)
    j = np.argmin(rr, axis=1)
    rows = np.arange(count)
    return xr[rows, j], rr[rows, j]


def _hull_slope_at(x: np.ndarray, y: np.ndarray, x_mid: float) -> float:
    """Slope of the lower convex hull's edge spanning ``x_mid`` (x increasing)."""
    hull: list[int] = []
    for i in range(x.size):   # monotone chain over a few dozen block minima
        while len(hull) >= 2:
            a, b = hull[-2], hull[-1]
            if (y[b] - y[a]) * (x[i] - x[a]) >= (y[i] - y[a]) * (x[b] - x[a]):
                hull.pop()
            else:
                break
        hull.append(i)
    for a, b in zip(hull[:-1], hull[1:]):
        if x[a] <= x_mid <= x[b] and x[b] > x[a]:
            return float((y[b] - y[a]) / (x[b] - x[a]))
    return 0.0
