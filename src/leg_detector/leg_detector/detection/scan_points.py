"""LaserScan -> valid points in the sensor frame, each with its sample time and
its noise covariance (paper eq. 1-4).

Invalid samples (inf, NaN, outside [range_min, range_max]) are dropped; the
original sample index is kept so that neighbours in the turn stay neighbours.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from leg_detector.detection.walkway import PolarBounds
from leg_detector.shared.noise_model import NoiseModel
from lidar_driver.scan import Scan


@dataclass(frozen=True)
class ScanPoints:
    """The valid samples of one scan, in acquisition order."""

    sensor: str
    indices: np.ndarray
    """(n,) sample index in the scan."""
    ranges: np.ndarray
    angles: np.ndarray
    times: np.ndarray
    """(n,) acquisition time of each sample: stamp + i * time_increment (s)."""
    xy: np.ndarray
    """(n, 2) points (r cos a, r sin a)."""
    covariances: np.ndarray
    """(n, 2, 2) point covariances, eq. 4."""
    angle_step: float
    """|angle_increment| (rad)."""
    full_turn: bool
    """True when the scan covers 360 deg, so its last sample neighbours its first."""

    @property
    def size(self) -> int:
        """Number of points."""
        return int(self.indices.shape[0])

    def subset(self, mask_or_index: np.ndarray) -> "ScanPoints":
        """The points selected by a boolean mask or an index array."""
        s = mask_or_index
        return ScanPoints(self.sensor, self.indices[s], self.ranges[s], self.angles[s], self.times[s],
                          self.xy[s], self.covariances[s], self.angle_step, self.full_turn)


def scan_is_usable(scan: Scan) -> str | None:
    """None when the scan's metadata allow points and times, else the reason."""
    for name, value in (("angle_min", scan.angle_min), ("angle_increment", scan.angle_increment),
                        ("time_increment", scan.time_increment), ("stamp", scan.stamp)):
        if not math.isfinite(value):
            return f"{name} is not finite"
    if scan.angle_increment == 0.0:
        return "angle_increment is 0"
    if scan.time_increment < 0.0:
        return "time_increment is negative (the convention needs samples in acquisition order)"
    return None


@dataclass(frozen=True)
class PointBatch:
    """The valid samples of several scans of one sensor, scan after scan, each
    scan's in acquisition order; per-point arrays as in ScanPoints, except the
    covariances (eq. 4), computed only for the points that need them."""

    sensor: str
    scan: np.ndarray
    """(n,) position in the batch of each point's scan."""
    indices: np.ndarray
    ranges: np.ndarray
    angles: np.ndarray
    times: np.ndarray
    xy: np.ndarray
    noise: NoiseModel
    angle_step: np.ndarray
    """(S,) |angle_increment| of each scan (rad)."""
    full_turn: np.ndarray
    """(S,) whether each scan covers 360 deg."""
    scan_size: np.ndarray
    """(S,) sample count of each scan."""
    known_covariances: np.ndarray | None = None
    """(n, 2, 2) when given with the points (from ScanPoints)."""

    def covariances(self, rows: np.ndarray) -> np.ndarray:
        """(len(rows), 2, 2) covariances of the points at ``rows`` (eq. 4)."""
        if self.known_covariances is not None:
            return _rows(self.known_covariances, rows)
        return self.noise.point_covariances(self.ranges[rows], self.angles[rows])

    @property
    def size(self) -> int:
        """Number of points of all scans."""
        return int(self.indices.shape[0])

    @property
    def n_scans(self) -> int:
        """Number of scans in the batch."""
        return int(self.scan_size.shape[0])

    def subset(self, sel: np.ndarray) -> "PointBatch":
        """The points at ``sel`` (a mask or row indices)."""
        known = None if self.known_covariances is None else _rows(self.known_covariances, sel)
        return PointBatch(self.sensor, _rows(self.scan, sel), _rows(self.indices, sel), _rows(self.ranges, sel),
                          _rows(self.angles, sel), _rows(self.times, sel), _rows(self.xy, sel), self.noise,
                          self.angle_step, self.full_turn, self.scan_size, known)

    def scan_points(self, rows: np.ndarray) -> ScanPoints:
        """The points at ``rows`` (all of one scan) as ScanPoints."""
        s = int(self.scan[rows[0]]) if len(rows) else 0
        return ScanPoints(self.sensor, self.indices[rows], self.ranges[rows], self.angles[rows], self.times[rows],
                          self.xy[rows], self.covariances(rows), float(self.angle_step[s]),
                          bool(self.full_turn[s]))

    @classmethod
    def concatenate(cls, batches: list["PointBatch"]) -> "PointBatch":
        """One batch of the scans of ``batches`` one after the other (the same
        noise model; scan positions renumbered), for stages that treat every
        scan, cluster and point on its own."""
        if len(batches) == 1:
            return batches[0]
        first = batches[0]
        offsets = np.cumsum([0] + [b.n_scans for b in batches[:-1]])
        cat = lambda name: np.concatenate([getattr(b, name) for b in batches])
        known = None if any(b.known_covariances is None for b in batches) else cat("known_covariances")
        return cls(first.sensor, np.concatenate([b.scan + off for b, off in zip(batches, offsets)]), cat("indices"),
                   cat("ranges"), cat("angles"), cat("times"), cat("xy"), first.noise, cat("angle_step"),
                   cat("full_turn"), cat("scan_size"), known)

    @classmethod
    def of_scan_points(cls, pts: ScanPoints, scan_size: int) -> "PointBatch":
        """A batch of one scan's points."""
        return cls(pts.sensor, np.zeros(pts.size, dtype=np.intp), pts.indices, pts.ranges, pts.angles, pts.times,
                   pts.xy, NoiseModel(), np.array([pts.angle_step]), np.array([pts.full_turn]),
                   np.array([scan_size]), pts.covariances)


