"""nav_msgs/Path serialised directly to CDR (little-endian XCDR1, the bytes
``rclpy.serialization.serialize_message`` produces) from arrays of times and
planar positions.

Building a Path of PoseStamped objects costs ~10 us per pose in rclpy's
message conversion (28 ms for the node's 3000-pose paths, twice per hop: most
of the fusion node's CPU); here every pose after the first is one fixed-size
record of a numpy structured array, so the cost is that of a memory copy.
``Publisher.publish(bytes)`` sends them as they are.

Layout (offsets after the 4-byte encapsulation header): Path = header
(stamp sec int32, nanosec uint32, frame_id string = uint32 length with the
NUL + bytes), then the poses as a sequence (uint32 count) of PoseStamped =
header (as above), Pose (position x, y, z and orientation x, y, z, w: doubles
aligned to 8).
"""
from __future__ import annotations

import struct

import numpy as np

ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR, little endian


def _align(offset: int, n: int) -> int:
    return -offset % n


def _header(offset: int, sec: int, nanosec: int, frame: bytes) -> bytes:
    """std_msgs/Header at ``offset`` (4-aligned): stamp and frame_id."""
    assert offset % 4 == 0
    return struct.pack("<iiI", sec, nanosec, len(frame) + 1) + frame + b"\x00"


def _stamps(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(sec, nanosec) of times in seconds, rounded to the nanosecond
    (lidar_driver.scan.seconds_to_stamp's rule, vectorised)."""
    ns = np.round(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64)
    return ns // 1_000_000_000, ns % 1_000_000_000


def _pose_records(frame: bytes, t: np.ndarray, xy: np.ndarray, start: int) -> bytes:
    """PoseStamped records from ``start`` (an offset with ``start % 8 == 0``)."""
    text = len(frame) + 1
    pad = _align(12 + text, 8)
    fields = [("sec", "<i4"), ("nanosec", "<u4"), ("length", "<u4"), ("frame", f"S{text}")]
    dtype = np.dtype(fields + ([("pad", f"V{pad}")] if pad else []) + [("pose", "<f8", (7,))])
    rec = np.zeros(len(t), dtype=dtype)
    rec["sec"], rec["nanosec"] = _stamps(t)
    rec["length"] = text
    rec["frame"] = frame
    rec["pose"][:, 0:2] = xy
    rec["pose"][:, 6] = 1.0  # orientation w: identity
    assert start % 8 == 0 and dtype.itemsize % 8 == 0
    return rec.tobytes()


def path_cdr(frame_id: str, stamp: float, t: np.ndarray, xy: np.ndarray) -> bytes:
    """Serialised nav_msgs/Path in ``frame_id`` stamped ``stamp`` (s) whose
    poses are at times ``t`` (n,) and positions ``xy`` (n, 2), z = 0, identity
    orientation, each stamped with its time in the same frame."""
    t = np.asarray(t, dtype=np.float64)
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if len(t) != len(xy):
        raise ValueError(f"path of {len(t)} times and {len(xy)} positions")
    frame = frame_id.encode()
    sec, nanosec = (int(v[0]) for v in _stamps(np.array([stamp])))
    out = bytearray(_header(0, sec, nanosec, frame))
    out += b"\x00" * _align(len(out), 4)
    out += struct.pack("<I", len(t))
    if len(t):
        first = len(out) + 12 + len(frame) + 1
        pad = _align(first, 8)     # the first pose's doubles: its own padding
        s0, n0 = _stamps(t[:1])
        out += _header(len(out), int(s0[0]), int(n0[0]), frame) + b"\x00" * pad
        out += struct.pack("<7d", xy[0, 0], xy[0, 1], 0.0, 0.0, 0.0, 0.0, 1.0)
        out += _pose_records(frame, t[1:], xy[1:], len(out))
    return ENCAPSULATION + bytes(out)
