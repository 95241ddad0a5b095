"""Length pre-checks before a recording is read through its index.

rosbags' indexed readers call ``read(n)`` with ``n`` taken from the file;
CPython reserves ``n`` bytes before the read comes back short.  These walks
check every length and offset rosbags would follow against the file size
first (mmap slices: nothing is copied); a recording that fails one is read by
a linear salvage scan instead (:mod:`lidar_driver.recording.salvage`).

* MCAP (mcap.dev/spec): "Records" (opcode u8, length u64, body), "Footer
  (op=0x02)" (summary start, summary offset start), "Chunk (op=0x06)"
  (message start/end time, uncompressed size, uncompressed CRC, compression,
  records), "Chunk Index (op=0x08)" (chunk start offset, chunk length,
  message index offsets, message index length, compression, compressed and
  uncompressed size), "Message Index (op=0x07)".
* ROS bag format 2.0 (wiki.ros.org/Bags/Format/2.0): "Records", "Bag header"
  (op 0x03, ``index_pos``), "Chunk info" (op 0x06, ``chunk_pos``), "Chunk"
  (op 0x05).
* SQLite (sqlite.org/fileformat2.html): "The Database Header" (page size, a
  2-byte big-endian integer at offset 16, 1 meaning 65536; reserved bytes per
  page at offset 20) and "Pages" (the file is a whole number of pages).
"""
from __future__ import annotations

import mmap
import struct
from collections.abc import Iterable
from pathlib import Path

from lidar_driver.recording.framing import (
    MCAP_MAGIC,
    OP_CHUNK,
    OP_CHUNK_INDEX,
    OP_FOOTER,
    OP_MESSAGE_INDEX,
    ROS1_MAGIC,
    McapRecordCut,
    mapped,
    mcap_records,
    ros1_fields,
    u32,
)

MAX_COMPRESSION_RATIO = 1024
"""uncompressed/compressed size above which a chunk's claimed size is implausible
(lz4 tops out at 255, zstd/bz2 reach ~1000 only on constant data)"""


def length_problem(kind: str, files: Iterable[Path]) -> tuple[Path, int, str] | None:
    """(file, offset, reason) of the first length or offset field that does not fit
    its file, in any storage file rosbags would open (``kind``: the recording's,
    rosbag2 | mcap | sqlite3 | ros1); None when all fit."""
    check = {".mcap": mcap_length_problem, ".bag": ros1_length_problem}
    for file in files:
        kind_check = ros1_length_problem if kind == "ros1" else check.get(file.suffix)
        if kind_check is not None and (found := kind_check(file)):
            return (file, *found)
    return None


def mcap_length_problem(file: Path) -> tuple[int, str] | None:
    """(offset, reason) of the first MCAP record, footer offset or chunk index entry
    that does not fit the file."""
    mm = mapped(file)
    if mm is None or mm[:8] != MCAP_MAGIC:
        return None
    with mm:
        try:
            return _mcap_walk(mm, len(mm))
        except (struct.error, IndexError, UnicodeDecodeError) as exc:
            return 0, f"MCAP index fields unreadable ({exc})"


def _mcap_walk(mm: mmap.mmap, size: int) -> tuple[int, str] | None:
    """The data section's records up to the footer, then the footer's offsets
    and every chunk index entry against them."""
    records: dict[int, tuple[int, int]] = {}
    pos = 8
    try:
        for pos, op, body, nxt in mcap_records(mm, 8, size):
            records[pos] = (op, nxt - body)
            if op == OP_FOOTER:
                break
        else:
            return size if records else 8, "record header cut by the end of the file"
    except McapRecordCut as cut:
        if cut.op is None:
            return cut.pos, "record header cut by the end of the file"
        return cut.pos, f"record 0x{cut.op:02x} claims {cut.length} bytes, the file has {size - cut.pos - 9} after it"
    summary_start, summary_offsets = struct.unpack_from("<QQ", mm, pos + 9)
    for name, offset in (("summary start", summary_start), ("summary offset start", summary_offsets)):
        if offset and offset not in records:
            return pos, f"footer {name} {offset} is not a record of the file"
    for at, (op, _) in records.items():
        if op == OP_CHUNK_INDEX and (found := _mcap_chunk_index_problem(mm, at + 9, records)):
            return at, found
    return None


