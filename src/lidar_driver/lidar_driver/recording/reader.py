"""Recordings: read rosbag2 (sqlite3 or mcap storage), plain .mcap files and
ROS 1 bags; write rosbag2 with mcap storage.

Pure module (rosbags, no rclpy).  Reading goes through ``rosbags`` when the
recording's index is intact (time order, fast).  When the index is missing or
broken - a truncated file, corrupted bytes - a linear *salvage* scan of the
storage file yields every record that can still be read, in file order, and
then raises :class:`RecordingDamaged` naming the file, byte offset (or row),
message index and the last good log time.  Nothing readable is dropped
silently: the damage is always reported, after the good messages.  A single
LaserScan whose payload does not decode is not storage damage: ``read_scans``
skips it, names it (:class:`SkippedMessage`) and reads on.

Raw payloads keep their on-disk serialization (``Channel.encoding``: ``cdr``
for ROS 2, ``ros1`` for ROS 1 bags); :meth:`Recording.cdr` gives ROS 2 CDR
bytes for either, converting ROS 1 messages through the Jazzy typestore.
"""
from __future__ import annotations

import bz2
import logging
import mmap
import sqlite3
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Connection, Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from lidar_driver.recording.cdr import ScanBytesError, scan_from_cdr, scan_from_ros1
from lidar_driver.recording.cdr_batch import scans_from_cdr, scans_from_rows
from lidar_driver.recording.direct import DirectRecording, NotDirect, open_direct, typestore_of
from lidar_driver.scan import Scan, seconds_to_stamp
from lidar_driver.scan_msg import scan_from_msg

LASER_SCAN = "sensor_msgs/msg/LaserScan"
MCAP_MAGIC = b"\x89MCAP0\r\n"
ROS1_MAGIC = b"#ROSBAG V2.0\n"


class RecordingError(Exception):
    """The recording cannot be opened at all (missing, unknown format)."""


class RecordingDamaged(RecordingError):
    """The recording is damaged; every message before the damage was yielded.

    Attributes say where it broke: ``file``, ``offset`` (byte offset in that
    file, or ``None``), ``row`` (sqlite row, or ``None``), ``message_index``
    (number of messages read before the damage), ``last_time_ns`` (log time of
    the last good message, or ``None``) and ``reason``.
    """

    def __init__(self, file: Path, reason: str, message_index: int,
                 last_time_ns: int | None, offset: int | None = None,
                 row: int | None = None) -> None:
        self.file, self.reason, self.message_index = Path(file), reason, message_index
        self.last_time_ns, self.offset, self.row = last_time_ns, offset, row
        where = f"byte offset {offset}" if offset is not None else (
            f"row {row}" if row is not None else "an unknown position")
        when = "before the first message" if last_time_ns is None else (
            f"after log time {last_time_ns * 1e-9:.9f} s")
        super().__init__(f"recording {self.file} is damaged at {where} ({reason}); "
                         f"{message_index} messages were read, {when}")


@dataclass(frozen=True)
class Channel:
    """A recorded topic as written: type, serialization and QoS hints."""

    topic: str
    msgtype: str
    encoding: str = "cdr"
    latched: bool = False
    reliable: bool | None = None
    msgdef: str = ""
    msgdef_format: str = "msg"


@dataclass(frozen=True, slots=True)
class RawMessage:
    """One recorded message: payload bytes exactly as stored."""

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes
    channel: Channel


def _jazzy() -> Typestore:
    return get_typestore(Stores.ROS2_JAZZY)


def _channel_from_connection(conn: Connection) -> Channel:
    ext = conn.ext
    fmt = "idl" if conn.msgdef.format.name == "IDL" else "msg"
    if hasattr(ext, "latching"):
        return Channel(conn.topic, conn.msgtype, "ros1", bool(ext.latching), None,
                       conn.msgdef.data, fmt)
    qos = list(getattr(ext, "offered_qos_profiles", []) or [])
    latched = any(q.durability == QosDurability.TRANSIENT_LOCAL for q in qos)
    reliable = None if not qos else all(q.reliability == QosReliability.RELIABLE for q in qos)
    return Channel(conn.topic, conn.msgtype, ext.serialization_format, latched, reliable,
                   conn.msgdef.data, fmt)


def _storage_files(path: Path) -> tuple[str, list[Path]]:
    """(kind, files) with kind in rosbag2 | mcap | sqlite3 | ros1."""
    if not path.exists():
        raise RecordingError(f"recording {path} does not exist")
    if path.is_dir():
        files = sorted(path.glob("*.mcap")) or sorted(path.glob("*.db3"))
        if not files:
            raise RecordingError(f"{path} is a directory without .mcap or .db3 storage files")
        return "rosbag2", files
    with path.open("rb") as f:
        head = f.read(16)
    if head.startswith(MCAP_MAGIC) or path.suffix == ".mcap":
        return "mcap", [path]
    if head.startswith(ROS1_MAGIC) or path.suffix == ".bag":
        return "ros1", [path]
    if head.startswith(b"SQLite format 3") or path.suffix == ".db3":
        return "sqlite3", [path]
    raise RecordingError(f"{path}: not a rosbag2 directory, .mcap, .db3 or ROS 1 .bag file")


