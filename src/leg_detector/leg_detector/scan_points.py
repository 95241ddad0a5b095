"""LaserScan -> valid points in the sensor frame, each with its sample time and
its noise covariance (paper eq. 1-4).

Invalid samples (inf, NaN, outside [range_min, range_max]) are dropped; the
original sample index is kept so that neighbours in the turn stay neighbours.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from leg_detector.noise_model import NoiseModel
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
        return int(self.indices.shape[0])

    def subset(self, mask_or_index: np.ndarray) -> "ScanPoints":
        s = mask_or_index
        return ScanPoints(self.sensor, self.indices[s], self.ranges[s], self.angles[s], self.times[s],
                          self.xy[s], self.covariances[s], self.angle_step, self.full_turn)


def scan_is_usable(scan: Scan) -> str | None:
    """None when the scan's metadata allow points and times, else the reason."""
    for name in ("angle_min", "angle_increment", "time_increment", "stamp"):
        if not np.isfinite(getattr(scan, name)):
            return f"{name} is not finite"
    if scan.angle_increment == 0.0:
        return "angle_increment is 0"
    if scan.time_increment < 0.0:
        return "time_increment is negative (the convention needs samples in acquisition order)"
    return None


def scan_points(scan: Scan, noise: NoiseModel) -> ScanPoints:
    """Valid points of ``scan`` with times and covariances (empty when the scan is unusable)."""
    n = scan.size
    usable = scan_is_usable(scan) is None
    keep = scan.valid_mask() & (scan.ranges > 0.0) if usable and n else np.zeros(n, dtype=bool)
    idx = np.flatnonzero(keep)
    r = scan.ranges[idx]
    a = scan.angle_min + scan.angle_increment * idx if usable else np.zeros(0)
    t = scan.stamp + scan.time_increment * idx if usable else np.zeros(0)
    xy = np.column_stack((r * np.cos(a), r * np.sin(a)))
    step = abs(float(scan.angle_increment)) if usable else 0.0
    full = usable and n > 1 and n * step >= 2.0 * np.pi - 1.5 * step
    return ScanPoints(scan.frame_id, idx, r, a, t, xy, noise.point_covariances(r, a), step, bool(full))
