"""An intact, indexed ROS 2 recording with mcap storage read straight from its
chunks, giving what rosbags' indexed reader gives, in its order.

rosbags (``AnyReader`` over ``rosbag2.Reader``) opens a recording by parsing
metadata.yaml and every channel's QoS text with ruamel, parsing every message
definition and checking its hash, then merges the chunks' messages through a
heap, one bytes object and tuple per message.  For the common case - a plain
``.mcap`` file or a rosbag2 directory of mcap files, indexed, chunks that
decompress and hold well-formed message records - :func:`open_direct` does
the same reads at the same offsets with the same checks, and gives the
messages' places in the file instead of copies:

* order: within one storage file, the messages sorted by log time, ties by
  the chunk's offset, then by their place in the chunk (what rosbags' per-chunk
  stable sort merged by ``heapq.merge`` on ``(log time, chunk offset)`` gives);
  the files of a rosbag2 directory one after the other, in the order of
  ``relative_file_paths`` (rosbags reads its storages in turn);
* filters: the chunks rosbags reads (the chunk index's, those whose message
  index counts a wanted channel) and their messages inside the chunk's
  indexed time range on a wanted channel;
* validation: the header profile, footer, summary records, chunk sizes, CRCs,
  record lengths, metadata keys, QoS profiles and message definitions
  (parsed, or known to be the ROS 2 Jazzy definitions rosbags would parse
  them into) as rosbags checks them.

Anything else - no summary or chunk index, an unreadable field, a compression
or storage it does not know, a YAML text outside :mod:`lidar_driver.recording.rosbag2_yaml`'s
subset, a definition that would have to be parsed but fails - raises
:class:`NotDirect` before any message is given; the caller then reads the
recording through rosbags (``Recording.messages``), so a damaged recording
takes the path through rosbags and the salvage scans, and gives their reports.
"""
from __future__ import annotations

import struct
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path, PurePath
from typing import Any

import numpy as np
from rosbags.interfaces import Connection, ConnectionExtRosbag2, MessageDefinition, MessageDefinitionFormat, Qos
from rosbags.rosbag2.storage_mcap import Schema, decompress, get_msgdef
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from lidar_driver.recording.channels import QosUnreadable, jazzy, read_qos
from lidar_driver.recording.framing import (
    FOOTER_HEAD,
    MCAP_MAGIC,
    OP_CHANNEL,
    OP_CHUNK_INDEX,
    OP_FOOTER,
    OP_HEADER,
    OP_MESSAGE,
    OP_SCHEMA,
    OP_STATISTICS,
    OP_SUMMARY_OFFSET,
    McapRecordCut,
    mapped,
    mcap_record,
    mcap_records,
)
from lidar_driver.recording.rosbag2_yaml import YamlSubsetError, load

MAX_HELD_BYTES = 256 << 20
"""decompressed chunk bytes held at once; a recording needing more is read through rosbags"""

_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
_MAX_SEEK = 2**63 - 1

_MESSAGE_HEAD = struct.Struct("<BQHIQ")   # op, record length, channel id, sequence, log time


class NotDirect(Exception):
    """The recording is not the plain indexed case: read it through rosbags."""


@dataclass(frozen=True)
class Chunk:
    """A chunk index entry (the fields rosbags' ``ChunkInfo`` holds)."""

    start_time: int
    end_time: int
    offset: int
    length: int
    compression: str
    compressed_size: int
    uncompressed_size: int
    channel_count: dict[int, int]


@dataclass
class McapIndex:
    """One mcap storage file's summary as rosbags' ``McapReader`` reads it."""

    path: Path
    data: Any
    schemas: dict[int, tuple[str, str, str]]
    connections: list[Connection]
    chunks: list[Chunk]
    qos_texts: dict[str, list[Qos]] = field(default_factory=dict)


@dataclass(frozen=True)
class Placed:
    """Messages of one storage file in reading order: ``buffers[k][start:end]``
    is the payload of the i-th message with ``k = buffer[i]``; ``connection``
    indexes the recording's connections."""

    buffers: list[Any]
    buffer: np.ndarray
    start: np.ndarray
    end: np.ndarray
    log_time: np.ndarray
    connection: np.ndarray