class Recording:
    """A recording on disk.  ``messages()`` iterates raw messages."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.kind, self.files = _storage_files(self.path)
        self.typestore: Typestore = _jazzy()
        self.channels: dict[str, Channel] = {}
        self._target = _jazzy()

    def topics(self) -> dict[str, Channel]:
        """Every recorded topic's channel, from the index (a damaged file is
        scanned instead; its damage is reported by ``messages``)."""
        try:
            if self._length_problem():
                raise RecordingError("implausible length field")
            with AnyReader([self.path], default_typestore=_jazzy()) as reader:
                for conn in reader.connections:
                    self.channels.setdefault(conn.topic, _channel_from_connection(conn))
                return dict(self.channels)
        except Exception:  # unreadable index: collect channels while scanning the bytes
            try:
                for _ in self._salvage(None):
                    pass
            except RecordingDamaged:
                pass
        return dict(self.channels)

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[RawMessage]:
        """Raw messages of ``topics`` (all when None), in log-time order when
        the index is intact, else in file order; raises RecordingDamaged after
        the last readable message of a damaged recording."""
        wanted = None if topics is None else set(topics)
        if any(f.suffix == ".db3" and _sqlite_size_problem(f) for f in self.files):
            yield from self._salvage(wanted)  # sqlite would read the cut page as zeros
            return
        if problem := self._length_problem():
            yield from self._salvage(wanted, problem)  # rosbags would reserve what the field claims
            return
        try:
            reader = AnyReader([self.path], default_typestore=_jazzy())
            reader.open()
        except Exception:  # index unreadable: every storage error type, scan the bytes instead
            yield from self._salvage(wanted)
            return
        count = 0
        try:
            for msg in self._indexed(reader, wanted):
                count += 1
                yield msg
        except RecordingDamaged as exc:
            if count:
                raise   # a linear scan would repeat what the index already gave
            # rosbags merges every chunk before its first message: one bad chunk loses them all
            yield from self._salvage(wanted, (exc.file, exc.offset, exc.reason))

    def _indexed(self, reader: AnyReader, wanted: set[str] | None) -> Iterator[RawMessage]:
        count, last = 0, None
        try:
            self.typestore = reader.typestore
            conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
            chans = {id(c): _channel_from_connection(c) for c in conns}
            for c in conns:
                self.channels.setdefault(c.topic, chans[id(c)])
            if not conns:
                return
            for conn, t, raw in reader.messages(connections=conns):
                ch = chans[id(conn)]
                yield RawMessage(ch.topic, ch.msgtype, t, bytes(raw), ch)
                count, last = count + 1, t
        except RecordingError:
            raise
        except Exception as exc:  # rosbags/sqlite/struct/decompression errors all mean damage
            raise RecordingDamaged(self.files[-1] if len(self.files) == 1 else self.path,
                                   f"{type(exc).__name__}: {exc}", count, last) from exc
        finally:
            try:
                reader.close()
            except Exception:  # closing a damaged reader must not hide the damage report
                pass

    def _length_problem(self) -> tuple[Path, int, str] | None:
        """(file, offset, reason) of the first length or offset field that does not fit
        its file, in any storage file rosbags would open; None when all fit."""
        check = {".mcap": _mcap_length_problem, ".bag": _ros1_length_problem}
        for file in self.files:
            kind_check = _ros1_length_problem if self.kind == "ros1" else check.get(file.suffix)
            if kind_check is not None and (found := kind_check(file)):
                return (file, *found)
        return None

    def _salvage(self, wanted: set[str] | None,
                 problem: tuple[Path, int, str] | None = None) -> Iterator[RawMessage]:
        """Every readable message by a linear scan; ``problem`` (file, offset, reason):
        why the index was not used, reported as damage after the scan if the scan
        itself finds none."""
        yield from self._scan_files(wanted)
        if problem is not None:
            file, offset, reason = problem
            raise RecordingDamaged(file, f"{reason}; index not used, every message read by a linear scan",
                                   self._counter[0], self._counter[1], offset)

    def _scan_files(self, wanted: set[str] | None) -> Iterator[RawMessage]:
        scanner = {"mcap": _McapScan, "sqlite3": _SqliteScan, "ros1": _Ros1Scan}
        counter = self._counter = [0, None]
        for file in self.files:
            kind = self.kind if self.kind != "rosbag2" else (
                "mcap" if file.suffix == ".mcap" else "sqlite3")
            scan = scanner[kind](file, counter)
            try:
                for msg in scan.run():
                    self.channels.setdefault(msg.topic, msg.channel)
                    if wanted is None or msg.topic in wanted:
                        yield msg
            except RecordingError:
                raise
            except Exception as exc:  # backstop: a scanner path without its own check is still damage
                raise RecordingDamaged(file, f"{type(exc).__name__}: {exc}", counter[0], counter[1],
                                       scan.at) from exc
            self.typestore = scan.typestore

    def deserialize(self, msg: RawMessage) -> Any:
        """rosbags message object of a raw message (either serialization)."""
        if msg.channel.encoding == "ros1":
            return self.typestore.deserialize_ros1(msg.data, msg.msgtype)
        return self.typestore.deserialize_cdr(msg.data, msg.msgtype)

    def cdr(self, msg: RawMessage) -> bytes:
        """ROS 2 CDR bytes of a raw message: the stored bytes for rosbag2/mcap,
        converted to the Jazzy definition of the type for ROS 1 bags."""
        if msg.channel.encoding != "ros1":
            return msg.data
        return bytes(self._target.ros1_to_cdr(msg.data, msg.msgtype))


def read_messages(path: str | Path, topics: Iterable[str] | None = None) -> Iterator[RawMessage]:
    """Raw messages of a recording (see :meth:`Recording.messages`)."""
    return Recording(path).messages(topics)


_SCAN_BYTES = {"cdr": scan_from_cdr, "ros1": scan_from_ros1}


def _decode_scan(rec: Recording, msg: RawMessage) -> Scan:
    """The LaserScan's bytes parsed directly (lidar_driver.recording.cdr); the
    generic deserialiser when they do not parse that way (another encoding or
    an unexpected definition), so nothing is lost and real damage still raises."""
    fast = _SCAN_BYTES.get(msg.channel.encoding)
    if fast is not None:
        try:
            return fast(msg.data)
        except ScanBytesError:
            pass
    return scan_from_msg(rec.deserialize(msg))


@dataclass(frozen=True)
class SkippedMessage:
    """A message of a readable recording whose payload does not decode (a
    flipped byte in a length field, a buggy writer): skipped, not the end of
    the recording.  ``index`` counts that topic's messages from 0."""

    topic: str
    index: int
    log_time_ns: int
    reason: str

    def __str__(self) -> str:
        return (f"{self.topic} message {self.index} (log time {self.log_time_ns * 1e-9:.9f} s) "
                f"does not decode, skipped: {self.reason}")


