"""The project's one LaserScan convention, as a pure-Python value.

Every LaserScan source (driver, simulator, emulator path, replay) and every
consumer (detector, calibration, offline tools) agrees on this:

* REP-103 angles: ``angle_i = angle_min + i * angle_increment``, measured
  counter-clockwise from the sensor's +x axis; the point is ``(r cos a, r sin a)``.
* Samples are in acquisition order: ``stamp`` is the time of the first sample
  taken in the turn (``ranges[0]``) and sample ``i`` was taken at
  ``stamp + i * time_increment`` with ``time_increment > 0`` (the sample period).
* Hence the sign of ``angle_increment`` is the sense of rotation: negative for
  an RPLIDAR mounted upright (it spins clockwise seen from above), positive
  when mounted upside down.  Consumers never assume ``angle_increment > 0``.
* ``scan_time`` is the rotation period; ``inf`` marks "no return".

Times are float seconds (``float64``, about 0.2 µs resolution at epoch times),
converted to and from ``builtin_interfaces/Time`` only at the message edge.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Scan:
    """One sensor turn in the project's convention (see module docstring)."""

    frame_id: str
    stamp: float
    angle_min: float
    angle_increment: float
    time_increment: float
    scan_time: float
    range_min: float
    range_max: float
    ranges: np.ndarray
    intensities: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.float32))

    def __post_init__(self) -> None:
        self.ranges = np.asarray(self.ranges, dtype=np.float64)

    @property
    def size(self) -> int:
        """Number of samples."""
        return int(self.ranges.shape[0])

    @property
    def angle_max(self) -> float:
        """Angle of the last sample (rad)."""
        return self.angle_min + (self.size - 1) * self.angle_increment

    def angles(self) -> np.ndarray:
        """Bearing of every sample (rad, counter-clockwise from +x)."""
        return self.angle_min + self.angle_increment * np.arange(self.size)

    def sample_times(self) -> np.ndarray:
        """Acquisition time of every sample (s)."""
        return self.stamp + self.time_increment * np.arange(self.size)

    def valid_mask(self) -> np.ndarray:
        """Samples with a finite return inside [range_min, range_max]."""
        r = self.ranges
        with np.errstate(invalid="ignore"):
            return np.isfinite(r) & (r >= self.range_min) & (r <= self.range_max)

    def points(self) -> np.ndarray:
        """(n, 2) Cartesian points of all samples (invalid ones are non-finite)."""
        a = self.angles()
        return np.column_stack((self.ranges * np.cos(a), self.ranges * np.sin(a)))


def stamp_to_seconds(sec: int, nanosec: int) -> float:
    """builtin_interfaces/Time fields -> float seconds."""
    return float(sec) + float(nanosec) * 1e-9


def seconds_to_stamp(t: float) -> tuple[int, int]:
    """float seconds -> (sec, nanosec) with nanosec in [0, 1e9)."""
    ns = int(round(t * 1e9))
    return ns // 1_000_000_000, ns % 1_000_000_000
