"""Many ROS 2 CDR sensor_msgs/LaserScan payloads into Scans at once.

:func:`lidar_driver.recording.cdr.scan_from_cdr` parses one message; a recording
holds thousands laid out alike (same frame_id length, same sample counts, so
the same byte offsets).  Those are stacked into one (S, L) byte matrix and
every field is read for all of them with one numpy call per field; the values
are those of ``scan_from_cdr`` bit for bit (the same float32 bytes widened the
same way, the stamp by the same two float operations).

:func:`scans_from_cdr` takes a list of payloads; :func:`scans_from_rows` takes
them already as rows, e.g. a strided view of the payloads where they lie in
a recording's bytes, so nothing is copied before the fields are read.

A payload that is not laid out like the block's first one (or the first one
itself when ``scan_from_cdr`` would reject it) gets ``None``: the caller
decodes it alone, so its errors and fallbacks are exactly the single path's.
"""
from __future__ import annotations

import struct
from collections.abc import Sequence

import numpy as np

from lidar_driver.scan import Scan

_ENCAPSULATION = {b"\x00\x00": ">", b"\x00\x01": "<"}
"""CDR encapsulation identifier (big / little endian) -> byte order."""


def _layout(data: bytes | memoryview) -> tuple[str, int, int, int, int] | None:
    """(byte order, end of frame_id, offset of the seven floats, n ranges, m
    intensities) of one payload, None where ``scan_from_cdr`` would not accept it."""
    order = _ENCAPSULATION.get(bytes(data[:2]))
    if order is None or len(data) < 16:
        return None
    (length,) = struct.unpack_from(order + "I", data, 12)
    end = 16 + length
    if length < 1 or end > len(data) or data[end - 1] != 0:
        return None
    at = ((end - 4 + 3) & ~3) + 4
    if at + 32 > len(data):
        return None
    (n,) = struct.unpack_from(order + "I", data, at + 28)
    tail = at + 32 + 4 * n
    if tail + 4 > len(data):
        return None
    (m,) = struct.unpack_from(order + "I", data, tail)
    last = tail + 4 + 4 * m
    if last > len(data) or last + 3 < len(data):
        return None
    return order, end, at, n, m


def _column(rows: np.ndarray, at: int, count: int, dtype: str) -> np.ndarray:
    """(S, count) values of ``dtype`` (4 bytes each) starting at byte ``at`` of every row."""
    return np.ascontiguousarray(rows[:, at:at + 4 * count]).view(dtype)


def _samples(rows: np.ndarray, at: int, n: int, m: int, f4: str) -> tuple[np.ndarray, np.ndarray]:
    """(S, n) float64 ranges and (S, m) float32 intensities, widened by
    ``astype`` straight from views of the rows' float32 bytes (no contiguous
    float32 copy first: it cost as much again as the widening)."""
    ranges = rows[:, at + 32:at + 32 + 4 * n].view(f4)
    intensities = rows[:, at + 36 + 4 * n:at + 36 + 4 * (n + m)].view(f4)
    return ranges.astype(np.float64), intensities.astype(np.float32)


def _frame_ids(rows: np.ndarray, end: int) -> list[str | None]:
    """Every row's frame_id (bytes 16 to its NUL), decoded once per distinct
    value; None where it is not UTF-8 (decoded alone, it fails the same way)."""
    width = end - 17
    if width == 0:
        return [""] * rows.shape[0]
    raw = np.ascontiguousarray(rows[:, 16:end - 1]).tobytes()
    names: dict[bytes, str | None] = {}
    out: list[str | None] = []
    for at in range(0, len(raw), width):
        value = raw[at:at + width]
        if value not in names:
            try:
                names[value] = value.decode()
            except UnicodeDecodeError:
                names[value] = None
        out.append(names[value])
    return out


def scans_from_cdr(payloads: Sequence[bytes | memoryview]) -> list[Scan | None]:
    """``scan_from_cdr`` of every payload, batched; None for a payload that is
    laid out differently from the first (decode it alone)."""
    out: list[Scan | None] = [None] * len(payloads)
    if not payloads:
        return out
    layout = _layout(payloads[0])
    if layout is None:
        return out
    size = len(payloads[0])
    same = [k for k, d in enumerate(payloads) if len(d) == size]
    rows = np.frombuffer(b"".join([payloads[k] for k in same]), dtype=np.uint8).reshape(len(same), size)
    for k, scan in zip(same, _decoded(rows, layout)):
        out[k] = scan
    return out


def scans_from_rows(rows: np.ndarray) -> list[Scan | None]:
    """``scan_from_cdr`` of every row of an (S, L) uint8 array of payloads of
    one length (a strided view into a recording's bytes does: nothing is
    copied first), batched; None for a row laid out unlike the first."""
    if rows.shape[0] == 0:
        return []
    layout = _layout(rows[0].tobytes())
    if layout is None:
        return [None] * rows.shape[0]
    return _decoded(rows, layout)


def _decoded(rows: np.ndarray, layout: tuple[str, int, int, int, int]) -> list[Scan | None]:
    """The Scan of every row laid out as ``layout`` (the first row's), None for the others."""
    order, end, at, n, m = layout
    out: list[Scan | None] = [None] * rows.shape[0]
    same: Sequence[int] = range(rows.shape[0])
    fixed = np.r_[0:2, 12:16, at + 28:at + 32, at + 32 + 4 * n:at + 36 + 4 * n]   # same identifier and counts
    alike = np.all(rows[:, fixed] == rows[0, fixed], axis=1) & (rows[:, end - 1] == 0)
    if not alike.all():
        same = np.flatnonzero(alike).tolist()
        rows = rows[alike]
    f4 = order + "f4"
    sec = _column(rows, 4, 1, order + "i4")[:, 0].astype(np.float64)
    nanosec = _column(rows, 8, 1, order + "u4")[:, 0].astype(np.float64)
    stamps = (sec + nanosec * 1e-9).tolist()                    # lidar_driver.scan.stamp_to_seconds
    angle_min, _, angle_increment, time_increment, scan_time, range_min, range_max = _column(rows, at, 7, f4).T.tolist()
    ranges, intensities = _samples(rows, at, n, m, f4)
    for k, frame, t, a0, da, dt, period, near, far, r, i in zip(
            same, _frame_ids(rows, end), stamps, angle_min, angle_increment, time_increment, scan_time,
            range_min, range_max, list(ranges), list(intensities)):
        if frame is not None:
            out[k] = Scan(frame, t, a0, da, dt, period, near, far, r, i)
    return out