_log = logging.getLogger(__name__)


def decode_or_skip(rec: Recording, msg: RawMessage, index: int) -> Scan | SkippedMessage:
    """The LaserScan ``msg`` (the ``index``-th of its topic) as a Scan, or why
    it does not decode."""
    try:
        return _decode_scan(rec, msg)
    except Exception as exc:  # any decode failure is corruption of this one message
        return SkippedMessage(msg.topic, index, msg.log_time_ns, f"{type(exc).__name__}: {exc}")


DECODE_BLOCK = 256
"""LaserScans decoded together by read_scans (lidar_driver.recording.cdr_batch)."""


def read_scans(path: str | Path, topics: Iterable[str] | None = None,
               skipped: list[SkippedMessage] | None = None, *, direct: bool = True) -> Iterator[tuple[str, Scan]]:
    """(topic, Scan) for every sensor_msgs/LaserScan in the recording (ROS 1
    bags too).  A message that does not decode is skipped: logged (warning,
    naming topic, index and log time), appended to ``skipped`` when a list is
    given, and reading goes on.  Only storage damage ends the stream
    (:class:`RecordingDamaged`, after every message before it).

    An intact mcap recording is read straight from its chunks
    (:mod:`lidar_driver.recording.direct`), giving what ``Recording.messages``
    gives; ``direct=False`` always reads through ``Recording.messages``
    (rosbags), the reference the direct path is tested and benchmarked against."""
    rec = Recording(path)
    topics = None if topics is None else list(topics)   # read twice when the direct path steps aside
    direct = _direct_scans(rec, topics) if direct else None
    if direct is not None:
        yield from _read_direct(rec, *direct, skipped)
        return
    per_topic: dict[str, int] = {}
    block: list[tuple[RawMessage, int]] = []
    try:
        for msg in rec.messages(topics):
            if msg.msgtype != LASER_SCAN:
                continue
            index = per_topic[msg.topic] = per_topic.get(msg.topic, -1) + 1
            block.append((msg, index))
            if len(block) >= DECODE_BLOCK:
                full, block = block, []
                yield from _decode_block(rec, full, skipped)
    except Exception:   # storage damage: every scan before it first
        yield from _decode_block(rec, block, skipped)
        raise
    yield from _decode_block(rec, block, skipped)


@dataclass(frozen=True)
class _Run:
    """LaserScans read directly that lie in one buffer, of one length and
    encoding, at a constant stride."""

    rows: np.ndarray
    """(S, L) payload bytes, a strided view into the storage file's (or decompressed chunk's) bytes"""
    topics: list[str]
    indices: list[int]
    """each scan's index among its topic's LaserScans"""
    log_times: list[int]
    channels: list[Channel]


