"""Recording I/O against known content: scans written with known values are read
back exactly (LaserScan stores float32, so the truth is the float32 rounding of
what was written: the comparison is exact, no tolerance needed), and damaged
files give up exactly the messages whose bytes lie before the damage."""
from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from lidar_driver.recording import (
    Recording,
    RecordingDamaged,
    RecordingError,
    RecordingWriter,
    read_messages,
    read_scans,
    scan_to_rosbags,
)
from lidar_driver.scan import Scan

REAL = Path(os.environ["GAIT_REAL_SCANS"])
N = 60


def truth_scans(n: int = N, frame: str = "front") -> list[Scan]:
    rng = np.random.default_rng(7)
    return [Scan(frame, 1000.0 + 0.1 * k, np.pi / 2, -np.deg2rad(1.0), 1e-4, 0.1, 0.15, 12.0,
                 rng.uniform(0.2, 11.0, 360), rng.uniform(0, 100, 360).astype(np.float32))
            for k in range(n)]


def write_bag(path: Path, storage: str, scans: list[Scan]) -> Path:
    with RecordingWriter(path, storage=storage) as w:
        w.add_topic("/gait/note", "std_msgs/String", latched=True)
        w.write_message("/gait/note", int(999.5e9), w.typestore.types["std_msgs/msg/String"](data="start"))
        for s in scans:
            w.write_scan(f"/{s.frame_id}/scan", s)
    return path


def storage_file(bag: Path) -> Path:
    return next(p for p in bag.iterdir() if p.suffix in (".mcap", ".db3"))


def assert_same_scan(got: Scan, want: Scan) -> None:
    assert got.frame_id == want.frame_id
    assert abs(got.stamp - want.stamp) < 1e-9  # integer-ns stamp: rounding error <= 0.5 ns
    for name in ("angle_min", "angle_increment", "time_increment", "scan_time", "range_min", "range_max"):
        assert getattr(got, name) == np.float32(getattr(want, name))
    np.testing.assert_array_equal(got.ranges, want.ranges.astype(np.float32))
    np.testing.assert_array_equal(got.intensities, want.intensities)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_rosbag2_round_trip(tmp_path: Path, storage: str) -> None:
    scans = truth_scans()
    bag = write_bag(tmp_path / "bag", storage, scans)
    got = list(read_scans(bag))
    assert len(got) == N
    for (topic, s), want in zip(got, scans):
        assert topic == "/front/scan"
        assert_same_scan(s, want)
    rec = Recording(bag)
    msgs = list(rec.messages())
    assert [m.topic for m in msgs[:2]] == ["/gait/note", "/front/scan"]  # time order
    assert rec.channels["/gait/note"].latched and rec.channels["/gait/note"].reliable
    assert not rec.channels["/front/scan"].latched and rec.channels["/front/scan"].reliable is False
    assert rec.deserialize(msgs[0]).data == "start"
    assert [m.topic for m in read_messages(bag, topics=["/gait/note"])] == ["/gait/note"]


def test_plain_mcap_file(tmp_path: Path) -> None:
    scans = truth_scans()
    bag = write_bag(tmp_path / "bag", "mcap", scans)
    plain = tmp_path / "plain.mcap"
    shutil.copy(storage_file(bag), plain)
    got = list(read_scans(plain, topics=["/front/scan"]))
    assert len(got) == N
    for (_, s), want in zip(got, scans):
        assert_same_scan(s, want)


