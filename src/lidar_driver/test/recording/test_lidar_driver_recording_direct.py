"""read_scans' direct mcap path (lidar_driver.recording.direct) against rosbags.

Truth is rosbags itself: its AnyReader's messages through its generic
deserialiser, and read_scans(direct=False), the code path through rosbags.
On intact recordings of every shape the direct path must be taken and give
the same (topic, Scan) sequence bit for bit; on every recording it does not
read (each trigger below), it must step aside before giving anything, so the
scans, skipped messages and damage reports are those of the path through
rosbags."""
from __future__ import annotations

import os
import shutil
import struct
from binascii import crc32
from collections.abc import Iterable
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from lidar_driver.recording import (
    LASER_SCAN,
    Recording,
    RecordingWriter,
    read_scans,
    scan_to_rosbags,
)
from lidar_driver.recording.direct import jazzy_definition, open_direct
from lidar_driver.recording.reader import _direct_scans
from lidar_driver.scan import Scan
from lidar_driver.scan_msg import scan_from_msg

ROOT = Path(__file__).resolve().parents[4]
SHIPPED = ROOT / "data" / "sim" / "triangle_normal"
REAL = Path(os.environ["GAIT_REAL_SCANS"])
JAZZY = get_typestore(Stores.ROS2_JAZZY)


def scans(n: int, frame: str, t0: float, samples: int = 360, seed: int = 0) -> list[Scan]:
    rng = np.random.default_rng(seed)
    return [Scan(frame, t0 + 0.1 * k, 1.2, -np.deg2rad(0.5), 1e-4, 0.1, 0.15, 12.0,
                 rng.uniform(0.2, 11.0, samples), rng.uniform(0, 100, samples).astype(np.float32))
            for k in range(n)]


def rosbags_truth(path: Path) -> list[tuple[str, Scan]]:
    """Every LaserScan as rosbags reads and deserialises it (generic path)."""
    with AnyReader([path], default_typestore=JAZZY) as reader:
        return [(c.topic, scan_from_msg(reader.deserialize(raw, c.msgtype)))
                for c, _, raw in reader.messages(connections=reader.connections) if c.msgtype == LASER_SCAN]


def assert_same(got: list[tuple[str, Scan]], want: list[tuple[str, Scan]], types: bool = True) -> None:
    """Same topics, frame ids, field values (bit for bit, and of the same
    Python type when ``types``), array dtypes, shapes and bytes, in order."""
    assert len(got) == len(want)
    for k, ((ta, a), (tb, b)) in enumerate(zip(got, want)):
        assert ta == tb and a.frame_id == b.frame_id, k
        for name in ("stamp", "angle_min", "angle_increment", "time_increment", "scan_time", "range_min",
                     "range_max"):
            x, y = getattr(a, name), getattr(b, name)
            assert np.float64(x).tobytes() == np.float64(y).tobytes(), (k, name)
            assert not types or type(x) is type(y), (k, name)
        for name in ("ranges", "intensities"):
            x, y = getattr(a, name), getattr(b, name)
            assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), (k, name)


def assert_direct_equals_rosbags(path: Path, topics: Iterable[str] | None = None) -> list[tuple[str, Scan]]:
    topics = None if topics is None else list(topics)
    assert _direct_scans(Recording(path), topics) is not None, "the direct path was not taken"
    got = list(read_scans(path, None if topics is None else iter(topics)))
    assert_same(got, list(read_scans(path, topics, direct=False)))
    if topics is None:
        assert_same(got, rosbags_truth(path), types=False)
    return got


# ------------------------------------------------------------------ intact recordings: direct == rosbags

def test_shipped_recording_directory_and_file() -> None:
    assert SHIPPED.exists(), f"{SHIPPED}: the shipped recording (tracked in git) is missing"
    assert len(assert_direct_equals_rosbags(SHIPPED)) == 271
    assert len(assert_direct_equals_rosbags(SHIPPED / "triangle_normal.mcap")) == 271
    assert len(assert_direct_equals_rosbags(SHIPPED, ["/lidar2/scan", "/nope"])) == 90


def test_long_copy_of_the_shipped_recording(tmp_path: Path) -> None:
    """bench_gait_offline's four-fold copy: seven 1 MB chunks, three topics."""
    assert SHIPPED.exists(), f"{SHIPPED}: the shipped recording (tracked in git) is missing"
    original = list(read_scans(SHIPPED))
    span = max(s.stamp for _, s in original) - min(s.stamp for _, s in original) + original[0][1].scan_time
    with RecordingWriter(tmp_path / "long") as w:
        for k in range(4):
            for topic, s in original:
                w.write_scan(topic, replace(s, stamp=s.stamp + k * span))
    assert len(open_direct(tmp_path / "long").storages[0].chunks) > 4
    assert len(assert_direct_equals_rosbags(tmp_path / "long")) == 4 * 271