def _direct_scans(rec: Recording, topics: Iterable[str] | None) -> tuple[DirectRecording, list[_Run]] | None:
    """Every LaserScan of an intact mcap recording in the order ``rec.messages``
    gives them, read by :mod:`lidar_driver.recording.direct` (every chunk checked
    before the first is given); None when the recording must go through
    ``rec.messages`` (another storage, a length field that does not fit, any
    check failed)."""
    if rec.kind not in ("rosbag2", "mcap") or any(f.suffix != ".mcap" for f in rec.files):
        return None
    if rec._length_problem():
        return None
    wanted_topics = None if topics is None else set(topics)
    try:
        recording = open_direct(rec.path)
        wanted = [c for c in recording.connections if wanted_topics is None or c.topic in wanted_topics]
        placed = list(recording.placed(wanted))
    except NotDirect:
        return None
    channels = [_channel_from_connection(c) for c in recording.connections]
    names = sorted({ch.topic for ch in channels})
    topic_of = np.array([names.index(ch.topic) for ch in channels] + [0], dtype=np.int64)
    laser = np.array([ch.msgtype == LASER_SCAN for ch in channels] + [False])
    cdr = np.array([ch.encoding == "cdr" for ch in channels] + [False])
    counted = np.zeros(len(names), dtype=np.int64)
    runs: list[_Run] = []
    for part in placed:
        keep = np.flatnonzero(laser[part.connection])
        if not len(keep):
            continue
        conn, buf, start = part.connection[keep], part.buffer[keep], part.start[keep]
        size, topic = part.end[keep] - start, topic_of[conn]
        index = np.empty(len(keep), dtype=np.int64)
        for k in sorted(set(topic.tolist())):       # numbered in reading order, on from the files before
            at = np.flatnonzero(topic == k)
            index[at] = counted[k] + np.arange(len(at))
            counted[k] += len(at)
        changes = (buf[1:] != buf[:-1]) | (size[1:] != size[:-1]) | (cdr[conn][1:] != cdr[conn][:-1])
        bounds = [0, *(np.flatnonzero(changes) + 1).tolist(), len(keep)]
        times, indices, conns = part.log_time[keep].tolist(), index.tolist(), conn.tolist()
        starts, names_of = start.tolist(), topic.tolist()
        for first, last in zip(bounds[:-1], bounds[1:]):
            for a, b in _evenly_spaced(starts, first, last):
                step = starts[a + 1] - starts[a] if b - a > 1 else 1
                rows = np.ndarray((b - a, int(size[a])), np.uint8, part.buffers[int(buf[a])], starts[a], (step, 1))
                runs.append(_Run(rows, [names[k] for k in names_of[a:b]], indices[a:b], times[a:b],
                                 [channels[k] for k in conns[a:b]]))
    return recording, runs


def _evenly_spaced(starts: list[int], first: int, last: int) -> Iterator[tuple[int, int]]:
    """Consecutive ranges [a, b) of ``starts[first:last]`` each in steps of one
    positive stride (a record other than a message between two breaks the step)."""
    a = first
    while a < last:
        b = a + 1
        step = starts[b] - starts[a] if b < last else 0
        if step > 0:
            while b + 1 < last and starts[b + 1] - starts[b] == step:
                b += 1
            b += 1
        yield a, b
        a = b


def _read_direct(rec: Recording, recording: DirectRecording, runs: list[_Run],
                 skipped: list[SkippedMessage] | None) -> Iterator[tuple[str, Scan]]:
    """(topic, Scan) of directly read LaserScans, decoded as ``_decode_block``
    decodes them: CDR rows batched (:func:`scans_from_rows`), every row the
    batch leaves through ``decode_or_skip`` with the typestore rosbags would
    have built."""
    typestore_built = False
    for run in runs:
        batched = scans_from_rows(run.rows) if run.channels[0].encoding == "cdr" else [None] * len(run.topics)
        if all(s is not None for s in batched):
            yield from zip(run.topics, batched)
            continue
        for k, got in enumerate(batched):
            if got is None:
                if not typestore_built:   # only for a payload the batch leaves, as AnyReader builds it
                    rec.typestore, typestore_built = _typestore_or_jazzy(recording), True
                msg = RawMessage(run.topics[k], LASER_SCAN, run.log_times[k], run.rows[k].tobytes(), run.channels[k])
                got = decode_or_skip(rec, msg, run.indices[k])
            if isinstance(got, SkippedMessage):
                _log.warning("recording %s: %s", rec.path, got)
                if skipped is not None:
                    skipped.append(got)
                continue
            yield run.topics[k], got


def _typestore_or_jazzy(recording: DirectRecording) -> Typestore:
    try:
        return typestore_of(recording.connections)
    except NotDirect:   # checked when opened; not expected
        return _jazzy()


def _decode_block(rec: Recording, block: list[tuple[RawMessage, int]],
                  skipped: list[SkippedMessage] | None) -> Iterator[tuple[str, Scan]]:
    """(topic, Scan) of a block of LaserScan messages in order: the CDR ones
    laid out alike decoded at once, every other one by :func:`decode_or_skip`."""
    cdr = [k for k, (msg, _) in enumerate(block) if msg.channel.encoding == "cdr"]
    fast: list[Scan | None] = [None] * len(block)
    for k, scan in zip(cdr, scans_from_cdr([block[k][0].data for k in cdr])):
        fast[k] = scan
    for (msg, index), got in zip(block, fast):
        if got is None:
            got = decode_or_skip(rec, msg, index)
        if isinstance(got, SkippedMessage):
            _log.warning("recording %s: %s", rec.path, got)
            if skipped is not None:
                skipped.append(got)
            continue
        yield msg.topic, got