def _rows(a: np.ndarray, sel: np.ndarray) -> np.ndarray:
    """``a[sel]`` for a mask or row indices along the first axis, by np.compress /
    np.take (the same copy; several times faster than indexing for (n, 2) rows)."""
    sel = np.asarray(sel)
    if sel.dtype != bool:
        return a.take(sel, axis=0)
    if sel.shape != a.shape[:1]:              # compress would truncate silently
        raise IndexError(f"mask of {sel.shape} for {a.shape[0]} rows")
    return a.compress(sel, axis=0)


def scan_metadata(scans: list[Scan]) -> np.ndarray:
    """(S, 7): stamp, angle_min, angle_increment, time_increment, range_min,
    range_max, size of every scan, in one pass."""
    return np.array([(s.stamp, s.angle_min, s.angle_increment, s.time_increment, s.range_min, s.range_max,
                      s.ranges.shape[0]) for s in scans], dtype=np.float64).reshape(-1, 7)


def usable_scans(meta: np.ndarray) -> np.ndarray:
    """:func:`scan_is_usable` is None, for every row of :func:`scan_metadata`."""
    stamp, a_min, a_inc, t_inc = meta[:, 0], meta[:, 1], meta[:, 2], meta[:, 3]
    return (np.isfinite(stamp) & np.isfinite(a_min) & np.isfinite(a_inc) & np.isfinite(t_inc)
            & (a_inc != 0.0) & (t_inc >= 0.0))


def _scan_lower(r_min: np.ndarray, usable: np.ndarray, bounds: PolarBounds) -> np.ndarray:
    """Per scan the least range a kept sample may have: the scan's range_min and the
    walkway's, +inf for an unusable scan (NaN stays NaN: nothing passes)."""
    with np.errstate(invalid="ignore"):
        return np.where(usable, np.maximum(r_min, bounds.r_min), np.inf)


def _within(sub: np.ndarray, scan_lo: np.ndarray, col_lo: np.ndarray, scan_hi: np.ndarray,
            col_hi: np.ndarray) -> np.ndarray:
    """(S, C) samples within both their scan's and their ray's range interval: the
    same samples as the finite / range_min / range_max / > 0 / usable / walkway
    range / ray tests one by one, given a walkway with a finite greatest range and
    a least range > 0 (``polar_bounds`` makes no other); a NaN bound or sample fails."""
    with np.errstate(invalid="ignore"):
        keep = sub >= scan_lo[:, None]
        keep &= sub >= col_lo
        keep &= sub <= scan_hi[:, None]
        keep &= sub <= col_hi
    return keep