def test_multi_topic_ties_and_late_messages(tmp_path: Path) -> None:
    """Two LaserScan topics of different layouts and a String topic; equal log
    times across topics and chunks, and messages written out of time order
    (rosbags sorts each chunk stably and merges chunks on (time, offset))."""
    front, side = scans(700, "front", 1000.0, 720, 1), scans(700, "side_laser", 1000.0, 360, 2)
    with RecordingWriter(tmp_path / "bag") as w:
        w.add_topic("/note", "std_msgs/String", latched=True)
        for k in range(700):
            t = 1_000_000_000_000 + (k // 3) * 50_000_000           # three messages share each log time
            w.write_scan("/front/scan", front[k], t)
            w.write_scan("/side/scan", side[k], t if k % 5 else t - 120_000_000)   # some late
            if k % 100 == 0:
                w.write_message("/note", t, w.typestore.types["std_msgs/msg/String"](data=f"n{k}"))
    assert len(open_direct(tmp_path / "bag").storages[0].chunks) > 1
    got = assert_direct_equals_rosbags(tmp_path / "bag")
    assert {t for t, _ in got} == {"/front/scan", "/side/scan"}
    assert_direct_equals_rosbags(tmp_path / "bag", ["/side/scan", "/note"])
    assert assert_direct_equals_rosbags(tmp_path / "bag", iter(["/note"])) == []


def _rosbags_writer(path: Path, compression: CompressionMode | None = None) -> Writer:
    w = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    if compression is not None:
        w.set_compression(compression, CompressionFormat.ZSTD)
    w.open()
    return w


def _write_scans(w: Writer, conn, items: list[Scan]) -> None:
    for s in items:
        w.write(conn, int(round(s.stamp * 1e9)), bytes(JAZZY.serialize_cdr(scan_to_rosbags(s, JAZZY), LASER_SCAN)))


def test_zstd_chunks(tmp_path: Path) -> None:
    w = _rosbags_writer(tmp_path / "z", CompressionMode.STORAGE)
    conn = w.add_connection("/front/scan", LASER_SCAN, typestore=JAZZY)
    _write_scans(w, conn, scans(500, "front", 50.0, 720))
    w.close()
    assert {c.compression for c in open_direct(tmp_path / "z").storages[0].chunks} == {"zstd"}
    assert len(assert_direct_equals_rosbags(tmp_path / "z")) == 500


def test_definition_other_than_jazzy_text_is_parsed(tmp_path: Path) -> None:
    """A LaserScan definition with comments (as a ROS 2 recorder may write it)
    is not the Jazzy store's text: it is parsed and its hash checked, as
    rosbags does, and the direct path still reads the recording."""
    text = "# a comment\n" + jazzy_definition(LASER_SCAN)
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(text, LASER_SCAN))
    w = _rosbags_writer(tmp_path / "c")
    conn = w.add_connection("/front/scan", LASER_SCAN, msgdef=text, rihs01=store.hash_rihs01(LASER_SCAN))
    _write_scans(w, conn, scans(20, "front", 50.0))
    w.close()
    assert open_direct(tmp_path / "c").connections[0].msgdef.data == text
    assert len(assert_direct_equals_rosbags(tmp_path / "c")) == 20


def test_multi_file_directory_in_metadata_order(tmp_path: Path) -> None:
    """A rosbag2 directory of two mcap files whose times overlap, listed in
    metadata.yaml in the order opposite to their names: rosbags reads the
    files in turn, in the metadata's order (no merge across files)."""
    for name, t0 in (("x", 100.0), ("a", 100.05)):
        with RecordingWriter(tmp_path / name) as w:
            for s in scans(30, "front", t0, seed=len(name) + int(t0)):
                w.write_scan("/front/scan", s)
    bag = tmp_path / "two"
    bag.mkdir()
    shutil.copy(tmp_path / "x" / "x.mcap", bag / "x.mcap")
    shutil.copy(tmp_path / "a" / "a.mcap", bag / "a.mcap")
    meta = (tmp_path / "x" / "metadata.yaml").read_text()
    assert "  relative_file_paths:\n  - x.mcap\n" in meta
    (bag / "metadata.yaml").write_text(meta.replace("  - x.mcap\n", "  - x.mcap\n  - a.mcap\n", 1))
    got = assert_direct_equals_rosbags(bag)
    stamps = [s.stamp for _, s in got]
    assert len(got) == 60 and stamps[:30] == sorted(stamps[:30]) and stamps[30] < stamps[29]