# --------------------------------------------------------------------------- salvage scanners

class _Scan:
    """Linear scan of one storage file; subclasses implement ``records``."""

    def __init__(self, file: Path, counter: list) -> None:
        self.file, self.counter = file, counter
        self.at: int | None = None
        """byte offset of the record (or page) being scanned"""
        self.typestore = _jazzy()
        self._types: dict[str, Any] = {}

    def _register(self, msgtype: str, msgdef: str, fmt: str) -> None:
        if not msgdef or msgtype in self._types:
            return
        try:
            typs = get_types_from_idl(msgdef) if fmt == "idl" else get_types_from_msg(msgdef, msgtype)
        except Exception:  # unparsable definition: fall back to the Jazzy store's own
            return
        self._types.update(typs)
        store = get_typestore(Stores.EMPTY)
        store.register(self._types)
        self.typestore = store

    def _emit(self, msg: RawMessage) -> RawMessage:
        self.counter[0] += 1
        self.counter[1] = msg.log_time_ns
        return msg

    def _damage(self, reason: str, offset: int | None = None, row: int | None = None) -> RecordingDamaged:
        return RecordingDamaged(self.file, reason, self.counter[0], self.counter[1], offset, row)


def _u32(buf: bytes, at: int) -> int:
    return struct.unpack_from("<I", buf, at)[0]


class _McapScan(_Scan):
    """MCAP records one by one (spec: op u8, length u64, body); chunks are
    opened in place, and an uncompressed chunk cut short still gives up the
    messages it holds."""

    def run(self) -> Iterator[RawMessage]:
        data = self.file.read_bytes()
        if not data.startswith(MCAP_MAGIC):
            raise self._damage("no MCAP magic", 0)
        self.schemas: dict[int, tuple[str, str, str]] = {}
        self.chans: dict[int, Channel] = {}
        yield from self._records(data, 8, len(data), 0, top=True)

    def _records(self, buf: bytes, pos: int, end: int, base: int, top: bool) -> Iterator[RawMessage]:
        while pos < end:
            if end - pos < 9:
                raise self._damage("truncated record header", base + pos)
            if top:
                self.at = base + pos
            op = buf[pos]
            (length,) = struct.unpack_from("<Q", buf, pos + 1)
            body_at = pos + 9
            if op == 0x02 and top:  # footer: the data section is over
                return
            if body_at + length > end:
                if op == 0x06 and top:
                    try:
                        yield from self._chunk(buf, body_at, end, base, cut=True)
                    except (struct.error, UnicodeDecodeError):
                        pass  # the chunk's own header is cut: nothing more to salvage
                raise self._damage(f"record 0x{op:02x} of {length} bytes runs past the end", base + pos)
            try:
                if op == 0x06 and top:
                    yield from self._chunk(buf, body_at, body_at + length, base, cut=False)
                elif op in (0x03, 0x04, 0x05):
                    msg = self._record(op, buf[body_at:body_at + length])
                    if msg is not None:
                        yield self._emit(msg)
            except RecordingDamaged:
                raise
            except Exception as exc:  # malformed fields inside a record
                raise self._damage(f"malformed record 0x{op:02x}: {exc}", base + pos) from exc
            pos = body_at + length

    def _chunk(self, buf: bytes, at: int, end: int, base: int, cut: bool) -> Iterator[RawMessage]:
        _, _, size, _crc = struct.unpack_from("<QQQI", buf, at)
        clen = _u32(buf, at + 28)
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
        if op == 0x03:
            sid = struct.unpack_from("<H", body)[0]
            name, p = _mcap_str(body, 2)
            enc, p = _mcap_str(body, p)
            dlen = _u32(body, p)
            text = body[p + 4:p + 4 + dlen].decode()
            self.schemas[sid] = (name, enc, text)
            self._register(name, text, "idl" if enc == "ros2idl" else "msg")
            return None
        if op == 0x04:
            cid, sid = struct.unpack_from("<HH", body)
            topic, p = _mcap_str(body, 4)
            enc, p = _mcap_str(body, p)
            meta = _mcap_map(body, p)
            name, _, text = self.schemas.get(sid, ("", "", ""))
            latched, reliable = _qos_hints(meta.get("offered_qos_profiles", ""))
            self.chans[cid] = Channel(topic, name, enc, latched, reliable, text)
            return None
        cid, _seq, log_time = struct.unpack_from("<HIQ", body)
        ch = self.chans.get(cid)
        if ch is None:
            raise ValueError(f"message on unknown channel {cid}")
        return RawMessage(ch.topic, ch.msgtype, log_time, bytes(body[22:]), ch)


def _mcap_str(buf: bytes, at: int) -> tuple[str, int]:
    n = _u32(buf, at)
    if at + 4 + n > len(buf):
        raise ValueError("string runs past its record")
    return buf[at + 4:at + 4 + n].decode(), at + 4 + n


