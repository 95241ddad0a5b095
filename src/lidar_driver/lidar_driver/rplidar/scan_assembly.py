"""Decoded RPLIDAR samples -> one :class:`~lidar_driver.scan.Scan` per turn.

Timing: every sample gets its acquisition time from a lower-envelope fit of
packet receive times against the running sample index
(:mod:`lidar_driver.rplidar.timing`: the device's fixed period, its output
delay per the SDK model of reference §1.12, transport latency removed).  A
turn's rotation rate is the least-squares slope of its unwrapped angles
against those times, and ``stamp`` (the time the beam passed bin 0) is the
median of ``t_k - theta_k / omega``, so a constant angle compensation (0x82)
is absorbed and a distance-dependent one (0x84) is centred.  After lost data
(a checksum failure, garbage, a restart) the running index no longer counts
time, so the fit restarts; samples already received keep their times.

Turns begin where the decoded angle wraps after the device's start flag (see
``_turn_starts``).  Angles: the device turns clockwise; REP-103 angle = -theta (upright) or
+theta (``inverted``), so ``angle_increment`` is negative for an upright
sensor.  With a fixed grid of N bins (bin j spans theta in [j, j+1)*360/N, its
centre at (j + 1/2)*360/N passed at ``stamp + j*scan_time/N``), each bin takes
its valid sample nearest the centre (an invalid one only if it has
no valid one); since a turn starts with the first sample at or
past 0 deg and bins are wider than the sample step, every bin of a full turn
gets a sample; invalid distances and samples outside the limits are ``inf``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import cast

import numpy as np

from lidar_driver.rplidar.protocol import PACKET_SIZE, SAMPLES_PER_PACKET, AnswerType, Samples
from lidar_driver.rplidar.timing import SampleClock
from lidar_driver.scan import Scan

AUTO_GRID = -1
NATIVE = 0
SPEED_MARGIN = 0.97          # bins 3 % wider than the first turn's sample step: motor speed jitter
ANGLE_QUANTUM_DEG = 1 / 64   # decoded angles truncate to q6, so gaps between samples reach step + 1/64 deg
SURFACE_JUMP_M = 0.05        # neighbours further apart in range are on different surfaces: no interpolation
MIN_SCAN_RATE_HZ = 2.0       # slower than any RPLIDAR motor turns (A1/A2/S: >= 5 Hz)
PENDING_TURNS = 2            # the pending turn may hold two turns' worth at that rate, then it is no turn


def _at_bin_centres(theta: np.ndarray, ranges: np.ndarray, count: int, nearest: np.ndarray,
                    covered: np.ndarray) -> np.ndarray:
    """Each bin that holds a sample (``covered``): its range at its centre angle, linear in angle between the two samples
    bracketing the centre when both are valid returns of one surface (range
    difference <= SURFACE_JUMP_M, at most two sample steps apart), else ``nearest``
    (the bin's own sample).  Samples fall at a different phase against the bins in
    every turn; the nearest sample alone would put its range at up to half a
    sample step (0.23 deg on an A1: 12 mm at 3 m) from its true bearing, a jitter
    correlated over a leg's few points that moves a standing leg's fitted centre
    from turn to turn.  Between two points of a convex surface the interpolated
    point is on their chord: within step^2 r^2 / (8 R) of a circle of radius R
    (1.3 mm for a shin of 55 mm at 3 m on an A1)."""
    n = theta.size
    order = np.argsort(theta, kind="stable")
    th, r = theta[order], ranges[order]
    centres = (np.arange(count) + 0.5) * 360.0 / count
    k = np.clip(np.searchsorted(th, centres), 1, max(n - 1, 1))
    ta, tb, ra, rb = th[k - 1], th[k], r[k - 1], r[k]
    step = 360.0 / n
    with np.errstate(invalid="ignore"):
        ok = (covered & np.isfinite(ra) & np.isfinite(rb) & (ra > 0) & (rb > 0) & (np.abs(ra - rb) <= SURFACE_JUMP_M)
              & (ta <= centres) & (centres <= tb) & (tb - ta > 0) & (tb - ta <= 2 * step))
        w = np.where(ok, (centres - ta) / np.where(tb > ta, tb - ta, 1.0), 0.0)
        return np.where(ok, ra + (rb - ra) * w, nearest)


def auto_grid(samples_per_turn: int) -> int:
    """Bins per turn (a multiple of 8) for a turn of this many samples: each bin wider
    than the largest gap between decoded sample angles, so every bin gets a sample."""
    step = 360.0 / samples_per_turn
    return max(16, int(360.0 / (step / SPEED_MARGIN + ANGLE_QUANTUM_DEG)) // 8 * 8)


@dataclass
class AssemblerConfig:
    """How decoded samples become LaserScans: frame, grid size, orientation, angle and range limits."""
    frame_id: str
    samples_per_scan: int = AUTO_GRID
    inverted: bool = False
    angle_min: float = -math.pi
    angle_max: float = math.pi
    range_min: float = 0.05
    range_max: float = 0.0        # 0 = no limit here; the transport sets the scan mode's maximum


@dataclass
class _Part:
    samples: Samples
    index: np.ndarray | None      # running sample indices (times from the current fit)
    times: np.ndarray | None      # frozen acquisition times (before a stream break)


class ScanAssembler:
    """Decoded samples in, whole-turn LaserScans out, every sample timed by the envelope fit of its packets' arrivals."""
    def __init__(self, config: AssemblerConfig, answer_type: int, sample_period: float, baudrate: int) -> None:
        self.config = config
        self.nominal_period = sample_period
        self.period = sample_period
        self._per = SAMPLES_PER_PACKET[AnswerType(answer_type)]
        tx = PACKET_SIZE[AnswerType(answer_type)] * 10.0 / baudrate
        self.clock = SampleClock(sample_period, 1.5 * sample_period + tx)
        self.grid = config.samples_per_scan if config.samples_per_scan > 0 else None
        self._pending: list[_Part] = []
        self._held = 0                # samples in _pending
        self.max_pending = math.ceil(PENDING_TURNS / (MIN_SCAN_RATE_HZ * sample_period))
        """bound of the pending turn (samples): a stream whose start flag never comes
        is dropped at this size instead of growing without limit"""
        self.overflows = 0            # pending turns dropped at max_pending
        self.overflowed_samples = 0
        self._started = False
        self._armed = False           # a device start flag seen, the decoded angle not yet wrapped
        self._count = 0
        self.turns = 0

    def reset(self) -> None:
        """Drop the partial turn (stream restarted)."""
        self._pending.clear()
        self._held = 0
        self._started = False
        self._armed = False
        self.clock.reset()

    def stream_break(self) -> None:
        """Data were lost: freeze the times of what is pending, restart the fit."""
        for part in self._pending:
            if part.times is None:
                assert part.index is not None   # a part has either times or indices
                part.times, part.index = self.clock.times(part.index), None
        self.clock.reset()

    def add(self, samples: Samples) -> list[Scan]:
        """Add decoded samples; the scans of every turn they complete."""
        if samples.size == 0:
            return []
        index = self._count + np.arange(samples.size, dtype=np.int64)
        self._count += samples.size
        last = samples.index_in_packet == self._per - 1
        self.clock.add_packets(index[last], samples.rx_time[last])
        starts = self._turn_starts(samples)
        scans: list[Scan] = []
        cut = 0
        for s in starts:
            if self._started:
                self._pending.append(_Part(self._slice(samples, cut, s), index[cut:s], None))
                scan = self._finish()
                if scan is not None:
                    scans.append(scan)
            self._pending = []
            self._held = 0
            self._started = True
            cut = s
        if self._started:
            self._pending.append(_Part(self._slice(samples, cut, samples.size), index[cut:], None))
            self._held += samples.size - cut
            if self._held > self.max_pending:
                self._drop_overflow()
        return scans

    def _drop_overflow(self) -> None:
        """No turn start for PENDING_TURNS turns at the slowest rotation: what is
        pending is not a turn; drop it, count it, wait for the next start."""
        self.overflows += 1
        self.overflowed_samples += self._held
        self._pending, self._held, self._started = [], 0, False

    def _turn_starts(self, samples: Samples) -> list[int]:
        """Where turns begin: the first sample whose *decoded* angle has wrapped past
        0 deg after the device's start flag.  The device flags the wrap of its raw
        angle; capsule formats subtract a compensation (0x82: a constant, 0x84: up to
        8 deg, distance-dependent), so the decoded angles of a turn start that much
        below 360.  Cutting at the decoded wrap keeps every bin's sample in the turn
        whose times the bin's time describes."""
        low = np.flatnonzero(samples.angle_q14 < (180 << 14) // 90)
        flags = np.flatnonzero(samples.start)
        starts: list[int] = []
        i = 0
        while True:
            if not self._armed:
                f = np.searchsorted(flags, i)
                if f == flags.size:
                    break
                self._armed, i = True, int(flags[f])
            k = np.searchsorted(low, i)
            if k == low.size:
                break
            starts.append(int(low[k]))
            self._armed, i = False, int(low[k]) + 1
        return starts

    @staticmethod
    def _slice(s: Samples, a: int, b: int) -> Samples:
        return Samples(s.angle_q14[a:b], s.dist_q2[a:b], s.quality[a:b], s.start[a:b],
                       s.rx_time[a:b], s.index_in_packet[a:b])

    def _turn_times(self) -> np.ndarray:
        return np.concatenate([p.times if p.times is not None else self.clock.times(cast(np.ndarray, p.index))
                               for p in self._pending])

    def _finish(self) -> Scan | None:
        turn = Samples.concat([p.samples for p in self._pending])
        n = turn.size
        if n < 16:
            return None
        t = self._turn_times()
        theta = turn.angles_deg()
        expected = 360.0 * np.arange(n) / n
        theta = theta + 360.0 * np.round((expected - theta) / 360.0)
        omega = np.polyfit(t - t[0], theta, 1)[0]          # deg/s, clockwise
        if not omega > 0:
            return None
        scan_time = 360.0 / omega
        stamp = float(t[0] + np.median((t - t[0]) - theta / omega))
        self.period = self.clock.fit.period
        ranges = turn.distances_m()
        intens = (turn.quality >> 2).astype(np.float32)
        if self.grid is None and self.config.samples_per_scan == AUTO_GRID:
            self.grid = auto_grid(n)
        cfg = self.config
        sign = 1.0 if cfg.inverted else -1.0
        if self.grid is None:   # native: raw samples in acquisition order
            stamp = float(t[0])
            angle0 = sign * math.radians(theta[0])
            inc = sign * 2 * math.pi / n
            out_r, out_i, count, dt = ranges, intens, n, self.period
        else:
            count = self.grid
            jf = theta * count / 360.0
            j = np.floor(jf).astype(np.int64)
            ok = (j >= 0) & (j < count)
            resid = np.abs(jf - j - 0.5)
            invalid = ~np.isfinite(ranges) | (ranges <= 0)
            order = np.lexsort((resid[ok], invalid[ok], j[ok]))   # per bin: valid first, then nearest the centre
            jj, src = j[ok][order], np.flatnonzero(ok)[order]
            first = np.concatenate(([True], jj[1:] != jj[:-1]))
            out_r = np.full(count, np.inf)
            out_i = np.zeros(count, dtype=np.float32)
            out_r[jj[first]] = ranges[src[first]]
            out_i[jj[first]] = intens[src[first]]
            covered = np.zeros(count, dtype=bool)
            covered[jj[first]] = True
            out_r = _at_bin_centres(theta, ranges, count, out_r, covered)
            inc, dt = sign * 2 * math.pi / count, scan_time / count
            angle0 = 0.5 * inc        # bin centres at (j + 1/2) * 360/N: the turn's first sample is in bin 0
            stamp += 0.5 * dt
        a = np.angle(np.exp(1j * (angle0 + inc * np.arange(count))))
        range_max = cfg.range_max if cfg.range_max > 0 else math.inf   # 0: no limit given (the transport sets the mode's)
        with np.errstate(invalid="ignore"):
            bad = ~((out_r >= cfg.range_min) & (out_r <= range_max)) | (a < cfg.angle_min) | (a > cfg.angle_max)
        out_r = np.where(bad, np.inf, out_r)
        self.turns += 1
        return Scan(cfg.frame_id, stamp, angle0, inc, dt, scan_time, cfg.range_min, range_max,
                    out_r, out_i)