def test_valid_chunk_crc_is_checked_and_accepted(tmp_path: Path) -> None:
    with RecordingWriter(tmp_path / "bag") as w:
        for s in scans(40, "front", 10.0):
            w.write_scan("/front/scan", s)
    f = tmp_path / "bag" / "bag.mcap"
    data = bytearray(f.read_bytes())
    chunk = open_direct(tmp_path / "bag").storages[0].chunks[0]
    at = chunk.offset + 9
    body = bytes(data[at + 40:at + 40 + chunk.uncompressed_size])
    data[at + 24:at + 28] = struct.pack("<I", crc32(body))
    f.write_bytes(bytes(data))
    assert len(assert_direct_equals_rosbags(tmp_path / "bag")) == 40


# ------------------------------------------------------------------ fallback triggers: rosbags' path, same outcome

def _outcome(path: Path, direct: bool) -> tuple[list[tuple[str, Scan]], list, str | None]:
    got: list[tuple[str, Scan]] = []
    skipped: list = []
    try:
        for item in read_scans(path, skipped=skipped, direct=direct):
            got.append(item)
    except Exception as exc:  # the report itself is compared
        return got, skipped, f"{type(exc).__name__}: {exc}"
    return got, skipped, None


def _base(tmp_path: Path, storage: str = "mcap") -> Path:
    with RecordingWriter(tmp_path / "bag", storage=storage) as w:
        w.add_topic("/note", "std_msgs/String")
        w.write_message("/note", int(9.5e9), w.typestore.types["std_msgs/msg/String"](data="start"))
        for s in scans(60, "front", 10.0):
            w.write_scan("/front/scan", s)
    return tmp_path / "bag"


def _patched(bag: Path, edit) -> Path:
    f = next(bag.glob("*.mcap"))
    f.write_bytes(edit(bytearray(f.read_bytes()), bag))
    return bag