def _mcap_map(buf: bytes, at: int) -> dict[str, str]:
    n, p, out = _u32(buf, at), at + 4, {}
    while p < at + 4 + n:
        k, p = _mcap_str(buf, p)
        v, p = _mcap_str(buf, p)
        out[k] = v
    return out


def _qos_hints(text: str) -> tuple[bool, bool | None]:
    """(latched, reliable) from rosbag2's offered_qos_profiles YAML text."""
    if not text:
        return False, None
    low = text.lower()
    latched = "transient_local" in low or "durability: 1" in low
    reliable = None
    if "reliability" in low:
        reliable = "best_effort" not in low and "reliability: 2" not in low
    return latched, reliable


class _SqliteScan(_Scan):
    """rosbag2 sqlite3 rows in insertion (rowid) order until sqlite refuses;
    when sqlite refuses the file outright (a truncated database is "malformed"
    before the first row), the B-tree leaf pages are parsed directly."""

    def run(self) -> Iterator[RawMessage]:
        if reason := _sqlite_size_problem(self.file):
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
            chans[tid] = Channel(name, typ, enc, *_qos_hints(qos or ""), text, fmt)
        return chans

    def _raw_pages(self, why: str) -> Iterator[RawMessage]:
        data = self.file.read_bytes()
        if len(data) < 100 or not data.startswith(b"SQLite format 3\0"):
            raise self._damage(f"{why}; no SQLite header", 0)
        page, usable = _page_geometry(data)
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


def _page_geometry(head: bytes) -> tuple[int | None, int]:
    """(page size, usable bytes per page) from the SQLite header; page None when the
    header's values are not ones SQLite writes (a power of two 512..65536, usable >= 480)."""
    page = int.from_bytes(head[16:18], "big")
    page = 65536 if page == 1 else page
    usable = page - head[20]
    if page < 512 or page & (page - 1) or usable < 480:
        return None, 0
    return page, usable


# --------------------------------------------------------------------------- length pre-checks
# rosbags' indexed readers call read(n) with n taken from the file; CPython reserves n bytes
# before the read comes back short.  These walks check every length and offset rosbags
# would follow against the file size first (mmap slices: nothing is copied).

MAX_COMPRESSION_RATIO = 1024
"""uncompressed/compressed size above which a chunk's claimed size is implausible
(lz4 tops out at 255, zstd/bz2 reach ~1000 only on constant data)"""


def _mapped(file: Path) -> mmap.mmap | None:
    try:
        with file.open("rb") as f:
            return mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
    except (OSError, ValueError):  # empty or unreadable: rosbags reports it, the scanner salvages
        return None


def _mcap_length_problem(file: Path) -> tuple[int, str] | None:
    """(offset, reason) of the first MCAP record, footer offset or chunk index entry
    that does not fit the file (spec: op u8, length u64, body; footer at the end)."""
    mm = _mapped(file)
    if mm is None or mm[:8] != MCAP_MAGIC:
        return None
    with mm:
        try:
            return _mcap_walk(mm, len(mm))
        except (struct.error, IndexError, UnicodeDecodeError) as exc:
            return 0, f"MCAP index fields unreadable ({exc})"


def _mcap_walk(mm: mmap.mmap, size: int) -> tuple[int, str] | None:
    records: dict[int, tuple[int, int]] = {}
    pos = 8
    while True:
        if pos + 9 > size:
            return pos, "record header cut by the end of the file"
        op, length = mm[pos], struct.unpack_from("<Q", mm, pos + 1)[0]
        if pos + 9 + length > size:
            return pos, f"record 0x{op:02x} claims {length} bytes, the file has {size - pos - 9} after it"
        records[pos] = (op, length)
        if op == 0x02:
            break
        pos += 9 + length
    summary_start, summary_offsets = struct.unpack_from("<QQ", mm, pos + 9)
    for name, offset in (("summary start", summary_start), ("summary offset start", summary_offsets)):
        if offset and offset not in records:
            return pos, f"footer {name} {offset} is not a record of the file"
    for at, (op, length) in records.items():
        if op == 0x08 and (found := _mcap_chunk_index_problem(mm, at + 9, records)):
            return at, found
    return None


