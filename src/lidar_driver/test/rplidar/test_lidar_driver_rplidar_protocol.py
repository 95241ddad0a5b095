"""RPLIDAR protocol core against SDK-arithmetic vectors and against pyrplidar.

Every expected value here is either a byte vector worked out from the SDK
rules (reference notes §1.2, §1.5, §1.7) or the output of an independent
decoder (pyrplidar, a line-by-line port of the SDK) on the same bytes; our
decoders are never compared with themselves.  Comparisons are on the SDK's
integers (q14 angle, q2 distance), so the tolerance is zero.
"""
from __future__ import annotations

import numpy as np
import pyrplidar_protocol as pyr
import pytest

from lidar_driver.rplidar import protocol as p
from lidar_driver.rplidar.emulator import encoder as enc
from lidar_driver.rplidar.stream import ScanStreamParser


def test_request_vectors() -> None:
    assert p.encode_request(p.Command.STOP) == bytes.fromhex("A525")
    assert p.express_scan_request(0) == bytes.fromhex("A5 82 05 00 00 00 00 00 22")
    assert [p.express_scan_request(m)[-1] for m in range(1, 6)] == [0x23, 0x20, 0x21, 0x26, 0x27]
    assert p.motor_pwm_request(660) == bytes.fromhex("A5 F0 02 94 02 C1")
    assert p.motor_rpm_request(600) == bytes.fromhex("A5 A8 02 58 02 55")
    assert p.acc_board_flag_request() == bytes.fromhex("A5 FF 04 00 00 00 00 5E")
    assert p.lidar_conf_request(0x70) == bytes.fromhex("A5 84 04 70 00 00 00 55")
    assert p.lidar_conf_request(0x71, 1) == bytes.fromhex("A5 84 06 71 00 00 00 01 00 57")
    assert p.lidar_conf_request(0x7F, 0) == bytes.fromhex("A5 84 06 7F 00 00 00 00 00 58")
    with pytest.raises(ValueError, match="no payload"):
        p.encode_request(p.Command.STOP, b"\x00")


def test_descriptor_and_single_responses() -> None:
    d = p.Descriptor.parse(bytes.fromhex("A5 5A 84 00 00 40 84"))
    assert (d.size, d.loop, d.answer_type) == (132, True, 0x84)
    assert p.Descriptor(20, False, 0x04).encode() == bytes.fromhex("A5 5A 14 00 00 00 04")
    with pytest.raises(ValueError, match="not a response descriptor"):
        p.Descriptor.parse(b"\x00" * 7)
    info = p.DeviceInfo.parse(bytes([0x18, 29, 1, 7]) + bytes(range(16)))
    assert (info.model_name, info.firmware_text, info.hardware) == ("A1M8", "1.29", 7)
    assert info.serial_text == "000102030405060708090A0B0C0D0E0F"
    assert p.DeviceInfo(0x71, 0x0102, 18, bytes(16)).model_name == "S2M1"
    assert p.DeviceInfo(0x41, 0x0101, 18, bytes(16)).model_name == "C1M1"
    h = p.Health.parse(bytes([2, 0x34, 0x12]))   # error code little-endian (§1.4)
    assert (h.status_text, h.error_code) == ("error", 0x1234)


STANDARD_VECTORS = [  # (bytes, angle_deg, dist_mm, quality, start) from §1.5
    ("3D 01 00 A0 0F", 0.0, 1000.0, 15, True),
    ("BE 41 2D 49 13", 90.5, 1234.25, 47, False),
    ("02 FF B3 00 00", 359.984375, 0.0, 0, False),
    ("FE 01 5A FF FF", 180.0, 16383.75, 63, False),
]


