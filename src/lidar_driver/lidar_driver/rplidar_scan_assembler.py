"""Decoded RPLIDAR samples -> one :class:`~lidar_driver.scan.Scan` per turn.

Timing (reference §1.12): sample k of a packet received at ``t_rx`` was taken
at ``t_rx - (T + T/2 + tx + (n-1-k) T)`` at the latest (T the sample period,
tx the packet's transmission time, n samples per packet); host latency only
makes ``t_rx`` later, so the turn's start is the *minimum* over its samples of
``t_k - theta_k / omega`` (least-latency estimate).  The sample period is then
measured from consecutive turn starts and raw sample counts.

Angles: the device turns clockwise; REP-103 angle = -theta (upright) or
+theta (``inverted``), so ``angle_increment`` is negative for an upright
sensor.  With a fixed grid of N bins (bin j at theta = j*360/N, time
``stamp + j*scan_time/N``), each bin takes the sample nearest in angle; bins
without one, invalid distances and samples outside the limits are ``inf``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lidar_driver.rplidar_protocol import PACKET_SIZE, SAMPLES_PER_PACKET, AnswerType, Samples
from lidar_driver.scan import Scan

AUTO_GRID = -1
NATIVE = 0


@dataclass
class AssemblerConfig:
    frame_id: str
    samples_per_scan: int = AUTO_GRID
    inverted: bool = False
    angle_min: float = -math.pi
    angle_max: float = math.pi
    range_min: float = 0.05
    range_max: float = 12.0


class ScanAssembler:
    def __init__(self, config: AssemblerConfig, answer_type: int, sample_period: float, baudrate: int) -> None:
        self.config = config
        self.nominal_period = sample_period
        self.period = sample_period
        n = SAMPLES_PER_PACKET[AnswerType(answer_type)]
        tx = PACKET_SIZE[AnswerType(answer_type)] * 10.0 / baudrate
        self._delay_base = 1.5 * sample_period + tx + (n - 1) * sample_period
        self.grid = config.samples_per_scan if config.samples_per_scan > 0 else None
        self._pending: list[Samples] = []
        self._started = False
        self._prev: tuple[float, int] | None = None
        self.turns = 0

    def reset(self) -> None:
        """Drop the partial turn (stream restarted)."""
        self._pending.clear()
        self._started = False
        self._prev = None

    def add(self, samples: Samples) -> list[Scan]:
        if samples.size == 0:
            return []
        starts = np.flatnonzero(samples.start)
        scans: list[Scan] = []
        cut = 0
        for s in starts:
            if self._started:
                turn = Samples.concat(self._pending + [self._slice(samples, cut, s)])
                scan = self._finish(turn)
                if scan is not None:
                    scans.append(scan)
            self._pending = []
            self._started = True
            cut = s
        if self._started:
            self._pending.append(self._slice(samples, cut, samples.size))
        return scans

    @staticmethod
    def _slice(s: Samples, a: int, b: int) -> Samples:
        return Samples(s.angle_q14[a:b], s.dist_q2[a:b], s.quality[a:b], s.start[a:b],
                       s.rx_time[a:b], s.index_in_packet[a:b])

    def sample_times(self, s: Samples) -> np.ndarray:
        """Latest possible acquisition time of each sample (SDK delay model)."""
        return s.rx_time - self._delay_base + s.index_in_packet * self.nominal_period

    def _finish(self, turn: Samples) -> Scan | None:
        n = turn.size
        if n < 16:
            return None
        theta = turn.angles_deg()
        expected = 360.0 * np.arange(n) / n
        theta = theta + 360.0 * np.round((expected - theta) / 360.0)
        t = self.sample_times(turn)
        scan_time = n * self.period
        omega = 360.0 / scan_time
        stamp = float(np.min(t - theta / omega))
        self._measure_period(stamp, n)
        scan_time = n * self.period
        ranges = turn.distances_m()
        intens = (turn.quality >> 2).astype(np.float32)
        if self.grid is None and self.config.samples_per_scan == AUTO_GRID:
            self.grid = max(16, int(0.97 * n) // 8 * 8)   # 3 % below the raw count: every bin gets a sample despite speed jitter
        cfg = self.config
        sign = 1.0 if cfg.inverted else -1.0
        if self.grid is None:   # native: raw samples in acquisition order
            stamp = float(np.min(t - np.arange(n) * self.period))
            angle0 = sign * math.radians(theta[0])
            inc = sign * 2 * math.pi / n
            out_r, out_i, count, dt = ranges, intens, n, self.period
        else:
            count = self.grid
            jf = theta * count / 360.0
            j = np.round(jf).astype(np.int64)
            ok = (j >= 0) & (j < count)
            resid = np.abs(jf - j)
            order = np.lexsort((resid[ok], j[ok]))
            jj, src = j[ok][order], np.flatnonzero(ok)[order]
            first = np.concatenate(([True], jj[1:] != jj[:-1]))
            out_r = np.full(count, np.inf)
            out_i = np.zeros(count, dtype=np.float32)
            out_r[jj[first]] = ranges[src[first]]
            out_i[jj[first]] = intens[src[first]]
            angle0, inc, dt = 0.0, sign * 2 * math.pi / count, scan_time / count
        a = np.angle(np.exp(1j * (angle0 + inc * np.arange(count))))
        with np.errstate(invalid="ignore"):
            bad = ~((out_r >= cfg.range_min) & (out_r <= cfg.range_max)) | (a < cfg.angle_min) | (a > cfg.angle_max)
        out_r = np.where(bad, np.inf, out_r)
        self.turns += 1
        return Scan(cfg.frame_id, stamp, angle0, inc, dt, scan_time, cfg.range_min, cfg.range_max,
                    out_r, out_i)

    def _measure_period(self, stamp: float, n: int) -> None:
        if self._prev is not None:
            prev_stamp, prev_n = self._prev
            measured = (stamp - prev_stamp) / prev_n
            if 0.7 * self.nominal_period < measured < 1.4 * self.nominal_period:
                self.period += 0.2 * (measured - self.period)
        self._prev = (stamp, n)
