"""Conversion between :class:`lidar_driver.scan.Scan` and ``sensor_msgs/LaserScan``.

``scan_from_msg`` is duck-typed: it accepts an rclpy message or a message
deserialised by ``rosbags`` / ``mcap_ros2`` (same field names).
"""
from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from typing import Any

import numpy as np
from sensor_msgs.msg import LaserScan

from lidar_driver.scan import Scan, seconds_to_stamp, stamp_to_seconds


def scan_to_msg(scan: Scan) -> LaserScan:
    """A sensor_msgs/LaserScan of ``scan``."""
    msg = LaserScan()
    msg.header.frame_id = scan.frame_id
    msg.header.stamp.sec, msg.header.stamp.nanosec = seconds_to_stamp(scan.stamp)
    msg.angle_min = float(scan.angle_min)
    msg.angle_max = float(scan.angle_max)
    msg.angle_increment = float(scan.angle_increment)
    msg.time_increment = float(scan.time_increment)
    msg.scan_time = float(scan.scan_time)
    msg.range_min = float(scan.range_min)
    msg.range_max = float(scan.range_max)
    msg.ranges = np.asarray(scan.ranges, dtype=np.float32)
    msg.intensities = np.asarray(scan.intensities, dtype=np.float32)
    return msg


def scan_from_msg(msg: Any) -> Scan:
    """A Scan of a LaserScan message (rclpy, rosbags or mcap_ros2: duck-typed)."""
    return Scan(
        frame_id=str(msg.header.frame_id),
        stamp=stamp_to_seconds(msg.header.stamp.sec, msg.header.stamp.nanosec),
        angle_min=float(msg.angle_min),
        angle_increment=float(msg.angle_increment),
        time_increment=float(msg.time_increment),
        scan_time=float(msg.scan_time),
        range_min=float(msg.range_min),
        range_max=float(msg.range_max),
        ranges=np.asarray(msg.ranges, dtype=np.float64),
        intensities=np.asarray(msg.intensities, dtype=np.float32),
    )


# --------------------------------------------------------------------------- other drivers' conventions
# docs/sensor_conventions.md gives each driver's convention and its source.

CONVENTIONS = ("project", "sllidar", "ydlidar", "urg_node")
SCAN_ORDERS = ("auto", "acquisition", "reversed")
"""Per-sensor override of the sample order: ``auto`` recognises the driver,
``acquisition`` = ranges[0] taken first, ``reversed`` = ranges[-1] taken first."""
SLLIDAR_RANGE_MIN = 0.15
"""range_min that sllidar_ros2 / rplidar_ros write into every scan (m)."""


def recognise_convention(scan: Scan) -> str:
    """Which driver's convention a scan looks like (one of CONVENTIONS):

    * ``sllidar`` (sllidar_ros2, rplidar_ros): a positive angle_increment over
      a full or 359-degree turn, range_min 0.15, time_increment = scan_time /
      (size - 1) -- the samples are in reverse acquisition order;
    * ``ydlidar`` (ydlidar_ros2_driver): a positive increment, range_min > 0
      and zeros for the bins without a return, binned by angle;
    * ``urg_node``: a positive increment over less than a turn, NaN for no
      return -- acquisition order, the project's convention;
    * ``project``: anything else (acquisition order as given)."""
    n = scan.size
    inc = scan.angle_increment
    if n < 3 or not inc > 0:
        return "project"
    span = abs(inc) * (n - 1)
    r = scan.ranges
    per_sample = scan.scan_time / (n - 1) if scan.scan_time > 0 else float("nan")
    if (span >= np.deg2rad(355.0) and abs(scan.range_min - SLLIDAR_RANGE_MIN) < 1e-6
            and abs(scan.time_increment - per_sample) <= 1e-6 * max(per_sample, 1e-12)):
        return "sllidar"
    if span >= np.deg2rad(355.0) and scan.range_min > 0 and np.any(r == 0.0):
        return "ydlidar"
    if span < np.deg2rad(355.0) and np.any(np.isnan(r)):
        return "urg_node"
    return "project"


def to_project_convention(scan: Scan, scan_order: str = "auto", period: float | None = None) -> Scan:
    """``scan`` in the project's convention (lidar_driver.scan): samples in
    acquisition order (reversed when ``scan_order`` says so, or ``auto``
    recognises an sllidar_ros2 / rplidar_ros scan), every NaN, zero or
    sub-range_min return as inf, and with ``period`` (the rotation period
    measured from the stamps, :class:`ScanPeriodTracker`) as scan_time and
    time_increment = period x |angle_increment| / 2 pi (the drivers' own are
    the read's duration, not the turn's)."""
    if scan_order not in SCAN_ORDERS:
        raise ValueError(f"scan_order must be one of {SCAN_ORDERS}, got {scan_order!r}")
    reverse = scan_order == "reversed" or (scan_order == "auto" and recognise_convention(scan) == "sllidar")
    r = np.asarray(scan.ranges, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        r = np.where(np.isfinite(r) & (r > 0.0) & (r >= scan.range_min), r, np.inf)
    intens = np.asarray(scan.intensities)
    angle_min, inc = scan.angle_min, scan.angle_increment
    if reverse:
        r = r[::-1].copy()
        intens = intens[::-1].copy() if intens.size == r.size else intens
        angle_min, inc = scan.angle_min + (scan.size - 1) * scan.angle_increment, -scan.angle_increment
    time_increment, scan_time = scan.time_increment, scan.scan_time
    if period is not None and period > 0:
        scan_time = period
        time_increment = period * abs(inc) / (2.0 * np.pi)
    return Scan(scan.frame_id, scan.stamp, angle_min, inc, time_increment, scan_time, scan.range_min,
                scan.range_max, r, intens)


class ScanPeriodTracker:
    """A sensor's rotation period from its stamps: the median of the last
    ``keep`` stamp differences, a difference of about k periods (missed
    turns) counted as k."""

    def __init__(self, keep: int = 50) -> None:
        self.keep = keep
        self._last: float | None = None
        self._diffs: list[float] = []
        self.missed_turns = 0

    def add(self, stamp: float) -> float | None:
        """One scan's stamp; the period so far (None until two stamps)."""
        if self._last is not None and stamp > self._last:
            d = stamp - self._last
            period = self.period
            if period is not None and d > 1.5 * period:
                k = int(round(d / period))
                self.missed_turns += k - 1
                d /= k
            self._diffs.append(d)
            if len(self._diffs) > self.keep:
                del self._diffs[0]
        self._last = stamp
        return self.period

    @property
    def period(self) -> float | None:
        """The median period (s), None until measured."""
        return float(np.median(self._diffs)) if self._diffs else None


def sensor_scans(stream: Iterable[tuple[str, Scan]], sensor_of: Mapping[str, str], converted: Iterable[str],
                 scan_order: Mapping[str, str] | None = None) -> Iterator[tuple[str, Scan]]:
    """(sensor, scan) of a recording's (topic, scan) pairs, ``sensor_of`` = {topic:
    sensor}; the scans of a ``converted`` sensor (another driver's recording) or of one
    with a ``scan_order`` take the sensor's name, the project's convention (the order
    recognised, or ``scan_order``'s) and the rotation period measured from their stamps."""
    order = dict(scan_order or {})
    periods = {s: ScanPeriodTracker() for s in {*converted, *order}}
    for topic, scan in stream:
        sensor = sensor_of[topic]
        if sensor in periods:
            scan.frame_id = sensor
            scan = to_project_convention(scan, order.get(sensor, "auto"), periods[sensor].add(scan.stamp))
        yield sensor, scan
