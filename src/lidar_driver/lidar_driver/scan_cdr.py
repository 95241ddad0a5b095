"""sensor_msgs/LaserScan straight from its serialized bytes into a Scan.

A fast path beside the generic deserialiser (rosbags): the message is a
header, seven float32 and two float32 sequences, so ``np.frombuffer`` reads it
without building a message object.  Two encodings:

* ROS 2 CDR (XCDR1, plain CDR little or big endian): 4-byte encapsulation
  header, then Header (int32 sec, uint32 nanosec, string frame_id with its
  NUL, length including it), every field 4-aligned from the data start.
* ROS 1: Header (uint32 seq, uint32 secs, uint32 nsecs, string frame_id
  without NUL), no alignment, little endian.

The checks are those of the generic deserialiser (string length and
terminator, sequence bounds, trailing size), so a damaged message fails here
as it fails there, with :class:`ScanBytesError`.
"""
from __future__ import annotations

import numpy as np

from lidar_driver.scan import Scan, stamp_to_seconds

_FLOATS = 7
"""angle_min, angle_max, angle_increment, time_increment, scan_time, range_min, range_max"""


class ScanBytesError(ValueError):
    """The bytes are not a well-formed sensor_msgs/LaserScan."""


def _u32(data: bytes, at: int, order: str) -> int:
    if at + 4 > len(data):
        raise ScanBytesError(f"field at offset {at} runs past the {len(data)}-byte message")
    return int.from_bytes(data[at:at + 4], order)


def _floats(data: bytes, at: int, count: int, dtype: str) -> np.ndarray:
    if count < 0 or at + 4 * count > len(data):
        raise ScanBytesError(f"sequence of {count} float32 at offset {at} runs past the {len(data)}-byte message")
    return np.frombuffer(data, dtype=dtype, count=count, offset=at)


def _scan(frame_id: str, sec: int, nanosec: int, head: np.ndarray, ranges: np.ndarray,
          intensities: np.ndarray) -> Scan:
    f = head.astype(np.float64).tolist()
    return Scan(frame_id=frame_id, stamp=stamp_to_seconds(sec, nanosec), angle_min=f[0], angle_increment=f[2],
                time_increment=f[3], scan_time=f[4], range_min=f[5], range_max=f[6],
                ranges=ranges.astype(np.float64), intensities=intensities.astype(np.float32))


def scan_from_cdr(data: bytes | memoryview) -> Scan:
    """A ROS 2 CDR sensor_msgs/msg/LaserScan as a Scan (what
    ``scan_from_msg(typestore.deserialize_cdr(data, ...))`` gives)."""
    data = bytes(data)
    if len(data) < 4 or data[:2] not in (b"\x00\x00", b"\x00\x01"):
        raise ScanBytesError("invalid or unsupported CDR encapsulation")
    order, fmt = ("little", "<f4") if data[1] else ("big", ">f4")
    body = data[4:]
    length = _u32(body, 8, order)
    sec = int.from_bytes(body[0:4], order, signed=True)
    nanosec = _u32(body, 4, order)
    end = 12 + length
    if length < 1 or end > len(body):
        raise ScanBytesError(f"invalid frame_id length {length} at offset 8")
    if body[end - 1] != 0:
        raise ScanBytesError(f"missing frame_id terminator at offset {end - 1}")
    frame_id = body[12:end - 1].decode()
    at = (end + 3) & ~3
    head = _floats(body, at, _FLOATS, fmt)
    at += 4 * _FLOATS
    n = _u32(body, at, order)
    ranges = _floats(body, at + 4, n, fmt)
    at += 4 + 4 * n
    m = _u32(body, at, order)
    intensities = _floats(body, at + 4, m, fmt)
    at += 4 + 4 * m
    if at + 3 < len(body):
        raise ScanBytesError(f"{len(body) - at} bytes after the end of the LaserScan")
    return _scan(frame_id, sec, nanosec, head, ranges, intensities)


def scan_from_ros1(data: bytes | memoryview) -> Scan:
    """A ROS 1 sensor_msgs/LaserScan as a Scan (what the generic ROS 1
    deserialiser and ``scan_from_msg`` give)."""
    data = bytes(data)
    sec, nanosec = _u32(data, 4, "little"), _u32(data, 8, "little")
    length = _u32(data, 12, "little")
    end = 16 + length
    if end > len(data):
        raise ScanBytesError(f"invalid frame_id length {length} at offset 12")
    frame_id = data[16:end].decode()
    head = _floats(data, end, _FLOATS, "<f4")
    at = end + 4 * _FLOATS
    n = _u32(data, at, "little")
    ranges = _floats(data, at + 4, n, "<f4")
    at += 4 + 4 * n
    m = _u32(data, at, "little")
    intensities = _floats(data, at + 4, m, "<f4")
    if at + 4 + 4 * m != len(data):
        raise ScanBytesError(f"{len(data) - at - 4 - 4 * m} bytes after the end of the LaserScan")
    return _scan(frame_id, sec, nanosec, head, ranges, intensities)
