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

import struct
from collections.abc import Sequence

import numpy as np

from lidar_driver.scan import Scan, stamp_to_seconds


class ScanBytesError(ValueError):
    """The bytes are not a well-formed sensor_msgs/LaserScan."""


def _unpack(fmt: struct.Struct, data: bytes, at: int) -> tuple:
    if at + fmt.size > len(data):
        raise ScanBytesError(f"field at offset {at} runs past the {len(data)}-byte message")
    return fmt.unpack_from(data, at)


def _floats(data: bytes, at: int, count: int, dtype: str) -> np.ndarray:
    if at + 4 * count > len(data):
        raise ScanBytesError(f"sequence of {count} float32 at offset {at} runs past the {len(data)}-byte message")
    return np.frombuffer(data, dtype=dtype, count=count, offset=at)


_CDR = {order: (struct.Struct(e + "iII"), struct.Struct(e + "7fI"), struct.Struct(e + "I"), e + "f4")
        for order, e in (("little", "<"), ("big", ">"))}
_ROS1_HEAD, _ROS1_BODY, _ROS1_COUNT = struct.Struct("<III I"), struct.Struct("<7fI"), struct.Struct("<I")


def _scan(frame_id: str, sec: int, nanosec: int, head: Sequence[float], ranges: np.ndarray,
          intensities: np.ndarray) -> Scan:
    return Scan(frame_id=frame_id, stamp=stamp_to_seconds(sec, nanosec), angle_min=head[0], angle_increment=head[2],
                time_increment=head[3], scan_time=head[4], range_min=head[5], range_max=head[6],
                ranges=ranges.astype(np.float64), intensities=intensities.astype(np.float32))


def scan_from_cdr(data: bytes | memoryview) -> Scan:
    """A ROS 2 CDR sensor_msgs/msg/LaserScan as a Scan (what
    ``scan_from_msg(typestore.deserialize_cdr(data, ...))`` gives).  Offsets
    below count from the data start, 4 bytes into the message (CDR alignment
    is relative to it)."""
    data = bytes(data)
    if len(data) < 4 or data[:2] not in (b"\x00\x00", b"\x00\x01"):
        raise ScanBytesError("invalid or unsupported CDR encapsulation")
    header, body_fmt, count_fmt, dtype = _CDR["little" if data[1] else "big"]
    sec, nanosec, length = _unpack(header, data, 4)
    end = 16 + length
    if length < 1 or end > len(data):
        raise ScanBytesError(f"invalid frame_id length {length} at offset 8")
    if data[end - 1] != 0:
        raise ScanBytesError(f"missing frame_id terminator at offset {end - 5}")
    frame_id = data[16:end - 1].decode()
    at = ((end - 4 + 3) & ~3) + 4
    *head, n = _unpack(body_fmt, data, at)
    ranges = _floats(data, at + 32, n, dtype)
    at += 32 + 4 * n
    (m,) = _unpack(count_fmt, data, at)
    intensities = _floats(data, at + 4, m, dtype)
    at += 4 + 4 * m
    if at + 3 < len(data):
        raise ScanBytesError(f"{len(data) - at} bytes after the end of the LaserScan")
    return _scan(frame_id, sec, nanosec, head, ranges, intensities)


def scan_from_ros1(data: bytes | memoryview) -> Scan:
    """A ROS 1 sensor_msgs/LaserScan as a Scan (what the generic ROS 1
    deserialiser and ``scan_from_msg`` give)."""
    data = bytes(data)
    _seq, sec, nanosec, length = _unpack(_ROS1_HEAD, data, 0)
    end = 16 + length
    if end > len(data):
        raise ScanBytesError(f"invalid frame_id length {length} at offset 12")
    frame_id = data[16:end].decode()
    *head, n = _unpack(_ROS1_BODY, data, end)
    at = end + 32
    ranges = _floats(data, at, n, "<f4")
    at += 4 * n
    (m,) = _unpack(_ROS1_COUNT, data, at)
    intensities = _floats(data, at + 4, m, "<f4")
    if at + 4 + 4 * m != len(data):
        raise ScanBytesError(f"{len(data) - at - 4 - 4 * m} bytes after the end of the LaserScan")
    return _scan(frame_id, sec, nanosec, head, ranges, intensities)
