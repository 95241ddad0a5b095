"""Reading recordings: rosbag2 directories (sqlite3 or mcap storage), plain
.mcap and .db3 files, ROS 1 bags.

Pure module (rosbags, no rclpy).  Reading goes through ``rosbags`` when the
recording's index is intact (time order, fast; an intact mcap recording's
LaserScans straight from its chunks, :mod:`lidar_driver.recording.direct`).
When the index is missing or broken - a truncated file, corrupted bytes,
a length field that does not fit (:mod:`lidar_driver.recording.precheck`) -
a linear *salvage* scan of the storage file (:mod:`lidar_driver.recording.salvage`)
yields every record that can still be read, in file order, and then raises
:class:`~lidar_driver.recording.errors.RecordingDamaged` naming the file,
byte offset (or row), message index and the last good log time.  Nothing
readable is dropped silently: the damage is always reported, after the good
messages.  A single LaserScan whose payload does not decode is not storage
damage: ``read_scans`` skips it, names it (:class:`SkippedMessage`) and reads on.

Raw payloads keep their on-disk serialization (``Channel.encoding``: ``cdr``
for ROS 2, ``ros1`` for ROS 1 bags); :meth:`Recording.cdr` gives ROS 2 CDR
bytes for either, converting ROS 1 messages through the Jazzy typestore.
"""
from __future__ import annotations

import logging
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.typesys.store import Typestore

from lidar_driver.recording.cdr import ScanBytesError, scan_from_cdr, scan_from_ros1
from lidar_driver.recording.cdr_batch import scans_from_cdr, scans_from_rows
from lidar_driver.recording.channels import LASER_SCAN, Channel, RawMessage, channel_from_connection, jazzy
from lidar_driver.recording.direct import DirectRecording, NotDirect, open_direct, typestore_of
from lidar_driver.recording.errors import RecordingDamaged, RecordingError, SkippedMessage
from lidar_driver.recording.framing import MCAP_MAGIC, ROS1_MAGIC, SQLITE_MAGIC
from lidar_driver.recording.precheck import length_problem, sqlite_size_problem
from lidar_driver.recording.salvage import SCANNERS
from lidar_driver.scan import Scan
from lidar_driver.scan_msg import scan_from_msg

_FORMATS = {"mcap": (MCAP_MAGIC, "an MCAP file"), "ros1": (ROS1_MAGIC, "a ROS 1 bag (format 2.0)"),
            "sqlite3": (SQLITE_MAGIC, "an SQLite database")}
_SUFFIX_KIND = {".mcap": "mcap", ".bag": "ros1", ".db3": "sqlite3"}


def _storage_files(path: Path) -> tuple[str, list[Path]]:
    """(kind, files) with kind in rosbag2 | mcap | sqlite3 | ros1; RecordingError
    for a path that is none of them (:func:`_check_magic`)."""
    if not path.exists():
        raise RecordingError(f"recording {path} does not exist")
    if path.is_dir():
        files = sorted(path.glob("*.mcap")) or sorted(path.glob("*.db3"))
        if not files:
            raise RecordingError(f"{path} is a directory without .mcap or .db3 storage files")
        for file in files:
            _check_magic(file, _SUFFIX_KIND[file.suffix], _head(file))
        return "rosbag2", files
    head = _head(path)
    for kind, (magic, _) in _FORMATS.items():
        if head.startswith(magic):
            return kind, [path]
    by_name = _SUFFIX_KIND.get(path.suffix)
    if by_name is None:
        raise RecordingError(f"{path}: not a rosbag2 directory, .mcap, .db3 or ROS 1 .bag file")
    _check_magic(path, by_name, head)
    return by_name, [path]


def _head(file: Path) -> bytes:
    with file.open("rb") as f:
        return f.read(16)


def _check_magic(file: Path, kind: str, head: bytes) -> None:
    """A storage file whose first bytes are not its format's magic is not a
    recording of that format (a text file renamed .mcap): RecordingError.  A
    file cut inside the magic (or empty) is a damaged one, reported by the
    salvage scan."""
    magic, name = _FORMATS[kind]
    if not magic.startswith(head[:len(magic)]):
        raise RecordingError(f"{file} is not {name}: it does not start with the magic {magic!r} "
                             f"(it starts with {head[:len(magic)]!r})")


