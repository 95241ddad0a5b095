"""Framing of the three storage formats, shared by the length pre-checks
(:mod:`~lidar_driver.recording.precheck`), the direct mcap reader
(:mod:`~lidar_driver.recording.direct`) and the salvage parsers
(:mod:`~lidar_driver.recording.salvage`): magic numbers, read-only maps of
storage files, the one MCAP record walker, ROS 1 record headers.

* MCAP (specification at mcap.dev/spec): "Magic" (``\\x89MCAP0\\r\\n`` at
  both ends of the file); "Records": ``opcode u8``, ``length u64``, body of
  ``length`` bytes, little-endian ("Serialization": fixed-width integers;
  ``String`` = ``uint32`` byte length + UTF-8; ``Map`` = ``uint32`` byte
  length + key/value pairs).
* ROS bag format 2.0 (wiki.ros.org/Bags/Format/2.0): "Version"
  (``#ROSBAG V2.0\\n``); "Records": ``header_len int32``, header,
  ``data_len int32``, data; "Headers": fields of ``field_len int32`` then
  ``name=value``; "Op codes" in the header's ``op`` field.
* SQLite (sqlite.org/fileformat2.html): "The Database Header" starts with
  ``SQLite format 3\\0``.
"""
from __future__ import annotations

import mmap
import struct
from collections.abc import Container, Iterator
from pathlib import Path

MCAP_MAGIC = b"\x89MCAP0\r\n"
ROS1_MAGIC = b"#ROSBAG V2.0\n"
SQLITE_MAGIC = b"SQLite format 3\0"

# MCAP opcodes (spec "Records"; the ones read here)
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_STATISTICS, OP_SUMMARY_OFFSET = 0x07, 0x08, 0x0B, 0x0E

FOOTER_HEAD = bytes([OP_FOOTER]) + struct.pack("<Q", 20)
"""spec "Footer (op=0x02)": opcode and length of its 20-byte body
(summary start u64, summary offset start u64, summary CRC u32)"""

_U32, _U64 = struct.Struct("<I"), struct.Struct("<Q")


def mapped(file: Path) -> mmap.mmap | None:
    """A read-only map of ``file``; None when it is empty or unreadable."""
    try:
        with file.open("rb") as f:
            return mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
    except (OSError, ValueError):  # empty or unreadable: the callers report it their own way
        return None


def u32(buf: bytes | mmap.mmap, at: int) -> int:
    """The little-endian ``uint32`` at ``at``."""
    return _U32.unpack_from(buf, at)[0]


class McapRecordCut(Exception):
    """An MCAP record runs past the end of its buffer: ``op`` and ``length``
    are None when even its 9-byte opcode and length are cut."""

    def __init__(self, pos: int, op: int | None = None, length: int | None = None) -> None:
        self.pos, self.op, self.length = pos, op, length
        what = "record header" if op is None else f"record 0x{op:02x} of {length} bytes"
        super().__init__(f"{what} at {pos} runs past the end")


def mcap_record(buf: bytes | mmap.mmap | memoryview, pos: int, end: int) -> tuple[int, int, int]:
    """(opcode, body start, body end) of the MCAP record at ``pos`` (spec
    "Records": opcode u8, length u64, body); :class:`McapRecordCut` when it
    does not end by ``end``."""
    if pos + 9 > end:
        raise McapRecordCut(pos)
    op, length = buf[pos], _U64.unpack_from(buf, pos + 1)[0]
    if pos + 9 + length > end:
        raise McapRecordCut(pos, op, length)
    return op, pos + 9, pos + 9 + length


def mcap_records(buf: bytes | mmap.mmap | memoryview, pos: int, end: int,
                 stop: Container[int] = ()) -> Iterator[tuple[int, int, int, int]]:
    """(position, opcode, body start, body end) of every MCAP record from
    ``pos`` to ``end``, the one walker of this package.  A record whose opcode
    is in ``stop`` ends the walk before its length is checked (the salvage
    scan stops at the footer, the summary reader at the footer or the summary
    offsets); a record cut by ``end`` raises :class:`McapRecordCut`."""
    while pos < end:
        if stop and pos + 9 <= end and buf[pos] in stop:
            return
        op, body, nxt = mcap_record(buf, pos, end)
        yield pos, op, body, nxt
        pos = nxt


def ros1_fields(buf: bytes | mmap.mmap) -> dict[str, bytes]:
    """ROS bag 2.0 "Headers": ``field_len int32`` then ``name=value``, to the end of ``buf``."""
    out, p = {}, 0
    while p + 4 <= len(buf):
        n = u32(buf, p)
        if p + 4 + n > len(buf):
            raise ValueError("header field runs past its header")
        name, _, value = buf[p + 4:p + 4 + n].partition(b"=")
        out[name.decode()] = value
        p += 4 + n
    return out


def ros1_record(buf: bytes, pos: int) -> tuple[dict[str, bytes] | None, bytes, int, bool]:
    """ROS bag 2.0 "Records" (``header_len``, header, ``data_len``, data) at
    ``pos``: (header fields, data, next position, cut short?); the header is
    None when even it is unreadable."""
    if pos + 4 > len(buf):
        return None, b"", pos, True
    hlen = u32(buf, pos)
    if pos + 8 + hlen > len(buf):
        return None, b"", pos, True
    try:
        header = ros1_fields(buf[pos + 4:pos + 4 + hlen])
    except (ValueError, UnicodeDecodeError):
        return None, b"", pos, True
    dlen = u32(buf, pos + 4 + hlen)
    at = pos + 8 + hlen
    return header, buf[at:at + dlen], at + dlen, at + dlen > len(buf)


__all__ = ["FOOTER_HEAD", "MCAP_MAGIC", "ROS1_MAGIC", "SQLITE_MAGIC", "McapRecordCut", "mapped", "mcap_record",
           "mcap_records", "ros1_fields", "ros1_record", "u32"]