def test_standard_node_vectors() -> None:
    raw = np.frombuffer(bytes.fromhex("".join(v[0] for v in STANDARD_VECTORS)), np.uint8).reshape(-1, 5)
    a, d, q, s = p.decode_standard_nodes(raw)
    q6 = np.array([round(v[1] * 64) for v in STANDARD_VECTORS])
    np.testing.assert_array_equal(a, (q6 << 8) // 90)   # SDK q6 -> q14 truncation
    np.testing.assert_array_equal(d, [round(v[2] * 4) for v in STANDARD_VECTORS])
    np.testing.assert_array_equal(q, [v[3] << 2 for v in STANDARD_VECTORS])
    np.testing.assert_array_equal(s, [v[4] for v in STANDARD_VECTORS])
    assert p.standard_node_sync_ok(raw[:, 0], raw[:, 1]).all()
    again = enc.encode_standard_nodes(np.array([v[1] for v in STANDARD_VECTORS]),
                                      np.array([v[2] for v in STANDARD_VECTORS]),
                                      np.array([v[3] for v in STANDARD_VECTORS]),
                                      np.array([v[4] for v in STANDARD_VECTORS]))
    assert again == raw.tobytes()


def _dense_vector() -> tuple[np.ndarray, np.ndarray]:
    """The synthetic dense pair of §1.7 (start 10°, then 12°, distances 1000..1039 mm)."""
    prev = enc.encode_dense_capsules(np.array([10.0]), np.array([False]), np.arange(1000, 1040)[None, :])
    cur = enc.encode_dense_capsules(np.array([12.0]), np.array([False]), np.full((1, 40), 2000))
    return prev, cur


def test_dense_vector() -> None:
    prev, cur = _dense_vector()
    assert prev[0, :6].tobytes() == bytes.fromhex("A2588002E803")
    assert cur[0, :6].tobytes() == bytes.fromhex("A3500003D007")
    (a, d, q, s), keep, _ = p.decode_dense_capsules(np.vstack((prev, cur)), 31, False)
    assert keep.all() and a.size == 40
    assert (a[0], a[1], a[39]) == (1820, 1828, 2173)
    np.testing.assert_array_equal(d, 4 * np.arange(1000, 1040))
    assert (q == 188).all() and not s.any()


def _random_capsules(rng: np.random.Generator, m: int, size: int) -> np.ndarray:
    caps = rng.integers(0, 256, size=(m, size), dtype=np.uint8)
    start = np.cumsum(rng.integers(0, 8 * 64, m)) % (360 * 64)   # includes 360 -> 0 wraps
    caps[:, 2] = start & 0xFF
    caps[:, 3] = start >> 8
    return caps


def _pyr_nodes(cls, caps: np.ndarray) -> list:
    objs = [cls(bytes(c)) for c in caps]
    return [n for a, b in zip(objs, objs[1:]) for n in cls._parse_capsule(a, b)]


@pytest.mark.parametrize("kind", ["legacy", "ultra"])
def test_capsules_match_pyrplidar(kind: str) -> None:
    """Random capsule bodies (all bit patterns: invalid predictions, zero
    distances, sign bits, wraps) decode to the same integers as pyrplidar."""
    rng = np.random.default_rng(3)
    size, cls, dec = ((84, pyr.PyRPlidarScanCapsule, p.decode_legacy_capsules) if kind == "legacy"
                      else (132, pyr.PyRPlidarScanUltraCapsule, p.decode_ultra_capsules))
    caps = _random_capsules(rng, 150, size)
    a, d, q, s = dec(caps)
    ref = _pyr_nodes(cls, caps)
    np.testing.assert_array_equal(a, [n.angle_z_q14 for n in ref])
    np.testing.assert_array_equal(d, [n.dist_mm_q2 for n in ref])
    np.testing.assert_array_equal(q, [n.quality for n in ref])
    np.testing.assert_array_equal(s, [n.start_flag == 1 for n in ref])
    assert s.any(), "the random run must cross 360 deg at least once"


def test_dense_sync_edge_detect_across_wrap() -> None:
    """Dense sync per the SDK: level = next angle within 2 increments past 360,
    then s_k = level_k & !s_{k-1} (checked here against a scalar transliteration)."""
    rng = np.random.default_rng(5)
    caps = _random_capsules(rng, 250, 84)
    (a, d, q, s), keep, last = p.decode_dense_capsules(caps, 31, True)
    exp, last_ref = [], True
    start_q8 = p.capsule_start_q6(caps) << 2
    for i in range(len(caps) - 1):
        diff = start_q8[i + 1] - start_q8[i] + (360 << 8 if start_q8[i] > start_q8[i + 1] else 0)
        if diff > (((360 * 100 * 40) // (1000000 // 31)) << 8):
            continue
        inc = (diff << 8) // 40
        raw = start_q8[i] << 8
        for _ in range(40):
            lvl = ((raw + inc) % (360 << 16)) < (inc << 1)
            sync = (lvl ^ last_ref) & lvl
            exp.append(sync)
            last_ref = sync
            raw += inc
    np.testing.assert_array_equal(s, exp)
    assert last == last_ref and any(exp)


def test_varbitscale_roundtrip() -> None:
    d = np.array([0, 1, 511, 512, 513, 2047, 2048, 4096, 16384, 28656])
    v, lvl = p.varbitscale_decode(enc.varbitscale_encode(d))
    # rounding to the band's step 2**lvl: error at most half a step
    assert (np.abs(v - d) <= (1 << lvl) // 2).all()


def _stream(kind: str, turns: float = 2.0) -> tuple[bytes, int]:
    rng = np.random.default_rng(11)
    if kind == "standard":
        n = 400
        ang = np.arange(n) * 360.0 / 200
        body = enc.encode_standard_nodes(ang, rng.uniform(100, 5000, n), np.full(n, 20),
                                         np.mod(np.arange(n), 200) == 0)
        return p.Descriptor(5, True, 0x81).encode() + body, n
    per, size = {"legacy": (32, 84), "ultra": (96, 132), "dense": (40, 84)}[kind]
    m = 30
    start = np.arange(m) * 360.0 * turns / m
    dist = rng.uniform(600, 3000, (m, per))
    if kind == "legacy":
        caps = enc.encode_legacy_capsules(start, np.zeros(m, bool), dist, rng.integers(0, 64, (m, per)))
        t = 0x82
    elif kind == "ultra":
        caps = enc.encode_ultra_capsules(start, np.zeros(m, bool), dist)
        t = 0x84
    else:
        caps = enc.encode_dense_capsules(start, np.zeros(m, bool), dist)
        t = 0x85
    return p.Descriptor(size, True, t).encode() + caps.tobytes(), (m - 1) * per


@pytest.mark.parametrize("kind", ["standard", "legacy", "ultra", "dense"])
def test_parser_chunking_invariant(kind: str) -> None:
    """Feeding byte by byte, in odd chunks or at once gives the same samples."""
    data, n = _stream(kind)
    whole = ScanStreamParser(sample_duration_us=100).feed(data, 1.0)
    assert whole.size == n
    for chunk in (1, 37, 500):
        parser = ScanStreamParser(sample_duration_us=100)
        parts = [parser.feed(data[i:i + chunk], float(i)) for i in range(0, len(data), chunk)]
        got = p.Samples.concat(parts)
        np.testing.assert_array_equal(got.angle_q14, whole.angle_q14)
        np.testing.assert_array_equal(got.dist_q2, whole.dist_q2)
        assert parser.counters.discarded_bytes == 0


@pytest.mark.parametrize("kind", ["standard", "legacy", "ultra", "dense"])
def test_parser_resyncs_after_garbage_and_counts(kind: str) -> None:
    data, n = _stream(kind)
    d0 = 7 + (5 if kind == "standard" else {"ultra": 132}.get(kind, 84)) * 5
    garbage = b"RP LIDAR System.\r\nFirmware Ver 1.29\x00\xff"
    corrupt = bytearray(garbage + data[:d0] + b"\x13\x37\x00" + data[d0:])
    parser = ScanStreamParser(sample_duration_us=100)
    got = parser.feed(bytes(corrupt), 0.0)
    c = parser.counters
    assert c.discarded_bytes >= len(garbage) + 3
    # garbage between packets costs nothing; at worst the packets around it are lost
    per = {"standard": 1, "legacy": 32, "ultra": 96, "dense": 40}[kind]
    assert n - 3 * per <= got.size <= n
    # a flipped body byte fails the checksum and drops that capsule and its predecessor
    if kind != "standard":
        bad = bytearray(data)
        bad[7 + 84 * 3 + 10] ^= 0x55
        parser = ScanStreamParser(sample_duration_us=100)
        got = parser.feed(bytes(bad), 0.0)
        assert parser.counters.checksum_failures == 1
        # lost: the bad capsule's samples and its predecessor's (which needed it to interpolate)
        assert got.size == n - 2 * per


def test_parser_never_raises_on_noise() -> None:
    rng = np.random.default_rng(1)
    for t in (0x81, 0x82, 0x84, 0x85):
        parser = ScanStreamParser(answer_type=t, expect_descriptor=False, sample_duration_us=100)
        for _ in range(20):
            parser.feed(rng.integers(0, 256, 997, dtype=np.uint8).tobytes(), 0.0)
        assert parser.counters.discarded_bytes > 0
