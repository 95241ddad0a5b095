"""Salvage parser of a damaged rosbag2 sqlite3 database (specification: the
SQLite database file format, sqlite.org/fileformat2.html).

First the rows are read through sqlite in insertion (rowid) order until
sqlite refuses.  When sqlite refuses the file outright (a truncated database
is "malformed" before the first row) or the file is not a whole number of
pages, the table b-tree leaf pages are parsed directly, following the
format's sections:

* "The Database Header": the 16-byte magic, the page size (2-byte big-endian
  at offset 16, 1 meaning 65536) and the reserved bytes per page (offset 20),
  giving the usable size U (:func:`lidar_driver.recording.precheck.page_geometry`);
* "B-tree Pages": the page header (8 bytes on a leaf page, after the 100-byte
  database header on page 1; flag 0x0D = table b-tree leaf, cell count at
  offset 3), then the cell pointer array of 2-byte big-endian offsets; a
  table-leaf cell is payload size (varint), rowid (varint), payload, and the
  first overflow page number when it spills;
* "Cell Payload Overflow Pages": a payload of P bytes is local when
  P <= X = U - 35, else K = M + (P - M) % (U - 4) bytes (or M when K > X)
  stay on the page, with M = (U - 12) * 32 / 255 - 23; each overflow page is
  a 4-byte next-page number and U - 4 bytes of payload;
* varints as defined there: 1 to 9 bytes, big-endian, 7 bits per byte with
  the high bit set on every byte but the last, the ninth byte giving 8 bits;
* "Record Format": a header (its size as a varint, then one serial type
  varint per column) and the values: 0 NULL; 1-6 big-endian two's complement
  integers of 1, 2, 3, 4, 6, 8 bytes; 7 big-endian IEEE 754 float; 8 and 9
  the integers 0 and 1; N >= 12 even a BLOB of (N - 12) / 2 bytes, N >= 13
  odd a text of (N - 13) / 2 bytes; 10 and 11 reserved.

The rows are told apart by their shape (rosbag2's ``messages``, ``topics``
and ``message_definitions`` tables), since the schema page may be lost.
"""
from __future__ import annotations

import sqlite3
import struct
from collections.abc import Iterator

from lidar_driver.recording.channels import Channel, RawMessage, qos_text_hints
from lidar_driver.recording.framing import SQLITE_MAGIC
from lidar_driver.recording.precheck import page_geometry, sqlite_size_problem
from lidar_driver.recording.salvage.scan import FileScan

TABLE_LEAF = 0x0D
"""b-tree page type flag of a table b-tree leaf page ("B-tree Pages")"""


class SqliteScan(FileScan):
    """rosbag2 sqlite3 rows through sqlite, or from the leaf pages when sqlite refuses."""

    def run(self) -> Iterator[RawMessage]:
        """Every intact message row, then RecordingDamaged at the damage."""
        if reason := sqlite_size_problem(self.file):
            yield from self._raw_pages(reason)
            return
        try:
            db = sqlite3.connect(f"file:{self.file}?mode=ro", uri=True)
            topics = db.execute("SELECT id, name, type, serialization_format, offered_qos_profiles "
                                "FROM topics").fetchall()
        except sqlite3.Error as exc:
            yield from self._raw_pages(f"sqlite refuses the file ({exc})")
            return
        defs: dict[str, tuple[str, str]] = {}
        try:
            for typ, enc, text in db.execute("SELECT topic_type, encoding, encoded_message_definition "
                                             "FROM message_definitions"):
                defs[typ] = (text, "idl" if "idl" in enc else "msg")
        except sqlite3.Error:  # version < 8 has no definitions table: the Jazzy store decodes
            pass
        except Exception as exc:  # a definition row of the wrong types
            db.close()
            raise self._damage(f"sqlite message_definitions unreadable: {type(exc).__name__}: {exc}") from exc
        try:
            chans = self._channels(topics, defs)
        except Exception as exc:  # a topics row of the wrong types
            db.close()
            raise self._damage(f"sqlite topics unreadable: {type(exc).__name__}: {exc}") from exc
        row = 0
        try:
            for row, tid, t, data in db.execute("SELECT id, topic_id, timestamp, data FROM messages ORDER BY id"):
                ch = chans[tid]
                yield self._emit(RawMessage(ch.topic, ch.msgtype, int(t), bytes(data), ch))
        except Exception as exc:  # sqlite errors, an unknown topic id, a NULL or mistyped column
            raise self._damage(f"sqlite: {type(exc).__name__}: {exc}", row=row + 1) from exc
        finally:
            db.close()

    def _channels(self, topics: list[tuple], defs: dict[str, tuple[str, str]]) -> dict[int, Channel]:
        chans = {}
        for tid, name, typ, enc, qos in topics:
            text, fmt = defs.get(typ, ("", "msg"))
            self._register(typ, text, fmt)
            chans[tid] = Channel(name, typ, enc, *qos_text_hints(qos or ""), text, fmt)
        return chans

    def _raw_pages(self, why: str) -> Iterator[RawMessage]:
        data = self.file.read_bytes()
        if len(data) < 100 or not data.startswith(SQLITE_MAGIC):
            raise self._damage(f"{why}; no SQLite header", 0)
        page, usable = page_geometry(data)
        if page is None:
            raise self._damage(f"{why}; implausible page size {int.from_bytes(data[16:18], 'big')} "
                               f"or reserved space {data[20]} in the SQLite header", 16)
        rows: dict[str, list[tuple]] = {"messages": [], "topics": [], "defs": []}
        for first in range(0, len(data), page):
            self.at = first
            for rowid, values in _leaf_rows(data, first, page, usable):
                kind = _rosbag2_table(values)
                if kind:
                    rows[kind].append((rowid, values))
        topics = [(rid, v[1], v[2], v[3], v[4]) for rid, v in rows["topics"]]
        defs = {v[1]: (v[3], "idl" if "idl" in v[2] else "msg") for _, v in rows["defs"]}
        chans = self._channels(topics, defs)
        last = 0
        for rowid, v in sorted(rows["messages"], key=lambda r: r[0]):
            ch = chans.get(v[1])
            if ch is not None:
                last = rowid
                yield self._emit(RawMessage(ch.topic, ch.msgtype, int(v[2]), bytes(v[3]), ch))
        raise self._damage(f"{why}; {self.counter[0]} rows recovered from its pages, "
                           f"file ends at {len(data)} bytes", len(data) - len(data) % page, last + 1)