def _mcap_chunk_index_problem(mm: mmap.mmap, at: int, records: dict[int, tuple[int, int]]) -> str | None:
    """A chunk index entry must point at a chunk record of its length, with the same
    sizes, and at message index records."""
    _, _, chunk_at, chunk_length = struct.unpack_from("<QQQQ", mm, at)
    (map_len,) = struct.unpack_from("<I", mm, at + 32)
    for _, index_at in struct.iter_unpack("<HQ", mm[at + 36:at + 36 + map_len]):
        if records.get(index_at, (None,))[0] != 0x07:
            return f"chunk index points at {index_at}, not a message index record"
    p = at + 36 + map_len + 8
    (clen,) = struct.unpack_from("<I", mm, p)
    compression = mm[p + 4:p + 4 + clen].decode()
    compressed, uncompressed = struct.unpack_from("<QQ", mm, p + 4 + clen)
    op, length = records.get(chunk_at, (None, 0))
    if op != 0x06 or chunk_length != 9 + length:
        return f"chunk index points at {chunk_at} ({chunk_length} bytes), not a chunk record"
    c_uncompressed = struct.unpack_from("<Q", mm, chunk_at + 9 + 16)[0]
    (c_clen,) = struct.unpack_from("<I", mm, chunk_at + 9 + 28)
    (c_records,) = struct.unpack_from("<Q", mm, chunk_at + 9 + 32 + c_clen)
    if (compressed, uncompressed) != (c_records, c_uncompressed) or 40 + c_clen + c_records > length:
        return f"chunk at {chunk_at}: sizes {compressed}/{uncompressed} disagree with its record"
    limit = compressed if compression == "" else MAX_COMPRESSION_RATIO * max(compressed, 1)
    if uncompressed > limit:
        return f"chunk at {chunk_at} claims {uncompressed} uncompressed bytes from {compressed}"
    return None


def _ros1_length_problem(file: Path) -> tuple[int, str] | None:
    """(offset, reason) of the first ROS 1 record, index position or chunk position
    that does not fit the file (record: u32 header_len, header, u32 data_len, data)."""
    mm = _mapped(file)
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
        hlen = _u32(mm, pos)
        if pos + 8 + hlen > size:
            return pos, f"record header claims {hlen} bytes, the file has {size - pos - 4} after it"
        dlen = _u32(mm, pos + 4 + hlen)
        if pos + 8 + hlen + dlen > size:
            return pos, f"record data claims {dlen} bytes, the file has {size - pos - 8 - hlen} after it"
        fields = _ros1_fields(mm[pos + 4:pos + 4 + hlen])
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


def _sqlite_size_problem(file: Path) -> str | None:
    """A database cut inside a page still opens; its size gives it away."""
    with file.open("rb") as f:
        head = f.read(100)
    if len(head) < 100:
        return "file shorter than the SQLite header"
    page, _ = _page_geometry(head)
    if page is None:
        return f"implausible page size {int.from_bytes(head[16:18], 'big')} in the SQLite header"
    size = file.stat().st_size
    return None if size % page == 0 else f"file size {size} is not a multiple of the page size {page}"


def _varint(buf: bytes, at: int) -> tuple[int, int]:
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
    if hdr + 8 > len(data) or data[hdr] != 0x0D:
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
    """SQLite record format: header of serial types, then the values."""
    hsize, at = _varint(payload, 0)
    if hsize > len(payload):
        raise ValueError("record header runs past its payload")
    types = []
    while at < hsize:
        t, at = _varint(payload, at)
        types.append(t)
    at, values = hsize, []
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


class _Ros1Scan(_Scan):
    """ROS 1 bag v2.0 records one by one (header_len, header, data_len, data);
    chunks (none or bz2) are opened in place, a cut chunk gives up what it holds."""

    def run(self) -> Iterator[RawMessage]:
        data = self.file.read_bytes()
        if not data.startswith(ROS1_MAGIC):
            raise self._damage("no '#ROSBAG V2.0' magic", 0)
        self.conns: dict[int, Channel] = {}
        pos = len(ROS1_MAGIC)
        while pos < len(data):
            self.at = pos
            header, body, nxt, cut = _ros1_record(data, pos)
            if header is None:
                raise self._damage("truncated record", pos)
            op = (header.get("op") or b"\0")[0]
            try:
                if op == 0x05:
                    yield from self._chunk(header, body, pos, cut)
                elif op in (0x02, 0x07) and not cut:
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
            h, b, nxt, part = _ros1_record(inner, at)
            if h is None or part:
                if cut:
                    return
                raise self._damage("chunk content malformed", pos)
            op = (h.get("op") or b"\0")[0]
            msg = self._record(op, h, b) if op in (0x02, 0x07) else None
            if msg is not None:
                yield self._emit(msg)
            at = nxt

    def _record(self, op: int, header: dict[str, bytes], body: bytes) -> RawMessage | None:
        cid = _u32(header["conn"], 0)
        if op == 0x07:
            fields = _ros1_fields(body)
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


def _ros1_fields(buf: bytes) -> dict[str, bytes]:
    out, p = {}, 0
    while p + 4 <= len(buf):
        n = _u32(buf, p)
        if p + 4 + n > len(buf):
            raise ValueError("header field runs past its header")
        name, _, value = buf[p + 4:p + 4 + n].partition(b"=")
        out[name.decode()] = value
        p += 4 + n
    return out


def _ros1_record(buf: bytes, pos: int) -> tuple[dict[str, bytes] | None, bytes, int, bool]:
    """(header, data, next position, cut short?); header None when even the
    header is unreadable."""
    if pos + 4 > len(buf):
        return None, b"", pos, True
    hlen = _u32(buf, pos)
    if pos + 8 + hlen > len(buf):
        return None, b"", pos, True
    try:
        header = _ros1_fields(buf[pos + 4:pos + 4 + hlen])
    except (ValueError, UnicodeDecodeError):
        return None, b"", pos, True
    dlen = _u32(buf, pos + 4 + hlen)
    at = pos + 8 + hlen
    return header, buf[at:at + dlen], at + dlen, at + dlen > len(buf)