class Recording:
    """A recording on disk.  ``messages()`` iterates raw messages."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.kind, self.files = _storage_files(self.path)
        self.typestore: Typestore = jazzy()
        self.channels: dict[str, Channel] = {}
        self._target = jazzy()

    def topics(self) -> dict[str, Channel]:
        """Every recorded topic's channel, from the index (a damaged file is
        scanned instead; its damage is reported by ``messages``)."""
        try:
            if self._length_problem():
                raise RecordingError("implausible length field")
            with AnyReader([self.path], default_typestore=jazzy()) as reader:
                for conn in reader.connections:
                    self.channels.setdefault(conn.topic, channel_from_connection(conn))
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
        if any(f.suffix == ".db3" and sqlite_size_problem(f) for f in self.files):
            yield from self._salvage(wanted)  # sqlite would read the cut page as zeros
            return
        if problem := self._length_problem():
            yield from self._salvage(wanted, problem)  # rosbags would reserve what the field claims
            return
        try:
            reader = AnyReader([self.path], default_typestore=jazzy())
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
            chans = {id(c): channel_from_connection(c) for c in conns}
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
        return length_problem(self.kind, self.files)

    def _salvage(self, wanted: set[str] | None,
                 problem: tuple[Path, int | None, str] | None = None) -> Iterator[RawMessage]:
        """Every readable message by a linear scan; ``problem`` (file, offset, reason):
        why the index was not used, reported as damage after the scan if the scan
        itself finds none."""
        yield from self._scan_files(wanted)
        if problem is not None:
            file, offset, reason = problem
            raise RecordingDamaged(file, f"{reason}; index not used, every message read by a linear scan",
                                   self._counter[0], self._counter[1], offset)

    def _scan_files(self, wanted: set[str] | None) -> Iterator[RawMessage]:
        counter: list[Any] = [0, None]   # [messages read, log time of the last one], kept up by the scanner
        self._counter = counter
        for file in self.files:
            kind = self.kind if self.kind != "rosbag2" else (
                "mcap" if file.suffix == ".mcap" else "sqlite3")
            scan = SCANNERS[kind](file, counter)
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


def scan_topics_note(channels: dict[str, Channel]) -> str:
    """For a message about LaserScan topics a recording lacks: the LaserScan
    topics it has, or every topic with its type when none is a LaserScan."""
    scans = sorted(t for t, c in channels.items() if c.msgtype == LASER_SCAN)
    if scans:
        return f"its LaserScan topics: {', '.join(scans)}"
    if not channels:
        return "it has no topics"
    listed = ", ".join(f"{t} [{c.msgtype}]" for t, c in sorted(channels.items()))
    return f"it has no LaserScan topic; its topics: {listed}"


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
    found = _direct_scans(rec, topics) if direct else None
    if found is not None:
        yield from _read_direct(rec, *found, skipped)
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
    channels = [channel_from_connection(c) for c in recording.connections]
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
    got: Scan | SkippedMessage | None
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
        return jazzy()


def _decode_block(rec: Recording, block: list[tuple[RawMessage, int]],
                  skipped: list[SkippedMessage] | None) -> Iterator[tuple[str, Scan]]:
    """(topic, Scan) of a block of LaserScan messages in order: the CDR ones
    laid out alike decoded at once, every other one by :func:`decode_or_skip`."""
    cdr = [k for k, (msg, _) in enumerate(block) if msg.channel.encoding == "cdr"]
    fast: list[Scan | None] = [None] * len(block)
    for k, scan in zip(cdr, scans_from_cdr([block[k][0].data for k in cdr])):
        fast[k] = scan
    got: Scan | SkippedMessage | None
    for (msg, index), got in zip(block, fast):
        if got is None:
            got = decode_or_skip(rec, msg, index)
        if isinstance(got, SkippedMessage):
            _log.warning("recording %s: %s", rec.path, got)
            if skipped is not None:
                skipped.append(got)
            continue
        yield msg.topic, got


__all__ = ["DECODE_BLOCK", "Recording", "decode_or_skip", "read_messages", "read_scans", "scan_topics_note"]
