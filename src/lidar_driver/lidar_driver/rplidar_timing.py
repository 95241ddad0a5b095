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
tends to the transport's floor.  The slope is refined from the minima of
blocks of the window (a two-point-per-block lower-envelope regression),
accepted within the crystal tolerance of the nominal period.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PERIOD_TOLERANCE = 0.02   # crystal + firmware rounding of us_per_sample: reject fits beyond 2 %
MIN_BLOCKS = 4


@dataclass
class EnvelopeFit:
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
        if self._fit is None:
            self._fit = lower_envelope_fit(self._g, self._rx, self.nominal_period, self.blocks)
            self._fit.t0 -= self.output_delay
        return self._fit

    def times(self, index: np.ndarray) -> np.ndarray:
        """Acquisition time of the samples with these running indices."""
        f = self.fit
        return f.t0 + f.period * np.asarray(index, dtype=np.float64)


def lower_envelope_fit(g: np.ndarray, rx: np.ndarray, nominal_period: float, blocks: int = 16) -> EnvelopeFit:
    """Line ``rx = c + T g`` below every point, touching the lowest one, with T
    from a least-squares line through the per-block lowest points (each block's
    minimum-latency packet) when there are enough blocks, else the nominal T."""
    if g.size == 0:
        raise ValueError("no packets to fit")
    period = nominal_period
    g0 = g[0]
    x = (g - g0).astype(np.float64)
    y = rx - rx[0]
    nb = min(blocks, g.size // 8)
    if nb >= MIN_BLOCKS and x[-1] > 0:
        edges = np.linspace(0.0, x[-1], nb + 1)
        which = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, nb - 1)
        resid = y - nominal_period * x
        order = np.lexsort((resid, which))
        first = np.concatenate(([True], which[order][1:] != which[order][:-1]))
        lows = order[first]
        if lows.size >= MIN_BLOCKS:
            slope = np.polyfit(x[lows], y[lows], 1)[0]
            if abs(slope / nominal_period - 1.0) <= PERIOD_TOLERANCE:
                period = float(slope)
    c = float(np.min(y - period * x))
    return EnvelopeFit(rx[0] + c - period * g0, period, int(g.size))