def _mcap_chunk_index_problem(mm: mmap.mmap, at: int, records: dict[int, tuple[int, int]]) -> str | None:
    """A chunk index entry must point at a chunk record of its length, with the same
    sizes, and at message index records."""
    _, _, chunk_at, chunk_length = struct.unpack_from("<QQQQ", mm, at)
    map_len = u32(mm, at + 32)
    for _, index_at in struct.iter_unpack("<HQ", mm[at + 36:at + 36 + map_len]):
        if records.get(index_at, (None,))[0] != OP_MESSAGE_INDEX:
            return f"chunk index points at {index_at}, not a message index record"
    p = at + 36 + map_len + 8
    clen = u32(mm, p)
    compression = mm[p + 4:p + 4 + clen].decode()
    compressed, uncompressed = struct.unpack_from("<QQ", mm, p + 4 + clen)
    op, length = records.get(chunk_at, (None, 0))
    if op != OP_CHUNK or chunk_length != 9 + length:
        return f"chunk index points at {chunk_at} ({chunk_length} bytes), not a chunk record"
    c_uncompressed = struct.unpack_from("<Q", mm, chunk_at + 9 + 16)[0]
    c_clen = u32(mm, chunk_at + 9 + 28)
    (c_records,) = struct.unpack_from("<Q", mm, chunk_at + 9 + 32 + c_clen)
    if (compressed, uncompressed) != (c_records, c_uncompressed) or 40 + c_clen + c_records > length:
        return f"chunk at {chunk_at}: sizes {compressed}/{uncompressed} disagree with its record"
    limit = compressed if compression == "" else MAX_COMPRESSION_RATIO * max(compressed, 1)
    if uncompressed > limit:
        return f"chunk at {chunk_at} claims {uncompressed} uncompressed bytes from {compressed}"
    return None


def ros1_length_problem(file: Path) -> tuple[int, str] | None:
    """(offset, reason) of the first ROS 1 record, index position or chunk position
    that does not fit the file."""
    mm = mapped(file)
    if mm is None or mm[:len(ROS1_MAGIC)] != ROS1_MAGIC:
        return None
    with mm:
        try:
            return _ros1_walk(mm, len(mm))
        except (struct.error, IndexError, ValueError, UnicodeDecodeError) as exc:
            return len(ROS1_MAGIC), f"bag index fields unreadable ({exc})"


def _ros1_walk(mm: mmap.mmap, size: int) -> tuple[int, str] | None:
    ops: dict[int, int] = {}
    refs: list[tuple[int, str, int, int]] = []   # (record at, what, position, wanted op)
    pos = len(ROS1_MAGIC)
    while pos < size:
        if pos + 4 > size:
            return pos, "record header length cut by the end of the file"
        hlen = u32(mm, pos)
        if pos + 8 + hlen > size:
            return pos, f"record header claims {hlen} bytes, the file has {size - pos - 4} after it"
        dlen = u32(mm, pos + 4 + hlen)
        if pos + 8 + hlen + dlen > size:
            return pos, f"record data claims {dlen} bytes, the file has {size - pos - 8 - hlen} after it"
        fields = ros1_fields(mm[pos + 4:pos + 4 + hlen])
        op = (fields.get("op") or b"\0")[0]
        ops[pos] = op
        if op == 0x03 and "index_pos" in fields:
            index_pos = struct.unpack("<Q", fields["index_pos"])[0]
            if index_pos:
                refs.append((pos, "index_pos", index_pos, -1))
        elif op == 0x06 and "chunk_pos" in fields:
            refs.append((pos, "chunk_pos", struct.unpack("<Q", fields["chunk_pos"])[0], 0x05))
        pos += 8 + hlen + dlen
    for at, what, target, want in refs:
        if target not in ops or (want >= 0 and ops[target] != want):
            return at, f"{what} {target} is not a record of the file"
    return None


def sqlite_size_problem(file: Path) -> str | None:
    """A database cut inside a page still opens; its size gives it away."""
    with file.open("rb") as f:
        head = f.read(100)
    if len(head) < 100:
        return "file shorter than the SQLite header"
    page, _ = page_geometry(head)
    if page is None:
        return f"implausible page size {int.from_bytes(head[16:18], 'big')} in the SQLite header"
    size = file.stat().st_size
    return None if size % page == 0 else f"file size {size} is not a multiple of the page size {page}"


def page_geometry(head: bytes) -> tuple[int | None, int]:
    """(page size, usable bytes per page) from the SQLite header; page None when the
    header's values are not ones SQLite writes (a power of two 512..65536, usable >= 480)."""
    page = int.from_bytes(head[16:18], "big")
    page = 65536 if page == 1 else page
    usable = page - head[20]
    if page < 512 or page & (page - 1) or usable < 480:
        return None, 0
    return page, usable


__all__ = ["MAX_COMPRESSION_RATIO", "length_problem", "mcap_length_problem", "page_geometry",
           "ros1_length_problem", "sqlite_size_problem"]