@pytest.mark.parametrize("name,counts", [
    ("positive_1.bag", {"right_scan": 400}),
    # the bag's own chunk index says 434 on /right_scan (the README rounds to 435)
    ("negative_2_three_lasers.bag", {"/left_scan": 435, "/rear_scan": 435, "/right_scan": 434}),
])
def test_ros1_bag_counts_and_cdr(name: str, counts: dict[str, int]) -> None:
    """Counts are the data set's published / indexed counts, not our own output."""
    rec = Recording(REAL / name)
    seen: dict[str, int] = {}
    for msg in rec.messages():
        seen[msg.topic] = seen.get(msg.topic, 0) + 1
        if seen[msg.topic] == 1:
            ros1 = rec.deserialize(msg)
            from rosbags.typesys import Stores, get_typestore
            ros2 = get_typestore(Stores.ROS2_JAZZY).deserialize_cdr(rec.cdr(msg), msg.msgtype)
            assert ros2.header.stamp == ros1.header.stamp and ros2.header.frame_id == ros1.header.frame_id
            np.testing.assert_array_equal(ros2.ranges, ros1.ranges)
    assert seen == counts
    assert sum(1 for _ in read_scans(REAL / name)) == sum(counts.values())


def payload_ends(data: bytes, payloads: list[bytes]) -> list[int]:
    """Byte offset just past each payload in the file (payloads are unique: random ranges)."""
    ends, at = [], 0
    for p in payloads:
        at = data.index(p, at)
        ends.append(at + len(p))
    return ends


def read_until_damage(path: Path) -> tuple[list[bytes], RecordingDamaged | None]:
    got: list[bytes] = []
    try:
        for m in Recording(path).messages():
            got.append(m.data)
    except RecordingDamaged as exc:
        return got, exc
    return got, None


@pytest.mark.parametrize("fraction", [0.004, 0.27, 0.5, 0.81, 0.999])
def test_truncated_mcap_yields_every_complete_message(tmp_path: Path, fraction: float) -> None:
    bag = write_bag(tmp_path / "bag", "mcap", truth_scans())
    full = [m.data for m in Recording(bag).messages()]
    data = storage_file(bag).read_bytes()
    ends = payload_ends(data, full)
    cut = int(len(data) * fraction)
    broken = tmp_path / "cut.mcap"
    broken.write_bytes(data[:cut])
    got, damage = read_until_damage(broken)
    expected = [p for p, e in zip(full, ends) if e <= cut]
    assert got == expected
    assert damage is not None and damage.file == broken
    assert damage.message_index == len(expected)
    assert damage.offset is not None and damage.offset <= cut
    assert str(cut) in str(damage) or str(damage.offset) in str(damage)


@pytest.mark.parametrize("fraction", [0.001, 0.3, 0.62, 0.9])
def test_truncated_ros1_bag_yields_every_complete_message(tmp_path: Path, fraction: float) -> None:
    source = REAL / "positive_2.bag"
    full = [m.data for m in Recording(source).messages()]
    data = source.read_bytes()
    ends = payload_ends(data, full)
    cut = int(len(data) * fraction)
    broken = tmp_path / "cut.bag"
    broken.write_bytes(data[:cut])
    got, damage = read_until_damage(broken)
    assert got == [p for p, e in zip(full, ends) if e <= cut]
    assert damage is not None and damage.offset is not None and damage.offset <= cut
    assert damage.last_time_ns is None or damage.last_time_ns > 0


def huge_ranges_count(payload: bytes) -> bytes:
    """The payload with its ranges length field (360) claiming 0x7FFFFFF0 floats."""
    count = (360).to_bytes(4, "little")
    at = payload.index(count)
    return payload[:at] + (0x7FFFFFF0).to_bytes(4, "little") + payload[at + 4:]


BAD_IN_PLACE = (5, 23, 24)
"""scan indices whose ranges count is overwritten in the stored file"""


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_undecodable_scans_in_place_are_skipped_and_named(tmp_path: Path, storage: str) -> None:
    """A flipped length field in three stored payloads (two adjacent): every other
    scan comes out exactly as written, the three are skipped, each named by topic,
    index and log time, and reading goes on to the end (no RecordingDamaged)."""
    scans = truth_scans()
    bag = write_bag(tmp_path / "bag", storage, scans)
    f = storage_file(bag)
    full = [m.data for m in Recording(bag).messages(["/front/scan"])]
    data = f.read_bytes()
    for k in BAD_IN_PLACE:
        data = data.replace(full[k], huge_ranges_count(full[k]), 1)   # same length: pages/chunks intact
    f.write_bytes(data)
    skipped: list = []
    got = list(read_scans(bag, skipped=skipped))
    good = [s for k, s in enumerate(scans) if k not in BAD_IN_PLACE]
    assert len(got) == len(good)
    for (topic, s), want in zip(got, good):
        assert topic == "/front/scan"
        assert_same_scan(s, want)
    assert [(m.topic, m.index) for m in skipped] == [("/front/scan", k) for k in BAD_IN_PLACE]
    for m in skipped:
        assert m.log_time_ns == int(round(scans[m.index].stamp * 1e9))
        assert f"/front/scan message {m.index} " in str(m) and "does not decode" in str(m)


