"""Batched LaserScan decoding (lidar_driver.recording.cdr_batch, used by
read_scans) against the single-message path (scan_cdr.scan_from_cdr, itself
checked bit for bit against rosbags in test_lidar_driver_scan_cdr.py): every
field bit-identical, of the same type; a payload laid out unlike the block's
first one, or damaged, is left to the single path (None)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lidar_driver.recording import DECODE_BLOCK, LASER_SCAN, Recording, read_scans, scan_to_rosbags
from lidar_driver.recording.cdr import ScanBytesError, scan_from_cdr
from lidar_driver.recording.cdr_batch import scans_from_cdr, scans_from_rows
from lidar_driver.scan import Scan

ROOT = Path(__file__).resolve().parents[4]
SHIPPED = ROOT / "data" / "sim" / "triangle_normal"
FIELDS = ("stamp", "angle_min", "angle_increment", "time_increment", "scan_time", "range_min", "range_max")


def assert_identical(a: Scan, b: Scan) -> None:
    assert a.frame_id == b.frame_id
    for name in FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        assert type(x) is type(y) and np.float64(x).tobytes() == np.float64(y).tobytes(), name
    for name in ("ranges", "intensities"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), name


def _cdr(scan: Scan, little_endian: bool = True) -> bytes:
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    return bytes(ts.serialize_cdr(scan_to_rosbags(scan, ts), LASER_SCAN, little_endian=little_endian))


def _single(data: bytes) -> Scan | None:
    try:
        return scan_from_cdr(data)
    except (ScanBytesError, UnicodeDecodeError):
        return None


def test_shipped_recording_batched_equals_single_message_path() -> None:
    assert SHIPPED.exists(), f"{SHIPPED}: the shipped recording (tracked in git) is missing"
    payloads = [m.data for m in Recording(SHIPPED).messages() if m.msgtype == LASER_SCAN]
    assert len(payloads) > DECODE_BLOCK          # read_scans decodes more than one block
    batched = scans_from_cdr(payloads)
    assert all(s is not None for s in batched)   # one layout: nothing left to the single path
    for got, data in zip(batched, payloads):
        assert_identical(got, scan_from_cdr(data))
    via_reader = [s for _, s in read_scans(SHIPPED)]
    assert len(via_reader) == len(payloads)
    for got, data in zip(via_reader, payloads):
        assert_identical(got, scan_from_cdr(data))


def _mixed_block() -> list[bytes]:
    rng = np.random.default_rng(3)

    def scan(frame: str, n: int, k: int) -> Scan:
        return Scan(frame, 1000.0 + 0.1 * k + 1e-9 * k, -0.7, -np.deg2rad(0.5), 1.3e-4, 0.1, 0.15, 12.0,
                    rng.uniform(0.2, 11.0, n), rng.uniform(0, 50, n).astype(np.float32))
    good = [_cdr(scan("lidar1", 360, k)) for k in range(6)]
    count_at = good[0].index((360).to_bytes(4, "little"), 40)
    block = list(good[:2])
    block.append(_cdr(scan("lidar2", 360, 2)))                       # same layout, other frame
    block.append(_cdr(scan("abc", 360, 3)))                          # other frame_id length
    block.append(_cdr(scan("lidar1", 300, 4)))                       # other sample count
    block.append(_cdr(scan("lidar1", 360, 5), little_endian=False))  # other byte order, same length
    block.append(good[2][:count_at] + (0x7FFFFFF0).to_bytes(4, "little") + good[2][count_at + 4:])
    block.append(good[3][:16] + b"\xff\xfe" + good[3][18:])          # frame_id not UTF-8
    block.append(good[4][:60])                                       # cut
    block.append(good[5][:-5] + b"\x07" * 5)                         # same length, tail changed
    block.append(good[5] + b"\0" * 8)                                # bytes after the end
    return block


def test_mixed_block_batched_or_left_to_the_single_path() -> None:
    block = _mixed_block()
    batched = scans_from_cdr(block)
    for k, (got, data) in enumerate(zip(batched, block)):
        want = _single(data)
        if got is not None:
            assert want is not None, k
            assert_identical(got, want)
    decoded = [k for k, s in enumerate(batched) if s is not None]
    assert decoded[:3] == [0, 1, 2] and 3 not in decoded and 4 not in decoded and 6 not in decoded


@pytest.mark.parametrize("first", [0, 6, 7, 8])
def test_any_first_payload(first: int) -> None:
    """The block's layout comes from its first payload; a first one whose
    layout is damaged (a count running past the end, cut) leaves the whole block
    to the single path; one with a bad frame_id only itself."""
    block = _mixed_block()
    block = [block[first]] + block[:first] + block[first + 1:]
    for got, data in zip(scans_from_cdr(block), block):
        if got is not None:
            assert_identical(got, _single(data))
    if first in (6, 8):
        assert all(s is None for s in scans_from_cdr(block))


@pytest.mark.parametrize("gap,misalign", [(0, 0), (31, 3), (9, 1)])
@pytest.mark.parametrize("little_endian", [True, False])
def test_strided_rows_in_place_equal_single_path(gap: int, misalign: int, little_endian: bool) -> None:
    """scans_from_rows on a strided view of payloads lying in one buffer
    (records of a recording: a header of ``gap`` bytes before each, the first
    at an odd offset) gives the single path's scans; so does scans_from_cdr
    on memoryview slices of that buffer."""
    rng = np.random.default_rng(5)
    payloads = [_cdr(Scan("lidar1" if k % 2 else "lidar2", 1000.0 + 0.1 * k + 1e-9 * k, -0.7, -np.deg2rad(0.5),
                          1.3e-4, 0.1, 0.15, 12.0, rng.uniform(0.2, 11.0, 300),
                          rng.uniform(0, 50, 300).astype(np.float32)), little_endian) for k in range(9)]
    payloads[4] = payloads[4][:16] + b"\xff\xfe" + payloads[4][18:]        # frame_id not UTF-8: left alone
    size = len(payloads[0])
    buffer = bytes(misalign) + b"".join(bytes(range(gap)) + p for p in payloads)
    step = gap + size
    rows = np.ndarray((len(payloads), size), np.uint8, buffer, misalign + gap, (step, 1))
    views = [memoryview(buffer)[misalign + gap + k * step:misalign + (k + 1) * step] for k in range(len(payloads))]
    for batched in (scans_from_rows(rows), scans_from_cdr(views)):
        assert [k for k, s in enumerate(batched) if s is None] == [4]
        for got, data in zip(batched, payloads):
            if got is not None:
                assert_identical(got, scan_from_cdr(data))
    assert scans_from_rows(rows[:0]) == []