class _Body:
    """Bounded reads of one record body, each raising NotDirect when short
    (where rosbags' ``read_exact`` or ``struct`` would raise)."""

    def __init__(self, buf: Any, at: int, end: int) -> None:
        self.buf, self.at, self.end = buf, at, end

    def take(self, n: int) -> int:
        at = self.at
        if n < 0 or at + n > self.end:
            raise NotDirect(f"field of {n} bytes at offset {at} runs past its record")
        self.at = at + n
        return at

    def u16(self) -> int:
        return _U16.unpack_from(self.buf, self.take(2))[0]

    def u32(self) -> int:
        return _U32.unpack_from(self.buf, self.take(4))[0]

    def u64(self) -> int:
        return _U64.unpack_from(self.buf, self.take(8))[0]

    def raw(self) -> bytes:
        n = self.u32()
        at = self.take(n)
        return bytes(self.buf[at:at + n])

    def string(self) -> str:
        try:
            return self.raw().decode()
        except UnicodeDecodeError as exc:
            raise NotDirect(f"string field not UTF-8: {exc}") from exc


def _mapped(path: Path) -> Any:
    buf = mapped(path)
    if buf is None:
        raise NotDirect(f"{path}: empty or unreadable")
    return buf


def _record(buf: Any, at: int, size: int) -> tuple[int, _Body, int]:
    """(op, body reader, next record's offset) of the record at ``at``."""
    try:
        op, body, nxt = mcap_record(buf, at, size)
    except McapRecordCut as cut:
        raise NotDirect(str(cut)) from None
    return op, _Body(buf, body, nxt), nxt


def read_index(path: Path) -> McapIndex:
    """The file's schemas, connections and chunk index (``McapReader._open``
    and ``read_index``); NotDirect unless it has a summary with chunks."""
    buf = _mapped(path)
    size = len(buf)
    if size < 8 or buf[:8] != MCAP_MAGIC:
        raise NotDirect("no MCAP magic")
    op, header, data_start = _record(buf, 8, size)
    if op != OP_HEADER or header.string() != "ros2":
        raise NotDirect("first record is not a ros2 header")
    footer = size - 37
    if footer < data_start or buf[size - 8:] != MCAP_MAGIC or buf[footer:footer + 9] != FOOTER_HEAD:
        raise NotDirect("invalid footer")
    (summary,) = _U64.unpack_from(buf, footer + 9)
    if not summary or not data_start <= summary <= footer:
        raise NotDirect("no summary section")
    index = McapIndex(path, buf, {}, [], [])
    statistics = _summary(index, summary, size)
    if not index.chunks or (statistics and not index.schemas):
        raise NotDirect("no chunk index, or statistics without schemas")   # rosbags scans the data section then
    if len({c.offset for c in index.chunks}) != len(index.chunks):
        raise NotDirect("chunk index lists a chunk twice")
    return index


def _summary(index: McapIndex, at: int, size: int) -> bool:
    """Read the summary records from ``at``; True when it has statistics."""
    readers = {OP_SCHEMA: _schema, OP_CHANNEL: _channel, OP_CHUNK_INDEX: _chunk_index, OP_STATISTICS: _statistics}
    statistics = False
    try:
        for _, op, body, at in mcap_records(index.data, at, size, stop=(OP_FOOTER, OP_SUMMARY_OFFSET)):
            if op in readers:
                readers[op](index, _Body(index.data, body, at))
                statistics |= op == OP_STATISTICS
    except McapRecordCut as cut:
        raise NotDirect(str(cut)) from None
    if at >= size:
        raise NotDirect("summary runs to the end of the file")
    return statistics


def _schema(index: McapIndex, body: _Body) -> None:
    key = body.u16()
    index.schemas[key] = (body.string(), body.string(), body.string())


def _channel(index: McapIndex, body: _Body) -> None:
    key, schema_id = body.u16(), body.u16()
    schema = index.schemas.get(schema_id)
    topic, encoding, metadata = body.string(), body.string(), body.raw()
    if any(c.id == key for c in index.connections):
        return
    try:
        msgdef = get_msgdef(None if schema is None else Schema(schema_id, *schema))
    except KeyError as exc:
        raise NotDirect(f"schema encoding {exc} unknown") from exc
    index.connections.append(Connection(key, topic, "__schemaless__" if schema is None else schema[0], msgdef,
                                        "", 0, ConnectionExtRosbag2(encoding, _channel_qos(metadata, index.qos_texts)), None))


def _channel_qos(metadata: bytes, seen: dict[str, list[Qos]]) -> list[Qos]:
    """``storage_mcap.get_qos``: the channel metadata map's offered_qos_profiles
    (each distinct text parsed once per file: channels of one recorder share it)."""
    body = _Body(metadata, 0, len(metadata))
    while body.at < body.end:
        key, value = body.string(), body.string()
        if key == "offered_qos_profiles":
            if value not in seen:
                seen[value] = qos_profiles(value)
            return list(seen[value])
    return []


