"""LaserScans as common ROS drivers publish them (issue 14 item 7), from the project's convention
(lidar_driver.scan: acquisition order, stamp = first sample, angle_increment < 0 for a clockwise
sensor).  A recording written through a convention looks like one made with that driver; the
conventions and their sources are in docs/lidar_driver_sim.md.

* ``rplidar_ros`` / ``sllidar_ros2`` (Slamtec, angle compensation on): 1440 bins over 359°,
  angle_min = pi - 359°, positive angle_increment = 359°/1439, so the samples of a clockwise sensor
  sit in reverse acquisition order; each bin holds the nearest raw sample (angle compensation copies a
  sample into the neighbouring bins); ``scan_time`` is the duration of the driver's read, 12 % short of
  the period; the stamp is taken when the read starts, ``stamp_latency`` after the first sample.
* ``urg_node`` (Hokuyo, counter-clockwise): the 270° field of view from -135°, acquisition order with a
  positive increment, stamp = first sample of the field of view.
* ``ydlidar_ros2`` (YDLidar SDK): bins by angle from -pi with a positive increment (a clockwise
  sensor's samples in reverse order), a bin without a sample reads inf, stamp = first sample,
  ``scan_time`` the period.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from lidar_driver.scan import Scan


@dataclass(frozen=True)
class DriverConvention:
    """How one driver lays out a turn: ``bins`` over ``span_deg`` from ``angle_min`` with a positive
    increment (None: the raw samples), nearest-sample filling or holes, ``fov_deg`` crop, scan_time
    factor and stamp latency (s after the first sample)."""

    name: str
    bins: int | None
    span_deg: float
    angle_min: float
    fill_nearest: bool
    scan_time_factor: float = 1.0
    stamp_latency: float = 0.0
    fov_deg: float | None = None
    counter_clockwise: bool = False
    """the sensor spins counter-clockwise (the simulated sensor must too)"""


_RPLIDAR = DriverConvention("rplidar_ros", bins=1440, span_deg=359.0, angle_min=math.pi - math.radians(359.0),
                            fill_nearest=True, scan_time_factor=0.88, stamp_latency=0.004)
CONVENTIONS: dict[str, DriverConvention] = {
    "rplidar_ros": _RPLIDAR,
    "sllidar_ros2": replace(_RPLIDAR, name="sllidar_ros2"),
    "urg_node": DriverConvention("urg_node", bins=None, span_deg=270.0, angle_min=-math.radians(135.0),
                                 fill_nearest=False, fov_deg=270.0, counter_clockwise=True),
    "ydlidar_ros2": DriverConvention("ydlidar_ros2", bins=None, span_deg=360.0, angle_min=-math.pi,
                                     fill_nearest=False),
}


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def to_driver(scan: Scan, conv: DriverConvention) -> Scan:
    """``scan`` (project convention) as ``conv``'s driver publishes it."""
    n = scan.ranges.size
    bearings = scan.angle_min + scan.angle_increment * np.arange(n)
    if conv.fov_deg is not None:
        if scan.angle_increment <= 0:
            raise ValueError(f"{conv.name}: the sensor must spin counter-clockwise (angle_increment > 0)")
        rel = (bearings - conv.angle_min + 1e-9) % (2.0 * math.pi)
        keep = np.flatnonzero(rel <= math.radians(conv.fov_deg) + 2e-9)
        first = int(keep[0])
        ranges = scan.ranges[keep]
        intens = scan.intensities[keep] if scan.intensities.size == n else scan.intensities
        return replace(scan, stamp=scan.stamp + first * scan.time_increment,
                       angle_min=float(bearings[first]), ranges=ranges, intensities=intens)
    bins = conv.bins if conv.bins is not None else n
    inc = math.radians(conv.span_deg) / (bins - 1) if conv.bins is not None else 2.0 * math.pi / bins
    centres = conv.angle_min + inc * np.arange(bins)
    # nearest raw sample of each bin (circular bearings)
    order = np.argsort(_wrap(bearings))
    sorted_b = _wrap(bearings)[order]
    pos = np.searchsorted(sorted_b, _wrap(centres))
    lo, hi = order[(pos - 1) % n], order[pos % n]
    d_lo = np.abs(_wrap(centres - bearings[lo]))
    d_hi = np.abs(_wrap(centres - bearings[hi]))
    nearest = np.where(d_lo <= d_hi, lo, hi)
    ranges = scan.ranges[nearest].astype(scan.ranges.dtype)
    intens = scan.intensities[nearest] if scan.intensities.size == n else scan.intensities
    if not conv.fill_nearest:
        # each raw sample lands in one bin only (the one its bearing rounds to); the others are holes
        own = np.round(_wrap(bearings - conv.angle_min) % (2 * math.pi) / inc).astype(int) % bins
        filled = np.zeros(bins, dtype=bool)
        filled[own] = True
        ranges = np.where(filled, ranges, np.inf).astype(scan.ranges.dtype)
        if intens.size == bins:
            intens = np.where(filled, intens, 0).astype(intens.dtype)
    period = scan.scan_time
    scan_time = period * conv.scan_time_factor
    return replace(scan, stamp=scan.stamp + conv.stamp_latency, angle_min=float(centres[0]), angle_increment=inc,
                   time_increment=scan_time / (bins - 1), scan_time=scan_time, ranges=ranges, intensities=intens)
