"""Conversion between :class:`lidar_driver.scan.Scan` and ``sensor_msgs/LaserScan``.

``scan_from_msg`` is duck-typed: it accepts an rclpy message or a message
deserialised by ``rosbags`` / ``mcap_ros2`` (same field names).
"""
from __future__ import annotations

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