def qos_profiles(value: str | list) -> list[Qos]:
    """The QoS profiles of a YAML text or of loaded profiles
    (:func:`lidar_driver.recording.channels.read_qos`), with the text loaded
    by :func:`lidar_driver.recording.rosbag2_yaml.load`; NotDirect where
    rosbags would fail or read the text with another loader."""
    if isinstance(value, str) and value:
        value = _yaml(value)
        if not isinstance(value, list):
            raise NotDirect("offered_qos_profiles is not a list")
    try:
        return read_qos(value)
    except QosUnreadable as exc:
        raise NotDirect(str(exc)) from exc


def _yaml(text: str) -> Any:
    try:
        return load(text)
    except (YamlSubsetError, RecursionError) as exc:   # nesting deeper than the stack: not a rosbag2 text
        raise NotDirect(f"YAML outside the subset read here: {type(exc).__name__}: {exc}") from exc


def _chunk_index(index: McapIndex, body: _Body) -> None:
    start, end, offset, length = (body.u64() for _ in range(4))
    table = body.raw()
    if len(table) % 10:
        raise NotDirect("chunk index's message index table is not a whole number of entries")
    offsets = {cid: at for cid, at in struct.iter_unpack("<HQ", table)}
    index_length = body.u64()
    compression = body.string()
    compressed, uncompressed = body.u64(), body.u64()
    # rosbags' per-channel counts, from the gaps between message index records
    ordered = sorted((v, k) for k, v in offsets.items())
    bounds = [*[x[0] for x in ordered], offset + length + index_length]
    counts = {x[1]: count // 16 for x, y, z in zip(ordered, bounds[1:], bounds) if (count := y - z - 15)}
    index.chunks.append(Chunk(start, end, offset, length, compression, compressed, uncompressed, counts))


def _statistics(index: McapIndex, body: _Body) -> None:
    body.take(42)
    for _ in range(body.u32() // 10):
        body.take(10)


def _decompressed(index: McapIndex, chunk: Chunk) -> Any:
    """The chunk's records (``storage_mcap.msgsrc``: the CRC from the chunk
    record, the data after its compression name, sizes from the index)."""
    buf, at = index.data, chunk.offset + 9
    if at + 28 > len(buf) or at + 40 + len(chunk.compression) + chunk.compressed_size > len(buf):
        raise NotDirect(f"chunk at {chunk.offset} runs past the end of the file")
    (crc,) = _U32.unpack_from(buf, at + 24)
    data_at = at + 40 + len(chunk.compression)
    data = memoryview(buf)[data_at:data_at + chunk.compressed_size]
    try:
        return decompress(data if chunk.compression == "" else bytes(data), chunk.compression,
                          chunk.uncompressed_size, crc)
    except Exception as exc:  # unknown compression, bad size or CRC: rosbags' error
        raise NotDirect(f"chunk at {chunk.offset}: {type(exc).__name__}: {exc}") from exc


def _chunk_messages(raw: Any, chunk: Chunk, wanted: set[int], out: list[list[int]]) -> None:
    """Append (log time, start, end, channel id) of the chunk's wanted messages
    inside its indexed time range, in record order.

    Not :func:`lidar_driver.recording.framing.mcap_records`: this loop reads a
    chunk as rosbags' ``McapReader`` does, which the direct path must match -
    a record other than a message is seeked past even when its length runs
    beyond the chunk (that ends the chunk, no error) - and it is read_scans'
    per-message loop, one ``struct`` unpack of opcode, length, channel,
    sequence and log time per message."""
    size, pos = len(raw), 0
    unpack, u64 = _MESSAGE_HEAD.unpack_from, _U64.unpack_from
    times, starts, ends, channels = out[:4]
    while pos < size:
        if pos + 9 > size:
            raise NotDirect(f"record header cut at {pos} of the chunk at {chunk.offset}")
        if raw[pos] != OP_MESSAGE:
            pos += 9 + u64(raw, pos + 1)[0]   # rosbags seeks past it: beyond the chunk ends the chunk
            if pos > _MAX_SEEK:
                raise NotDirect(f"record in the chunk at {chunk.offset} skips past what a seek can reach")
            continue
        if pos + 31 > size:
            raise NotDirect(f"message record cut at {pos} of the chunk at {chunk.offset}")
        _, length, cid, _, t = unpack(raw, pos)
        end = pos + 9 + length
        if length < 22 or end > size:
            raise NotDirect(f"message record of {length} bytes at {pos} of the chunk at {chunk.offset}")
        if chunk.start_time <= t <= chunk.end_time and cid in wanted:
            times.append(t)
            starts.append(pos + 31)
            ends.append(end)
            channels.append(cid)
        pos = end


def place_messages(index: McapIndex, channel_map: dict[int, int]) -> Placed:
    """The messages of the channels in ``channel_map`` (storage channel id ->
    connection number) in rosbags' order (module docstring)."""
    buffers: list[Any] = []
    columns: list[list[int]] = [[], [], [], [], [], []]    # time, start, end, channel, buffer, chunk offset
    held = 0
    for chunk in index.chunks:
        if not any(chunk.channel_count.get(cid, 0) for cid in channel_map):
            continue
        raw = _decompressed(index, chunk)
        if chunk.compression:
            held += len(raw)
            if held > MAX_HELD_BYTES:
                raise NotDirect("more decompressed chunk data than is held at once")
        before = len(columns[0])
        _chunk_messages(raw, chunk, set(channel_map), columns)
        added = len(columns[0]) - before
        columns[4] += [len(buffers)] * added
        columns[5] += [chunk.offset] * added
        buffers.append(raw)
    t, start, end, cid, buf, offset = (np.array(c, dtype=np.uint64) for c in columns)
    order = np.argsort(offset, kind="stable")
    order = order[np.argsort(t[order], kind="stable")]
    connection = np.array([channel_map[c] for c in cid.tolist()], dtype=np.int64).reshape(-1)
    return Placed(buffers, buf[order].astype(np.int64), start[order].astype(np.int64),
                  end[order].astype(np.int64), t[order], connection[order])


# ------------------------------------------------------------------ a recording

@dataclass
class DirectRecording:
    """A recording opened the way AnyReader opens it: ``connections`` as its
    ``connections`` (the metadata's for a directory, with the storages'
    definitions), ``storages`` the mcap files in reading order."""

    connections: list[Connection]
    storages: list[McapIndex]
    directory: bool

    def placed(self, wanted: Iterable[Connection]) -> Iterable[Placed]:
        """Per storage file, the messages of the ``wanted`` connections in
        rosbags' order (``DirectoryReader.messages`` / ``McapReader.messages``);
        ``Placed.connection`` indexes ``self.connections``."""
        wanted = list(wanted)
        number = {id(c): k for k, c in enumerate(self.connections)}
        for storage in self.storages:
            if not self.directory:   # McapReader.messages: the wanted connections are the file's own
                channel_map = {c.id: number[id(c)] for c in wanted}
            else:
                channel_map = {}
                for x in storage.connections:
                    y = next((y for y in wanted if _matches(x, y)), None)
                    if y is not None:
                        channel_map[x.id] = number[id(y)]
            if channel_map:
                yield place_messages(storage, channel_map)


def _matches(x: Connection, y: Connection) -> bool:
    """A storage connection ``x`` read as metadata connection ``y`` (rosbags' DirectoryReader)."""
    return (y.topic == x.topic and y.msgtype == x.msgtype and y.ext == x.ext
            and (not x.digest or not y.digest or y.digest == x.digest))


def open_direct(path: Path) -> DirectRecording:
    """A plain ``.mcap`` file or a rosbag2 directory with mcap storage, opened
    as rosbags would open it; NotDirect for anything else."""
    if path.is_dir():
        recording = _directory(path)
    elif path.suffix == ".mcap":
        index = read_index(path)
        recording = DirectRecording(index.connections, [index], directory=False)
    else:
        raise NotDirect("neither a rosbag2 directory nor a .mcap file")
    check_definitions(recording.connections)
    return recording


def _directory(path: Path) -> DirectRecording:
    """``rosbag2.reader.DirectoryReader.open`` for mcap storage without compression."""
    yamlpath = path / "metadata.yaml"
    try:
        text = yamlpath.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise NotDirect(f"metadata.yaml unreadable: {exc}") from exc
    try:
        meta = _yaml(text)["rosbag2_bagfile_information"]
        if meta["version"] > 9:
            raise NotDirect("rosbag2 version above 9")
        paths = [path / PurePath(x).name for x in meta["relative_file_paths"]]
        if not all(p.exists() for p in paths) or meta["storage_identifier"] != "mcap":
            raise NotDirect("storage files missing, or not mcap storage")
        mode = meta.get("compression_mode", "").lower()
        if mode and mode != "none":
            raise NotDirect("compressed rosbag2")
        connections = [_metadata_connection(k, x) for k, x in enumerate(meta["topics_with_message_count"])]
        if any(c.ext.serialization_format != "cdr" for c in connections):
            raise NotDirect("serialization other than cdr")
        meta["duration"]["nanoseconds"], meta["starting_time"]["nanoseconds_since_epoch"], meta["message_count"]
        meta.get("files", [])[:]
    except NotDirect:
        raise
    except Exception as exc:  # a key missing or of the wrong type: rosbags refuses the metadata
        raise NotDirect(f"metadata.yaml: {type(exc).__name__}: {exc}") from exc
    storages = [read_index(p) for p in paths]
    for k, conn in enumerate(connections):
        msgdef = next((y.msgdef for x in storages for y in x.connections
                       if y.msgtype == conn.msgtype and y.msgdef.format != MessageDefinitionFormat.NONE), None)
        if msgdef is not None:
            connections[k] = conn._replace(msgdef=msgdef)
    return DirectRecording(connections, storages, directory=True)


def _metadata_connection(k: int, x: dict) -> Connection:
    meta = x["topic_metadata"]
    return Connection(k + 1, meta["name"], meta["type"], MessageDefinition(MessageDefinitionFormat.NONE, ""),
                      meta.get("type_description_hash", ""), x["message_count"],
                      ConnectionExtRosbag2(meta["serialization_format"],
                                           qos_profiles(meta.get("offered_qos_profiles", []))), None)


# ------------------------------------------------------------------ definitions

def jazzy_definition(msgtype: str) -> str | None:
    """The definition text rosbags writes for ``msgtype`` from the ROS 2 Jazzy
    store (``generate_msgdef(..., ros_version=2)``), None for a type it lacks."""
    store = jazzy()
    if msgtype not in store.fielddefs:
        return None
    return store.generate_msgdef(msgtype, ros_version=2)[0]


def check_definitions(connections: list[Connection]) -> None:
    """``AnyReader._open``'s type checks: every definition parses and every
    digest matches its type's hash.  A definition that is the Jazzy store's
    own text for its type parses into the Jazzy definitions, whose hashes the
    store gives without parsing; any other definition is parsed as rosbags
    parses it."""
    defined = [c for c in connections if c.msgdef.format != MessageDefinitionFormat.NONE]
    own = {t: jazzy_definition(t) for t in {c.msgtype for c in defined}}
    if all(c.msgdef.format == MessageDefinitionFormat.MSG and c.msgdef.data == own[c.msgtype] for c in defined):
        store = jazzy()
    else:
        store = typestore_of(connections)
    hashes: dict[str, str] = {}
    for c in defined:
        if not c.digest:
            continue
        try:
            if c.msgtype not in hashes:
                hashes[c.msgtype] = store.hash_rihs01(c.msgtype)
        except Exception as exc:  # a definition naming another type: AnyReader fails on it too
            raise NotDirect(f"{c.msgtype}: no hash ({type(exc).__name__}: {exc})") from exc
        if hashes[c.msgtype] != c.digest:
            raise NotDirect(f"{c.msgtype}: definition hash differs from the recorded one")


def typestore_of(connections: list[Connection]) -> Typestore:
    """The typestore AnyReader builds for these connections (every definition
    parsed and registered; the Jazzy store's types when none has one)."""
    defined = [c for c in connections if c.msgdef.format != MessageDefinitionFormat.NONE]
    types: dict = {}
    try:
        for c in defined:
            types.update(_parsed(c))
        if not defined:
            types.update(jazzy().fielddefs)
        store = get_typestore(Stores.EMPTY)
        store.register(types)
    except Exception as exc:  # rosbags' TypesysError and friends: AnyReader refuses the recording
        raise NotDirect(f"message definitions: {type(exc).__name__}: {exc}") from exc
    return store


def _parsed(c: Connection) -> dict:
    if c.msgdef.format == MessageDefinitionFormat.MSG:
        return get_types_from_msg(c.msgdef.data, c.msgtype)
    sep = "=" * 80 + "\n"
    if not c.msgdef.data.startswith(f"{sep}IDL: "):
        return get_types_from_idl(c.msgdef.data)
    types: dict = {}
    for part in c.msgdef.data.split(sep)[1:]:
        hdr, idl = part.split("\n", 1)
        if not hdr.startswith("IDL: "):
            raise NotDirect("IDL section without its 'IDL: ' header")
        types.update(get_types_from_idl(idl))
    return types


__all__ = ["MAX_HELD_BYTES", "Chunk", "DirectRecording", "McapIndex", "NotDirect", "Placed", "check_definitions", "jazzy_definition",
           "open_direct", "place_messages", "qos_profiles", "read_index", "typestore_of"]