# --------------------------------------------------------------------------- writing

def _qos(latched: bool, reliable: bool) -> Qos:
    zero = QosTime(0, 0)
    return Qos(QosHistory.KEEP_LAST, 10 if not latched else 1,
               QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
               QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE,
               zero, zero, QosLiveliness.AUTOMATIC, zero, False)


class RecordingWriter:
    """rosbag2 writer (mcap storage by default, ``storage='sqlite3'`` too).

    >>> with RecordingWriter("out") as w:
    ...     w.add_topic("/front/scan", "sensor_msgs/msg/LaserScan")
    ...     w.write_scan("/front/scan", scan)
    """

    def __init__(self, path: str | Path, storage: str = "mcap") -> None:
        plugins = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
        if storage not in plugins:
            raise RecordingError(f"storage {storage!r} is not one of {sorted(plugins)}")
        self.path = Path(path)
        if self.path.exists():
            raise RecordingError(f"{self.path} exists already; a recording is never overwritten")
        self.typestore = _jazzy()
        self._writer = Writer(self.path, version=9, storage_plugin=plugins[storage])
        self._writer.open()
        self._conns: dict[str, Connection] = {}
        self._closed = False

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def topics(self) -> dict[str, str]:
        return {t: c.msgtype for t, c in self._conns.items()}

    def add_topic(self, topic: str, msgtype: str, latched: bool = False,
                  reliable: bool | None = None) -> None:
        """Register a topic by ROS 2 type name (``pkg/msg/Type`` or ``pkg/Type``);
        QoS defaults: best effort for LaserScan, reliable otherwise."""
        msgtype = normalise_type(msgtype)
        if topic in self._conns:
            if self._conns[topic].msgtype != msgtype:
                raise RecordingError(f"{topic} is already recorded as {self._conns[topic].msgtype}, not {msgtype}")
            return
        if msgtype not in self.typestore.fielddefs:
            raise RecordingError(f"message type {msgtype} is unknown to the ROS 2 Jazzy typestore")
        if reliable is None:
            reliable = msgtype != LASER_SCAN
        self._conns[topic] = self._writer.add_connection(
            topic, msgtype, typestore=self.typestore,
            offered_qos_profiles=[_qos(latched, reliable)])

    def write(self, topic: str, log_time_ns: int, data: bytes | memoryview) -> None:
        """Write CDR bytes as they are."""
        conn = self._conns.get(topic)
        if conn is None:
            raise RecordingError(f"topic {topic} was not added to {self.path}")
        self._writer.write(conn, int(log_time_ns), bytes(data))

    def write_message(self, topic: str, log_time_ns: int, msg: Any) -> None:
        """Serialize a rosbags message object (``writer.typestore.types[...]``)."""
        if topic not in self._conns:
            raise RecordingError(f"topic {topic} was not added to {self.path}")
        self.write(topic, log_time_ns, self.typestore.serialize_cdr(msg, self._conns[topic].msgtype))

    def write_scan(self, topic: str, scan: Scan, log_time_ns: int | None = None) -> None:
        """Write a Scan as sensor_msgs/LaserScan (log time = stamp unless given)."""
        if topic not in self._conns:
            self.add_topic(topic, LASER_SCAN)
        self.write_message(topic, int(round(scan.stamp * 1e9)) if log_time_ns is None else log_time_ns,
                           scan_to_rosbags(scan, self.typestore))

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._writer.close()


def normalise_type(msgtype: str) -> str:
    """'sensor_msgs/LaserScan' or 'sensor_msgs/msg/LaserScan' -> 'sensor_msgs/msg/LaserScan'."""
    parts = msgtype.split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    if len(parts) != 3 or not all(parts):
        raise RecordingError(f"{msgtype!r} is not a ROS message type name (pkg/msg/Type)")
    return msgtype


def scan_to_rosbags(scan: Scan, typestore: Typestore) -> Any:
    """A Scan as a rosbags sensor_msgs/msg/LaserScan object."""
    t = typestore.types
    sec, nsec = seconds_to_stamp(scan.stamp)
    header = t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec),
                                      frame_id=scan.frame_id)
    return t[LASER_SCAN](
        header=header, angle_min=float(scan.angle_min), angle_max=float(scan.angle_max),
        angle_increment=float(scan.angle_increment), time_increment=float(scan.time_increment),
        scan_time=float(scan.scan_time), range_min=float(scan.range_min), range_max=float(scan.range_max),
        ranges=np.asarray(scan.ranges, dtype=np.float32),
        intensities=np.asarray(scan.intensities, dtype=np.float32))


__all__ = ["Channel", "RawMessage", "Recording", "RecordingDamaged", "RecordingError",
           "RecordingWriter", "SkippedMessage", "decode_or_skip", "read_messages", "read_scans", "normalise_type", "scan_to_rosbags",
           "LASER_SCAN"]