def _varint(buf: bytes, at: int) -> tuple[int, int]:
    """(value, next position) of the varint at ``at`` (module docstring)."""
    value = 0
    for i in range(8):
        b = buf[at + i]
        value = (value << 7) | (b & 0x7F)
        if b < 0x80:
            return value, at + i + 1
    return (value << 8) | buf[at + 8], at + 9


def _leaf_rows(data: bytes, first: int, page: int, usable: int) -> Iterator[tuple[int, list]]:
    """(rowid, column values) of every complete cell of a table-leaf page."""
    hdr = first + (100 if first == 0 else 0)
    if hdr + 8 > len(data) or data[hdr] != TABLE_LEAF:
        return
    ncells = int.from_bytes(data[hdr + 3:hdr + 5], "big")
    for i in range(ncells):
        try:
            ptr = first + int.from_bytes(data[hdr + 8 + 2 * i:hdr + 10 + 2 * i], "big")
            size, at = _varint(data, ptr)
            rowid, at = _varint(data, at)
            payload = _cell_payload(data, at, size, page, usable)
            if payload is not None and len(payload) == size:
                yield rowid, _record(payload)
        except (IndexError, ValueError):  # a cell cut by the damage is skipped
            continue


def _cell_payload(data: bytes, at: int, size: int, page: int, usable: int) -> bytes | None:
    """The cell's payload, local part and overflow chain ("Cell Payload Overflow
    Pages"); None when the chain is lost with the damage."""
    most = usable - 35
    if size <= most:
        return data[at:at + size]
    least = (usable - 12) * 32 // 255 - 23
    local = least + (size - least) % (usable - 4)
    local = local if local <= most else least
    parts, nxt = [data[at:at + local]], int.from_bytes(data[at + local:at + local + 4], "big")
    remaining = size - local
    while remaining > 0:
        start = (nxt - 1) * page
        if nxt == 0 or start + page > len(data):
            return None  # overflow chain lost with the damage
        take = min(remaining, usable - 4)
        parts.append(data[start + 4:start + 4 + take])
        remaining -= take
        nxt = int.from_bytes(data[start:start + 4], "big")
    return b"".join(parts)


def _record(payload: bytes) -> list:
    """The column values of a record ("Record Format")."""
    hsize, at = _varint(payload, 0)
    if hsize > len(payload):
        raise ValueError("record header runs past its payload")
    types: list[int] = []
    while at < hsize:
        t, at = _varint(payload, at)
        types.append(t)
    values: list[int | float | bytes | str | None] = []
    at = hsize
    widths = {1: 1, 2: 2, 3: 3, 4: 4, 5: 6, 6: 8}
    for t in types:
        if t in widths:
            if at + widths[t] > len(payload):
                raise ValueError("integer column runs past its payload")
            values.append(int.from_bytes(payload[at:at + widths[t]], "big", signed=True))
            at += widths[t]
        elif t == 7:
            if at + 8 > len(payload):
                raise ValueError("float column runs past its payload")
            values.append(struct.unpack_from(">d", payload, at)[0])
            at += 8
        elif t in (0, 8, 9):
            values.append(None if t == 0 else t - 8)
        elif t >= 12:
            n = (t - 12) // 2
            if at + n > len(payload):
                raise ValueError("blob/text column runs past its payload")
            raw = payload[at:at + n]
            values.append(raw if t % 2 == 0 else raw.decode("utf-8", "replace"))
            at += n
        else:
            raise ValueError(f"reserved serial type {t}")
    if at > len(payload):
        raise ValueError("record runs past its payload")
    return values


def _rosbag2_table(v: list) -> str | None:
    """Which rosbag2 table a row belongs to, by its shape."""
    shape = [type(x) for x in v]
    if len(v) == 4 and shape[1:] == [int, int, bytes]:
        return "messages"
    if len(v) in (5, 6) and all(t is str for t in shape[1:5]) and v[1].startswith("/"):
        return "topics"
    if len(v) in (4, 5) and all(t is str for t in shape[1:4]) and "/msg/" in v[1]:
        return "defs"
    return None


__all__ = ["SqliteScan"]