def _cut(bag: Path) -> Path:
    return _patched(bag, lambda d, _: bytes(d[:len(d) * 2 // 3]))


def _record_length_in_chunk(bag: Path) -> Path:
    """The first message record inside the chunk claims more bytes than the chunk has."""
    def edit(d: bytearray, bag: Path) -> bytes:
        chunk = open_direct(bag).storages[0].chunks[0]
        at = chunk.offset + 9 + 40
        pos = 0
        while d[at + pos] != 0x05:
            pos += 9 + struct.unpack_from("<Q", d, at + pos + 1)[0]
        d[at + pos + 1:at + pos + 9] = struct.pack("<Q", chunk.uncompressed_size)
        return bytes(d)
    return _patched(bag, edit)


def _crc_mismatch(bag: Path) -> Path:
    def edit(d: bytearray, bag: Path) -> bytes:
        at = open_direct(bag).storages[0].chunks[0].offset + 9
        d[at + 24:at + 28] = struct.pack("<I", 12345)
        return bytes(d)
    return _patched(bag, edit)


def _unknown_compression(bag: Path) -> Path:
    return _patched(bag, lambda d, _: bytes(d).replace(b"\x04\x00\x00\x00zstd", b"\x04\x00\x00\x00zzzz"))


def _no_summary(bag: Path) -> Path:
    def edit(d: bytearray, _: Path) -> bytes:
        d[len(d) - 37 + 9:len(d) - 37 + 17] = bytes(8)   # footer summary start 0: rosbags scans the data
        return bytes(d)
    return _patched(bag, edit)


def _metadata(bag: Path, edit) -> Path:
    meta = bag / "metadata.yaml"
    meta.write_text(edit(meta.read_text()))
    return bag


def _zstd_bag(tmp_path: Path, mode: CompressionMode) -> Path:
    w = _rosbags_writer(tmp_path / "z", mode)
    conn = w.add_connection("/front/scan", LASER_SCAN, typestore=JAZZY)
    _write_scans(w, conn, scans(30, "front", 50.0))
    w.close()
    return tmp_path / "z"


TRIGGERS = {
    "length field (cut file)": lambda p: _cut(_base(p)),
    "message record overruns its chunk": lambda p: _record_length_in_chunk(_base(p)),
    "chunk CRC mismatch": lambda p: _crc_mismatch(_base(p)),
    "unknown chunk compression": lambda p: _unknown_compression(_zstd_bag(p, CompressionMode.STORAGE)),
    "no summary section": lambda p: _no_summary(_base(p)),
    "per-message compression": lambda p: _zstd_bag(p, CompressionMode.MESSAGE),
    "sqlite3 storage": lambda p: _base(p, "sqlite3"),
    "ROS 1 bag": lambda p: REAL / "positive_1.bag",
    "metadata.yaml outside the YAML subset": lambda p: _metadata(_base(p), lambda t: "# written by hand\n" + t),
    "type hash mismatch": lambda p: _metadata(_base(p), lambda t: t.replace("RIHS01_6", "RIHS01_0", 1)),
    "QoS text outside the YAML subset": lambda p: _patched(
        _base(p), lambda d, _: bytes(d).replace(b"durability: volatile", b"durability: 'vola'")),
    "storage file missing": lambda p: _metadata(_base(p), lambda t: t.replace("  - bag.mcap\n", "  - gone.mcap\n")),
}


@pytest.mark.parametrize("trigger", list(TRIGGERS))
def test_fallback_trigger_gives_the_rosbags_outcome(tmp_path: Path, trigger: str) -> None:
    path = TRIGGERS[trigger](tmp_path)
    assert _direct_scans(Recording(path), None) is None
    got, skipped, error = _outcome(path, direct=True)
    want, want_skipped, want_error = _outcome(path, direct=False)
    assert_same(got, want)
    assert skipped == want_skipped and error == want_error
    if error is None:   # topics given as an iterator survive the direct path's look at them
        assert_same(list(read_scans(path, iter([got[0][0]]))), [g for g in got if g[0] == got[0][0]])


def test_undecodable_scans_in_a_direct_read_are_skipped_as_before(tmp_path: Path) -> None:
    """A payload with a bad length field in an intact file: the direct path
    reads the file, the batch leaves that payload, the single path names it."""
    bag = _base(tmp_path)
    f = bag / "bag.mcap"
    full = [m.data for m in Recording(bag).messages(["/front/scan"])]
    count = (360).to_bytes(4, "little")
    data = f.read_bytes()
    for k in (3, 4, 40):
        at = full[k].index(count)
        data = data.replace(full[k], full[k][:at] + (0x7FFFFFF0).to_bytes(4, "little") + full[k][at + 4:], 1)
    f.write_bytes(data)
    assert _direct_scans(Recording(bag), None) is not None
    got, skipped, error = _outcome(bag, direct=True)
    want, want_skipped, want_error = _outcome(bag, direct=False)
    assert_same(got, want)
    assert [s.index for s in skipped] == [3, 4, 40] and skipped == want_skipped and error is want_error is None


def _fingerprint(path: Path, direct: bool) -> tuple[list, list, str | None]:
    got, skipped, error = _outcome(path, direct)
    fields = ("stamp", "angle_min", "angle_increment", "time_increment", "scan_time", "range_min", "range_max")
    return ([(t, s.frame_id, [np.float64(getattr(s, f)).tobytes() for f in fields], s.ranges.dtype, s.ranges.tobytes(),
              s.intensities.dtype, s.intensities.tobytes()) for t, s in got], skipped, error)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")   # a mutated float32 signalling NaN warns when widened
def test_random_damage_gives_the_rosbags_outcome(tmp_path: Path, caplog) -> None:
    """Seeded random damage (bytes and words overwritten, bytes cut out, the
    file cut) to a two-chunk, two-topic recording with a String topic, as a
    rosbag2 directory and as a plain file: whichever path the direct reader
    takes, the outcome is the one of the path through rosbags (a longer run
    of this kind found a record length that rosbags' seek overflows on)."""
    rng = np.random.default_rng(2024)
    with RecordingWriter(tmp_path / "seed") as w:
        w.add_topic("/note", "std_msgs/String")
        for k in range(40):
            for frame in ("lidar1", "lidar2"):
                w.write_scan(f"/{frame}/scan", scans(1, frame, 10.0 + 0.1 * k, 90, seed=k)[0])
            if k % 10 == 0:
                w.write_message("/note", int((10 + 0.1 * k) * 1e9), w.typestore.types["std_msgs/msg/String"](data="x"))
    seed = (tmp_path / "seed" / "seed.mcap").read_bytes()
    took_direct = 0
    for case in range(60):
        data = bytearray(seed)
        for _ in range(int(rng.integers(1, 4))):
            at, kind = int(rng.integers(len(data))), rng.random()
            if kind < 0.5:
                data[at] = int(rng.integers(256))
            elif kind < 0.7:
                data[at:at + 4] = int(rng.integers(2**32)).to_bytes(4, "little")
            elif kind < 0.85:
                del data[at:at + int(rng.integers(1, 16))]
            else:
                del data[at:]
        bag = tmp_path / f"case{case}"
        shutil.copytree(tmp_path / "seed", bag)
        (bag / "seed.mcap").write_bytes(bytes(data))
        for path in (bag, bag / "seed.mcap"):
            with caplog.at_level("ERROR", logger="lidar_driver.recording.reader"):
                assert _fingerprint(path, True) == _fingerprint(path, False), (case, path.name)
            took_direct += _direct_scans(Recording(path), None) is not None
        shutil.rmtree(bag)
    assert 20 <= took_direct <= 100   # both paths exercised
