"""Salvage parser of a damaged MCAP file (specification: mcap.dev/spec).

Follows the spec's sections:

* "Magic": the file starts with ``\\x89MCAP0\\r\\n``;
* "Records": opcode u8, length u64, body, walked one by one from the magic
  (:func:`lidar_driver.recording.framing.mcap_records`) up to the "Footer
  (op=0x02)";
* "Schema (op=0x03)": id u16, name String, encoding String, data
  (uint32-prefixed bytes; ``ros2msg`` or ``ros2idl`` text);
* "Channel (op=0x04)": id u16, schema id u16, topic String, message encoding
  String, metadata Map<String, String> (rosbag2 keeps ``offered_qos_profiles``
  there);
* "Message (op=0x05)": channel id u16, sequence u32, log time u64, publish
  time u64, then the payload to the end of the record;
* "Chunk (op=0x06)": message start and end time u64, uncompressed size u64,
  uncompressed CRC u32, compression String, records (uint64-prefixed bytes)
  holding schema, channel and message records.  An uncompressed chunk is
  walked in place, so one cut short by the damage still gives up the
  messages it holds; a compressed one is decompressed whole or not at all.
"""
from __future__ import annotations

import struct
from collections.abc import Iterator

from lidar_driver.recording.channels import Channel, RawMessage, qos_text_hints
from lidar_driver.recording.errors import RecordingDamaged
from lidar_driver.recording.framing import (
    MCAP_MAGIC,
    OP_CHANNEL,
    OP_CHUNK,
    OP_FOOTER,
    OP_MESSAGE,
    OP_SCHEMA,
    McapRecordCut,
    mcap_records,
    u32,
)
from lidar_driver.recording.salvage.scan import FileScan


class McapScan(FileScan):
    """MCAP records one by one; chunks are opened in place."""

    def run(self) -> Iterator[RawMessage]:
        """Every intact message in file order, then RecordingDamaged at the damage."""
        data = self.file.read_bytes()
        if not data.startswith(MCAP_MAGIC):
            raise self._damage("no MCAP magic", 0)
        self.schemas: dict[int, tuple[str, str, str]] = {}
        self.chans: dict[int, Channel] = {}
        yield from self._records(data, 8, len(data), 0, top=True)

    def _records(self, buf: bytes, pos: int, end: int, base: int, top: bool) -> Iterator[RawMessage]:
        """The records of ``buf[pos:end]`` (the data section when ``top``, else
        a chunk's records; ``base``: the file offset of ``buf``)."""
        try:
            for pos, op, body, nxt in mcap_records(buf, pos, end, stop=(OP_FOOTER,) if top else ()):
                if top:
                    self.at = base + pos
                try:
                    if op == OP_CHUNK and top:
                        yield from self._chunk(buf, body, nxt, base, cut=False)
                    elif op in (OP_SCHEMA, OP_CHANNEL, OP_MESSAGE):
                        msg = self._record(op, buf[body:nxt])
                        if msg is not None:
                            yield self._emit(msg)
                except RecordingDamaged:
                    raise
                except Exception as exc:  # malformed fields inside a record
                    raise self._damage(f"malformed record 0x{op:02x}: {exc}", base + pos) from exc
        except McapRecordCut as cut:
            if cut.op is None:
                raise self._damage("truncated record header", base + cut.pos) from None
            if top:
                self.at = base + cut.pos
            if cut.op == OP_CHUNK and top:
                try:
                    yield from self._chunk(buf, cut.pos + 9, end, base, cut=True)
                except (struct.error, UnicodeDecodeError):
                    pass  # the chunk's own header is cut: nothing more to salvage
            raise self._damage(f"record 0x{cut.op:02x} of {cut.length} bytes runs past the end",
                               base + cut.pos) from None

    def _chunk(self, buf: bytes, at: int, end: int, base: int, cut: bool) -> Iterator[RawMessage]:
        """The messages of the chunk whose body starts at ``at`` (spec "Chunk (op=0x06)")."""
        _, _, size, _crc = struct.unpack_from("<QQQI", buf, at)
        clen = u32(buf, at + 28)
        compression = buf[at + 32:at + 32 + clen].decode()
        (rlen,) = struct.unpack_from("<Q", buf, at + 32 + clen)
        rec_at = at + 40 + clen
        if compression == "":
            yield from self._records(buf, rec_at, min(rec_at + rlen, end), base, top=False)
            return
        if cut:
            return
        from rosbags.rosbag2.storage_mcap import decompress  # lz4/zstd when installed
        inner = decompress(buf[rec_at:rec_at + rlen], compression, size, _crc)
        yield from self._records(inner, 0, len(inner), base + at, top=False)

    def _record(self, op: int, body: bytes) -> RawMessage | None:
        """A schema or channel record registered, or a message record's RawMessage."""
        if op == OP_SCHEMA:
            sid = struct.unpack_from("<H", body)[0]
            name, p = _string(body, 2)
            enc, p = _string(body, p)
            dlen = u32(body, p)
            text = body[p + 4:p + 4 + dlen].decode()
            self.schemas[sid] = (name, enc, text)
            self._register(name, text, "idl" if enc == "ros2idl" else "msg")
            return None
        if op == OP_CHANNEL:
            cid, sid = struct.unpack_from("<HH", body)
            topic, p = _string(body, 4)
            enc, p = _string(body, p)
            meta = _map(body, p)
            name, _, text = self.schemas.get(sid, ("", "", ""))
            latched, reliable = qos_text_hints(meta.get("offered_qos_profiles", ""))
            self.chans[cid] = Channel(topic, name, enc, latched, reliable, text)
            return None
        cid, _seq, log_time = struct.unpack_from("<HIQ", body)
        ch = self.chans.get(cid)
        if ch is None:
            raise ValueError(f"message on unknown channel {cid}")
        return RawMessage(ch.topic, ch.msgtype, log_time, bytes(body[22:]), ch)


def _string(buf: bytes, at: int) -> tuple[str, int]:
    """spec "Serialization": String = uint32 byte length, UTF-8 bytes."""
    n = u32(buf, at)
    if at + 4 + n > len(buf):
        raise ValueError("string runs past its record")
    return buf[at + 4:at + 4 + n].decode(), at + 4 + n


def _map(buf: bytes, at: int) -> dict[str, str]:
    """spec "Serialization": Map<String, String> = uint32 byte length, key/value pairs."""
    n, p, out = u32(buf, at), at + 4, {}
    while p < at + 4 + n:
        k, p = _string(buf, p)
        v, p = _string(buf, p)
        out[k] = v
    return out


__all__ = ["McapScan"]
