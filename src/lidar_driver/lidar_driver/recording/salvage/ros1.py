"""Salvage parser of a damaged ROS 1 bag (specification: ROS bag format 2.0,
wiki.ros.org/Bags/Format/2.0).

Follows the format's sections:

* "Version": the file starts with ``#ROSBAG V2.0\\n``;
* "Records": ``header_len`` int32, header, ``data_len`` int32, data, walked
  one by one (:func:`lidar_driver.recording.framing.ros1_record`);
* "Headers": fields of ``field_len`` int32 then ``name=value``; the ``op``
  field gives the record's "Op codes";
* "Chunk" (op 0x05): ``compression`` (``none`` or ``bz2`` here; ``lz4`` is
  not read in a damaged bag) and the records it holds; a chunk cut by the
  damage gives up the records it still holds whole;
* "Connection" (op 0x07): header ``conn`` (uint32) and ``topic``; data a
  header of ``type``, ``md5sum``, ``message_definition`` and optionally
  ``latching``;
* "Message data" (op 0x02): header ``conn`` and ``time`` (uint32 seconds,
  uint32 nanoseconds), data the ROS 1 serialized message.
"""
from __future__ import annotations

import bz2
import struct
from collections.abc import Iterator

from lidar_driver.recording.channels import Channel, RawMessage
from lidar_driver.recording.errors import RecordingDamaged
from lidar_driver.recording.framing import ROS1_MAGIC, ros1_fields, ros1_record, u32
from lidar_driver.recording.salvage.scan import FileScan

OP_MESSAGE_DATA, OP_CHUNK, OP_CONNECTION = 0x02, 0x05, 0x07


class Ros1Scan(FileScan):
    """ROS 1 bag records one by one; chunks opened in place."""

    def run(self) -> Iterator[RawMessage]:
        """Every intact message in file order, then RecordingDamaged at the damage."""
        data = self.file.read_bytes()
        if not data.startswith(ROS1_MAGIC):
            raise self._damage("no '#ROSBAG V2.0' magic", 0)
        self.conns: dict[int, Channel] = {}
        pos = len(ROS1_MAGIC)
        while pos < len(data):
            self.at = pos
            header, body, nxt, cut = ros1_record(data, pos)
            if header is None:
                raise self._damage("truncated record", pos)
            op = (header.get("op") or b"\0")[0]
            try:
                if op == OP_CHUNK:
                    yield from self._chunk(header, body, pos, cut)
                elif op in (OP_MESSAGE_DATA, OP_CONNECTION) and not cut:
                    msg = self._record(op, header, body)
                    if msg is not None:
                        yield self._emit(msg)
            except RecordingDamaged:
                raise
            except Exception as exc:  # malformed fields
                raise self._damage(f"malformed record op 0x{op:02x}: {exc}", pos) from exc
            if cut:
                raise self._damage(f"record op 0x{op:02x} runs past the end", pos)
            pos = nxt

    def _chunk(self, header: dict[str, bytes], body: bytes, pos: int, cut: bool) -> Iterator[RawMessage]:
        compression = header.get("compression", b"none").decode()
        if compression == "bz2":
            inner = bz2.BZ2Decompressor().decompress(body)
        elif compression == "none":
            inner = body
        else:
            raise self._damage(f"chunk compression {compression!r} not supported in a damaged bag", pos)
        at = 0
        while at < len(inner):
            h, b, nxt, part = ros1_record(inner, at)
            if h is None or part:
                if cut:
                    return
                raise self._damage("chunk content malformed", pos)
            op = (h.get("op") or b"\0")[0]
            msg = self._record(op, h, b) if op in (OP_MESSAGE_DATA, OP_CONNECTION) else None
            if msg is not None:
                yield self._emit(msg)
            at = nxt

    def _record(self, op: int, header: dict[str, bytes], body: bytes) -> RawMessage | None:
        """A connection record registered, or a message data record's RawMessage."""
        cid = u32(header["conn"], 0)
        if op == OP_CONNECTION:
            fields = ros1_fields(body)
            typ = fields["type"].decode()
            msgtype = typ.replace("/", "/msg/", 1) if "/msg/" not in typ else typ
            text = fields.get("message_definition", b"").decode()
            self._register(msgtype, text, "msg")
            self.conns[cid] = Channel(header["topic"].decode(), msgtype, "ros1",
                                      fields.get("latching", b"0") == b"1", None, text)
            return None
        ch = self.conns.get(cid)
        if ch is None:
            raise ValueError(f"message on unknown connection {cid}")
        sec, nsec = struct.unpack("<II", header["time"])
        return RawMessage(ch.topic, ch.msgtype, sec * 1_000_000_000 + nsec, bytes(body), ch)


__all__ = ["Ros1Scan"]