def test_undecodable_scans_written_by_a_buggy_tool_are_skipped(tmp_path: Path, caplog) -> None:
    """LaserScans of the right type whose bytes are a cut payload, random bytes or
    empty, written among good ones on two topics: every good scan of both topics is
    read back exactly, the bad ones are counted per topic and logged."""
    front, side = truth_scans(12), truth_scans(12, frame="side")
    rng = np.random.default_rng(11)
    with RecordingWriter(tmp_path / "bag") as w:
        w.add_topic("/front/scan", "sensor_msgs/msg/LaserScan")
        good_bytes = w.typestore.serialize_cdr(scan_to_rosbags(front[0], w.typestore), "sensor_msgs/msg/LaserScan")
        junk = {3: bytes(good_bytes[:len(good_bytes) // 2]), 7: rng.bytes(700), 9: b""}
        for k in range(12):
            w.write_scan("/front/scan", front[k])
            w.write_scan("/side/scan", side[k])
            if k in junk:
                w.write("/front/scan", int((front[k].stamp + 0.05) * 1e9), junk[k])
    skipped: list = []
    with caplog.at_level("WARNING", logger="lidar_driver.recording.reader"):
        got = list(read_scans(tmp_path / "bag", skipped=skipped))
    by_topic = {t: [s for tt, s in got if tt == t] for t in ("/front/scan", "/side/scan")}
    for topic, want in (("/front/scan", front), ("/side/scan", side)):
        assert len(by_topic[topic]) == len(want)
        for s, w_ in zip(by_topic[topic], want):
            assert_same_scan(s, w_)
    # the k-th junk message follows the k-th good one: its topic index is k + 1 + (junk before it)
    assert [m.index for m in skipped] == [4, 9, 12] and {m.topic for m in skipped} == {"/front/scan"}
    assert [m.log_time_ns for m in skipped] == [int((front[k].stamp + 0.05) * 1e9) for k in (3, 7, 9)]
    assert sum("does not decode" in r.getMessage() for r in caplog.records) == 3


def test_bad_inputs_are_named(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match="does not exist"):
        Recording(tmp_path / "nope")
    junk = tmp_path / "junk.txt"
    junk.write_text("hello")
    with pytest.raises(RecordingError, match="not a rosbag2"):
        Recording(junk)
    (tmp_path / "empty").mkdir()
    with pytest.raises(RecordingError, match="without .mcap or .db3"):
        Recording(tmp_path / "empty")
    bag = write_bag(tmp_path / "bag", "mcap", truth_scans(2))
    with pytest.raises(RecordingError, match="exists already"):
        RecordingWriter(bag)
    with RecordingWriter(tmp_path / "b2") as w:
        with pytest.raises(RecordingError, match="unknown"):
            w.add_topic("/x", "nosuch_msgs/msg/Thing")
        with pytest.raises(RecordingError, match="not a ROS message type"):
            w.add_topic("/x", "LaserScan")
        with pytest.raises(RecordingError, match="was not added"):
            w.write("/y", 0, b"")


@pytest.mark.parametrize("fraction", [0.05, 0.33, 0.5, 0.77, 0.999])
def test_truncated_sqlite_yields_every_complete_page(tmp_path: Path, fraction: float) -> None:
    """A 360-beam scan fits one 4 KiB page: it must survive when the page
    holding it is complete, and it may survive (sqlite reads a short page)
    when its own bytes precede the cut; never otherwise."""
    bag = write_bag(tmp_path / "bag", "sqlite3", truth_scans())
    f = storage_file(bag)
    full = [m.data for m in Recording(bag).messages()]
    data = f.read_bytes()
    page = int.from_bytes(data[16:18], "big")
    cut = int(len(data) * fraction)
    broken = tmp_path / "cut.db3"
    broken.write_bytes(data[:cut])
    got, damage = read_until_damage(broken)
    must = sum((data.index(p) // page + 1) * page <= cut for p in full)
    may = sum(data.index(p) + len(p) <= cut for p in full)
    assert must <= len(got) <= may and got == full[:len(got)]
    assert damage is not None and damage.file == broken and damage.message_index == len(got)


def test_sqlite_overflow_rows_recovered_from_pages(tmp_path: Path) -> None:
    """Scans of 1800 beams (7.2 kB) spill into overflow pages; with the file cut,
    every recovered scan is byte-identical to the original and in order."""
    scans = [Scan("front", 1000.0 + 0.1 * k, 0.0, -0.003, 1e-5, 0.1, 0.1, 12.0,
                  np.random.default_rng(k).uniform(1, 2, 1800)) for k in range(30)]
    bag = write_bag(tmp_path / "bag", "sqlite3", scans)
    f = storage_file(bag)
    full = [m.data for m in Recording(bag).messages()]
    data = f.read_bytes()
    broken = tmp_path / "cut.db3"
    broken.write_bytes(data[:len(data) * 2 // 3])
    got, damage = read_until_damage(broken)
    assert damage is not None
    assert len(got) >= len(full) // 2 and got == full[:len(got)]


@pytest.mark.parametrize("name, kind", [("notes.mcap", "an MCAP file"), ("notes.bag", "a ROS 1 bag"),
                                        ("notes.db3", "an SQLite database")])
def test_a_text_file_named_as_a_recording_is_not_one(tmp_path: Path, name: str, kind: str) -> None:
    """Bytes that contradict the format's magic: not that format (RecordingError),
    not a damaged recording of it."""
    path = tmp_path / name
    path.write_text("hello, this is a text file\n" * 10)
    with pytest.raises(RecordingError, match=f"is not {kind}.*: it does not start with the magic") as err:
        list(read_scans(path))
    assert not isinstance(err.value, RecordingDamaged)
    folder = tmp_path / "rosbag2"
    folder.mkdir()
    (folder / name).write_bytes(path.read_bytes())
    if name != "notes.bag":   # a rosbag2 folder holds .mcap or .db3 files
        with pytest.raises(RecordingError, match=f"is not {kind}") as err:
            list(read_scans(folder))
        assert not isinstance(err.value, RecordingDamaged)


def test_a_file_cut_inside_the_magic_is_damaged(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "bag", "mcap", truth_scans(3))
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(next(bag.glob("*.mcap")).read_bytes()[:5])
    with pytest.raises(RecordingDamaged, match="byte offset 0"):
        list(read_scans(cut))



@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_salvage_reads_the_qos_hints_the_index_gives(tmp_path: Path, storage: str) -> None:
    """One QoS reader: the channels a linear scan of a damaged file finds carry
    the latched/reliable hints the intact recording's index gives (latched,
    reliable /gait/note; best-effort scans)."""
    bag = write_bag(tmp_path / "bag", storage, truth_scans(5))
    intact = Recording(bag).topics()
    data = storage_file(bag).read_bytes()
    broken = tmp_path / f"cut{storage_file(bag).suffix}"
    broken.write_bytes(data[:len(data) - 7])
    rec = Recording(broken)
    salvaged = rec.topics()
    assert set(salvaged) == set(intact)
    for topic, ch in intact.items():
        assert (salvaged[topic].latched, salvaged[topic].reliable) == (ch.latched, ch.reliable), topic
    assert intact["/gait/note"].latched and intact["/gait/note"].reliable
    assert not intact["/front/scan"].latched and intact["/front/scan"].reliable is False
