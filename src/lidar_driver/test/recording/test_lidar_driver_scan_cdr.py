"""The LaserScan fast path (lidar_driver.recording.cdr) against the generic
deserialiser (rosbags) on real recordings: every field of every scan
bit-identical (exact comparison: both read the same float32 bytes)."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from lidar_driver.recording import LASER_SCAN, Recording, RecordingWriter, scan_to_rosbags
from lidar_driver.recording.cdr import ScanBytesError, scan_from_cdr, scan_from_ros1
from lidar_driver.scan import Scan
from lidar_driver.scan_msg import scan_from_msg

ROOT = Path(__file__).resolve().parents[4]
SHIPPED = ROOT / "data" / "sim" / "triangle_normal" / "triangle_normal.mcap"
REAL = Path(os.environ["GAIT_REAL_SCANS"])
RECORDINGS = [SHIPPED] + sorted(REAL.glob("*.bag"))


def assert_identical(a: Scan, b: Scan) -> None:
    assert a.frame_id == b.frame_id
    for name in ("stamp", "angle_min", "angle_increment", "time_increment", "scan_time", "range_min", "range_max"):
        assert np.float64(getattr(a, name)).tobytes() == np.float64(getattr(b, name)).tobytes(), name
    assert a.ranges.dtype == b.ranges.dtype and a.ranges.tobytes() == b.ranges.tobytes()
    assert a.intensities.dtype == b.intensities.dtype and a.intensities.tobytes() == b.intensities.tobytes()


@pytest.mark.parametrize("path", RECORDINGS, ids=lambda p: p.name)
def test_fast_path_equals_generic_deserialiser(path: Path) -> None:
    assert path.exists(), f"{path}: the shipped recording (tracked in git) is missing"
    rec = Recording(path)
    n = 0
    for msg in rec.messages():
        if msg.msgtype != LASER_SCAN:
            continue
        fast = scan_from_ros1 if msg.channel.encoding == "ros1" else scan_from_cdr
        assert_identical(fast(msg.data), scan_from_msg(rec.deserialize(msg)))
        n += 1
    assert n > 0


def _cdr(scan: Scan, little_endian: bool) -> bytes:
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    return bytes(ts.serialize_cdr(scan_to_rosbags(scan, ts), LASER_SCAN, little_endian=little_endian))


@pytest.mark.parametrize("little_endian", [True, False])
@pytest.mark.parametrize("frame", ["a", "lidar12", "abc"])
def test_known_scan_both_byte_orders(little_endian: bool, frame: str) -> None:
    """Truth: the written values, rounded to float32 as LaserScan stores them;
    frame names of every length mod 4 exercise the alignment after the string."""
    rng = np.random.default_rng(1)
    truth = Scan(frame, 1234.5, -0.7, -np.deg2rad(0.5), 1.3e-4, 0.1, 0.15, 12.0,
                 rng.uniform(0.2, 11.0, 720), rng.uniform(0, 50, 720).astype(np.float32))
    got = scan_from_cdr(_cdr(truth, little_endian))
    assert got.frame_id == frame and got.stamp == pytest.approx(truth.stamp, abs=1e-9)
    np.testing.assert_array_equal(got.ranges, truth.ranges.astype(np.float32))
    np.testing.assert_array_equal(got.intensities, truth.intensities)
    assert got.angle_increment == np.float32(truth.angle_increment)


def test_damaged_bytes_are_rejected_with_a_reason() -> None:
    scan = Scan("front", 1.0, 0.0, 0.01, 1e-4, 0.1, 0.1, 10.0, np.ones(100))
    good = _cdr(scan, True)
    for bad, why in ((good[:50], "runs past"), (b"\x00\x07" + good[2:], "encapsulation"),
                     (good + b"\0" * 8, "after the end"),
                     (good[:12] + (10 ** 6).to_bytes(4, "little") + good[16:], "frame_id length")):
        with pytest.raises(ScanBytesError, match=why):
            scan_from_cdr(bad)
    count_at = good.index((100).to_bytes(4, "little"), 40)
    huge = good[:count_at] + (0x7FFFFFF0).to_bytes(4, "little") + good[count_at + 4:]
    with pytest.raises(ScanBytesError, match="runs past"):
        scan_from_cdr(huge)
    with pytest.raises(ScanBytesError):
        scan_from_ros1(b"\x01\x02")


def test_written_recording_reads_back_through_the_fast_path(tmp_path: Path) -> None:
    from lidar_driver.recording import read_scans
    scans = [Scan("front", 10.0 + 0.1 * k, 0.0, 0.01, 1e-4, 0.1, 0.1, 10.0, np.full(64, 1.0 + k)) for k in range(5)]
    with RecordingWriter(tmp_path / "bag") as w:
        for s in scans:
            w.write_scan("/front/scan", s)
    got = [s for _, s in read_scans(tmp_path / "bag")]
    assert [s.ranges[0] for s in got] == [1.0 + k for k in range(5)]