def batch_points(scans: list[Scan], noise: NoiseModel, bounds: PolarBounds | None = None,
                 meta: np.ndarray | None = None) -> PointBatch:
    """Valid points of every scan (of one sensor) with times (and, on demand,
    covariances, eq. 1-4), all scans at once as an (S, n) array; an unusable
    scan has none.  With ``bounds`` (a walkway's polar bounds) only the samples
    that may lie in the walkway are kept (the exact test is the caller's): on
    one angle grid, the bearings that cross the walkway, each with its own
    range interval (PolarBounds.ray_ranges), before any trigonometry.
    ``meta``: the scans' :func:`scan_metadata`, when the caller has it."""
    meta = scan_metadata(scans) if meta is None else meta
    usable = usable_scans(meta)
    sizes = meta[:, 6].astype(np.intp)
    width = int(sizes.max()) if len(scans) else 0
    if len(scans) and np.all(sizes == width):
        # = np.stack, at half its cost here
        ranges = np.concatenate([s.ranges for s in scans]).reshape(len(scans), width) if width \
            else np.zeros((len(scans), 0))
    else:
        ranges = np.full((len(scans), width), np.nan)
        for k, s in enumerate(scans):
            ranges[k, :s.size] = s.ranges
    stamp, a_min, a_inc, t_inc, r_min, r_max = meta[:, :6].T
    cols = np.arange(width)
    sector = ray = None
    if bounds is not None and width:
        if np.all(a_min == a_min[0]) and np.all(a_inc == a_inc[0]):   # one angle grid: cut its columns
            cols, *ray = bounds.grid_rays(float(a_min[0]), float(a_inc[0]), width)
        else:
            sector = bounds.bearing_inside(a_min[:, None] + a_inc[:, None] * cols)
    sub = ranges[:, cols]
    if ray is not None and bounds is not None and bounds.r_min > 0.0 and math.isfinite(bounds.r_max):
        keep = _within(sub, _scan_lower(r_min, usable, bounds), ray[0], np.minimum(r_max, bounds.r_max), ray[1])
    else:
        with np.errstate(invalid="ignore"):
            keep = (np.isfinite(sub) & (sub >= r_min[:, None]) & (sub <= r_max[:, None])
                    & (sub > 0.0) & usable[:, None])
            if bounds is not None:
                keep &= bounds.range_inside(sub)
            if ray is not None:
                keep &= (sub >= ray[0]) & (sub <= ray[1])
    if sector is not None:
        keep &= sector
    which, col = np.divmod(np.flatnonzero(keep), keep.shape[1]) if keep.size else np.nonzero(keep)  # = np.nonzero
    idx = cols[col]
    r = sub[which, col]
    a = a_min[which] + a_inc[which] * idx
    t = stamp[which] + t_inc[which] * idx
    xy = np.column_stack((r * np.cos(a), r * np.sin(a)))
    step = np.where(usable, np.abs(a_inc), 0.0)
    full = usable & (sizes > 1) & (sizes * step >= 2.0 * np.pi - 1.5 * step)
    sensor = scans[0].frame_id if scans else ""
    return PointBatch(sensor, which, idx, r, a, t, xy, noise, step, full, sizes)


def scan_points(scan: Scan, noise: NoiseModel) -> ScanPoints:
    """Valid points of ``scan`` with times and covariances (empty when the scan
    is unusable): :func:`batch_points` on a batch of one."""
    batch = batch_points([scan], noise)
    return batch.scan_points(np.arange(batch.size))


COPY_JUMP = 0.05
"""m: the range step after a run of equal ranges that makes the run a driver's copies."""
MIN_COPY_RUN = 3
"""Equal ranges in a row that count as copies (a sample and 2+ copies; a pair of equal
quantised ranges at an edge -- ~10 % of the edges of 1 mm steps under 3 mm noise -- is not)."""


def copied_samples(pts: PointBatch, jump: float = COPY_JUMP) -> np.ndarray:
    """(n,) True on the samples an angle-compensating driver copied (sllidar_ros2 /
    rplidar_ros copy a silhouette's last sample into the next 2-3 bins): the
    2nd and later samples of a run of at least MIN_COPY_RUN exactly equal
    ranges in consecutive bins that ends at the silhouette's edge (a step over
    ``jump``, or no return next).  Equal neighbours inside a surface and equal
    pairs (quantised ranges) are kept."""
    n = pts.size
    if n < 2:
        return np.zeros(n, dtype=bool)
    r, idx, scan = pts.ranges, pts.indices, pts.scan
    adjacent = (scan[1:] == scan[:-1]) & (idx[1:] == idx[:-1] + 1)
    same = np.zeros(n, dtype=bool)
    same[1:] = adjacent & (r[1:] == r[:-1])
    if not same.any():
        return same
    run = (~same).cumsum()                          # run id of every sample
    last = (np.r_[run[1:] != run[:-1], True]).nonzero()[0]      # last sample of each run
    length = np.diff(np.r_[-1, last])
    edge_after = np.ones(len(last), dtype=bool)     # the run's next sample: a jump, a hole, another scan
    inside = last < n - 1
    nxt = last[inside] + 1
    edge_after[inside] = ~adjacent[last[inside]] | (np.abs(r[nxt] - r[last[inside]]) > jump)
    copies = edge_after & (length >= MIN_COPY_RUN)
    return same & copies[run - 1]
