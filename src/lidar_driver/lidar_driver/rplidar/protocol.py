"""RPLIDAR serial protocol, byte-exact with the Slamtec SDK (v2.1.0) arithmetic.

Pure module (numpy only).  Reference: ``shared/reference/rplidar-protocol.md``
§1.2-1.8: request packets and checksums, response descriptors, single-response
payloads, and vectorised decoders for the four measurement formats

* 0x81 standard nodes (5 B, one sample),
* 0x82 legacy express capsules (84 B, 32 samples),
* 0x84 ultra capsules (132 B, 96 samples),
* 0x85 dense capsules (84 B, 40 samples).

Decoders return :class:`Samples` in the SDK's "HQ node" integers
(``angle_z_q14``: 90/16384 deg, clockwise; ``dist_mm_q2``: 1/4 mm, 0 = invalid),
so that they can be compared bit for bit with the SDK and with pyrplidar.
Capsule formats interpolate angles between a capsule and its successor, so the
samples of capsule i are produced when capsule i+1 has arrived (§1.6).
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

SYNC1 = 0xA5
SYNC2 = 0x5A
DESCRIPTOR_SIZE = 7
FULL_TURN_Q6 = 360 << 6
FULL_TURN_Q16 = 360 << 16
QUALITY_CAPSULE = 0x2F << 2


class Command(IntEnum):
    """Request codes (``sl_lidar_cmd.h``); codes >= 0x80 carry a payload."""

    STOP = 0x25
    RESET = 0x40
    SCAN = 0x20
    FORCE_SCAN = 0x21
    EXPRESS_SCAN = 0x82
    GET_INFO = 0x50
    GET_HEALTH = 0x52
    GET_SAMPLERATE = 0x59
    GET_LIDAR_CONF = 0x84
    SET_LIDAR_CONF = 0x85
    HQ_MOTOR_SPEED_CTRL = 0xA8
    SET_MOTOR_PWM = 0xF0
    GET_ACC_BOARD_FLAG = 0xFF


class AnswerType(IntEnum):
    """Response data types (descriptor byte 6)."""

    DEVINFO = 0x04
    DEVHEALTH = 0x06
    SAMPLE_RATE = 0x15
    GET_LIDAR_CONF = 0x20
    SET_LIDAR_CONF = 0x21
    MEASUREMENT = 0x81
    CAPSULED = 0x82
    HQ = 0x83
    ULTRA_CAPSULED = 0x84
    DENSE_CAPSULED = 0x85
    ACC_BOARD_FLAG = 0xFF


class ConfType(IntEnum):
    """GET_LIDAR_CONF entry types (§1.4)."""

    SCAN_MODE_COUNT = 0x70
    SCAN_MODE_US_PER_SAMPLE = 0x71
    SCAN_MODE_MAX_DISTANCE = 0x74
    SCAN_MODE_ANS_TYPE = 0x75
    SCAN_MODE_TYPICAL = 0x7C
    SCAN_MODE_NAME = 0x7F


PACKET_SIZE = {AnswerType.MEASUREMENT: 5, AnswerType.CAPSULED: 84,
               AnswerType.ULTRA_CAPSULED: 132, AnswerType.DENSE_CAPSULED: 84}
SAMPLES_PER_PACKET = {AnswerType.MEASUREMENT: 1, AnswerType.CAPSULED: 32,
                      AnswerType.ULTRA_CAPSULED: 96, AnswerType.DENSE_CAPSULED: 40}


# ---------------------------------------------------------------- requests

def encode_request(cmd: int, payload: bytes = b"") -> bytes:
    """``A5 cmd [size payload checksum]``; the bracket iff ``cmd & 0x80`` (§1.2)."""
    if not cmd & 0x80:
        if payload:
            raise ValueError(f"command 0x{cmd:02X} takes no payload")
        return bytes((SYNC1, cmd))
    body = bytes((SYNC1, cmd, len(payload))) + payload
    checksum = 0
    for b in body:
        checksum ^= b
    return body + bytes((checksum,))


def express_scan_request(mode_id: int, working_flags: int = 0) -> bytes:
    """EXPRESS_SCAN request for scan mode ``mode_id``."""
    return encode_request(Command.EXPRESS_SCAN, struct.pack("<BHH", mode_id, working_flags, 0))


def lidar_conf_request(conf_type: int, mode_id: int | None = None) -> bytes:
    """GET_LIDAR_CONF request of ``conf_type`` (for scan mode ``mode_id`` where the type needs one)."""
    payload = struct.pack("<I", conf_type)
    if mode_id is not None:
        payload += struct.pack("<H", mode_id)
    return encode_request(Command.GET_LIDAR_CONF, payload)


def motor_pwm_request(pwm: int) -> bytes:
    """SET_MOTOR_PWM request (A2/A3 accessory board; 0 stops the motor)."""
    return encode_request(Command.SET_MOTOR_PWM, struct.pack("<H", pwm))


def motor_rpm_request(rpm: int) -> bytes:
    """HQ_MOTOR_SPEED_CTRL request (S/T/M series; 0 stops the motor)."""
    return encode_request(Command.HQ_MOTOR_SPEED_CTRL, struct.pack("<H", rpm))


def acc_board_flag_request() -> bytes:
    """GET_ACC_BOARD_FLAG request (whether the accessory board controls the motor)."""
    return encode_request(Command.GET_ACC_BOARD_FLAG, struct.pack("<I", 0))


# ---------------------------------------------------------------- descriptors

@dataclass(frozen=True)
class Descriptor:
    """``A5 5A | u32 size_q30_subtype | u8 type`` (§1.3)."""

    size: int
    loop: bool
    answer_type: int

    def encode(self) -> bytes:
        """The 7-byte response descriptor (A5 5A, 30-bit size, 2-bit mode, answer type)."""
        return bytes((SYNC1, SYNC2)) + struct.pack(
            "<IB", (self.size & 0x3FFFFFFF) | (int(self.loop) << 30), self.answer_type)

    @classmethod
    def parse(cls, raw: bytes) -> Descriptor:
        """A response descriptor from its 7 bytes; ValueError if they are not one."""
        if len(raw) != DESCRIPTOR_SIZE or raw[0] != SYNC1 or raw[1] != SYNC2:
            raise ValueError(f"not a response descriptor: {raw.hex(' ')}")
        v, t = struct.unpack("<IB", raw[2:7])
        return cls(v & 0x3FFFFFFF, (v >> 30) == 1, t)


# ---------------------------------------------------------------- single responses

@dataclass(frozen=True)
class DeviceInfo:
    """GET_INFO answer: model, firmware and hardware versions, serial number."""
    model: int
    firmware: int
    hardware: int
    serial: bytes

    @property
    def major(self) -> int:
        """Model series (high nibble of the model id: 1 = A1, 2 = A2, ...)."""
        return self.model >> 4

    @property
    def firmware_text(self) -> str:
        """Firmware version as ``major.minor``."""
        return f"{self.firmware >> 8}.{self.firmware & 0xFF:02d}"

    @property
    def serial_text(self) -> str:
        """Serial number as upper-case hex."""
        return self.serial.hex().upper()

    @property
    def model_name(self) -> str:
        """SDK naming (``sl_lidar_driver.cpp`` L1394ff)."""
        major, minor = self.model >> 4, self.model & 0xF
        if 1 <= major <= 3:
            return f"A{major}M{minor}"
        if major == 4:
            return f"C{major - 3}M{minor}"
        if 6 <= major <= 8:
            return f"S{major - 5}M{minor}"
        if 9 <= major <= 11:
            return f"T{major - 8}M{minor}"
        return f"M{major - 11}M{minor}" if major >= 12 else f"model 0x{self.model:02X}"

    def encode(self) -> bytes:
        """The 20-byte GET_INFO answer payload."""
        return struct.pack("<BHB16s", self.model, self.firmware, self.hardware, self.serial)

    @classmethod
    def parse(cls, raw: bytes) -> DeviceInfo:
        """DeviceInfo from its 20-byte answer payload."""
        model, fw, hw, serial = struct.unpack("<BHB16s", raw)
        return cls(model, fw, hw, serial)


@dataclass(frozen=True)
class Health:
    """GET_HEALTH answer: status (0 good, 1 warning, 2 error) and error code."""
    status: int
    error_code: int

    NAMES = ("good", "warning", "error")

    @property
    def status_text(self) -> str:
        """The status as a word (good, warning, error)."""
        return self.NAMES[self.status] if self.status < 3 else f"unknown ({self.status})"

    def encode(self) -> bytes:
        """The 3-byte GET_HEALTH answer payload."""
        return struct.pack("<BH", self.status, self.error_code)

    @classmethod
    def parse(cls, raw: bytes) -> Health:
        """Health from its 3-byte answer payload."""
        return cls(*struct.unpack("<BH", raw))


@dataclass(frozen=True)
class SampleRate:
    """GET_SAMPLERATE answer: sample periods (us) of the standard and express scans."""
    standard_us: int
    express_us: int

    def encode(self) -> bytes:
        """The 4-byte GET_SAMPLERATE answer payload."""
        return struct.pack("<HH", self.standard_us, self.express_us)

    @classmethod
    def parse(cls, raw: bytes) -> SampleRate:
        """SampleRate from its 4-byte answer payload."""
        return cls(*struct.unpack("<HH", raw))


@dataclass(frozen=True)
class ScanMode:
    """One device-reported scan mode (GET_LIDAR_CONF per-mode entries)."""

    mode_id: int
    name: str
    us_per_sample: float
    max_distance_m: float
    answer_type: int


def parse_conf_answer(raw: bytes, conf_type: int) -> bytes:
    """Strip and check the echoed ``u32 type`` of a GET_LIDAR_CONF answer."""
    if len(raw) < 4:
        raise ValueError(f"lidar conf answer too short ({len(raw)} B)")
    echoed = struct.unpack("<I", raw[:4])[0]
    if echoed != conf_type:
        raise ValueError(f"lidar conf answer for type 0x{echoed:X}, asked 0x{conf_type:X}")
    return raw[4:]


# ---------------------------------------------------------------- samples

@dataclass
class Samples:
    """Decoded samples in SDK HQ-node integers, in acquisition order.

    ``rx_time`` is the receive time of the packet the samples belong to and
    ``index_in_packet`` their position in it: together they give the
    acquisition time (SDK delay model, §1.12)."""

    angle_q14: np.ndarray
    dist_q2: np.ndarray
    quality: np.ndarray
    start: np.ndarray
    rx_time: np.ndarray
    index_in_packet: np.ndarray

    @classmethod
    def empty(cls) -> Samples:
        """No samples."""
        z = np.zeros(0, dtype=np.int64)
        return cls(z, z, z, np.zeros(0, dtype=bool), np.zeros(0), z)

    @classmethod
    def concat(cls, parts: list[Samples]) -> Samples:
        """The samples of ``parts`` one after the other."""
        parts = [p for p in parts if p.size]
        if not parts:
            return cls.empty()
        if len(parts) == 1:
            return parts[0]
        return cls(*(np.concatenate([getattr(p, f) for p in parts]) for f in
                     ("angle_q14", "dist_q2", "quality", "start", "rx_time", "index_in_packet")))

    @property
    def size(self) -> int:
        """Number of samples."""
        return int(self.angle_q14.shape[0])

    def angles_deg(self) -> np.ndarray:
        """Clockwise device angle in degrees."""
        return self.angle_q14 * (90.0 / 16384.0)

    def distances_m(self) -> np.ndarray:
        """Distance in metres; ``inf`` where the device reports 0 (invalid)."""
        with np.errstate(divide="ignore"):
            return np.where(self.dist_q2 > 0, self.dist_q2 / 4000.0, np.inf)


def _q6_to_q14(angle_q6: np.ndarray) -> np.ndarray:
    return (angle_q6 << 8) // 90


def _wrap_q6(angle_q6: np.ndarray) -> np.ndarray:
    angle_q6 = np.where(angle_q6 < 0, angle_q6 + FULL_TURN_Q6, angle_q6)
    return np.where(angle_q6 >= FULL_TURN_Q6, angle_q6 - FULL_TURN_Q6, angle_q6)


# ---------------------------------------------------------------- 0x81

def standard_node_sync_ok(b0: np.ndarray, b1: np.ndarray) -> np.ndarray:
    """SDK resync test: S != S-bar in byte 0, check bit C = 1 in byte 1 (§1.5)."""
    return ((((b0 >> 1) ^ b0) & 1) == 1) & ((b1 & 1) == 1)


def decode_standard_nodes(raw: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(n, 5) uint8 nodes -> (angle_q14, dist_q2, quality, start) (§1.5)."""
    r = raw.astype(np.int64)
    angle_q6 = (r[:, 1] | (r[:, 2] << 8)) >> 1
    dist_q2 = r[:, 3] | (r[:, 4] << 8)
    quality = (r[:, 0] >> 2) << 2
    return _q6_to_q14(angle_q6), dist_q2, quality, (r[:, 0] & 1).astype(bool)


# ---------------------------------------------------------------- capsule headers

def capsule_start_q6(caps: np.ndarray) -> np.ndarray:
    """Start angle (Q6) of each capsule (bytes 2-3, 15 bits)."""
    return (caps[:, 2].astype(np.int64) | (caps[:, 3].astype(np.int64) << 8)) & 0x7FFF


def capsule_start_flag(caps: np.ndarray) -> np.ndarray:
    """Start-of-scan flag of each capsule (bit 15 of bytes 2-3)."""
    return (caps[:, 3] & 0x80) != 0


def capsule_sync_ok(b0: np.ndarray, b1: np.ndarray) -> np.ndarray:
    """Whether the two sync nibbles (0xA, 0x5) of each capsule's first two bytes are right."""
    return ((b0 >> 4) == 0xA) & ((b1 >> 4) == 0x5)


def capsule_checksum(caps: np.ndarray) -> np.ndarray:
    """XOR of bytes 2..end of every capsule."""
    return np.bitwise_xor.reduce(caps[:, 2:], axis=1)


def capsule_checksum_ok(caps: np.ndarray) -> np.ndarray:
    """Whether each capsule's stored checksum (low nibbles of bytes 0-1) matches its payload."""
    stored = (caps[:, 0] & 0x0F) | ((caps[:, 1] & 0x0F) << 4)
    return capsule_checksum(caps) == stored


def _angle_increments(caps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """prev_q8 and diff_q8 for the m-1 consecutive pairs of an (m, L) run (§1.6)."""
    start_q8 = capsule_start_q6(caps) << 2
    prev_q8, cur_q8 = start_q8[:-1], start_q8[1:]
    diff_q8 = cur_q8 - prev_q8
    diff_q8 = np.where(prev_q8 > cur_q8, diff_q8 + (360 << 8), diff_q8)
    return prev_q8, diff_q8


def _interpolated(prev_q8: np.ndarray, inc_q16: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """raw_q16 angle of each of the n samples per pair, and the next one."""
    k = np.arange(n, dtype=np.int64)
    raw_q16 = (prev_q8 << 8)[:, None] + inc_q16[:, None] * k[None, :]
    return raw_q16, raw_q16 + inc_q16[:, None]


# ---------------------------------------------------------------- 0x82

def decode_legacy_capsules(caps: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Run of m consecutive (m, 84) legacy capsules -> samples of the first m-1 (§1.6)."""
    prev_q8, diff_q8 = _angle_increments(caps)
    inc_q16 = diff_q8 << 3
    cab = caps[:-1, 4:].reshape(-1, 16, 5).astype(np.int64)
    da1 = cab[:, :, 0] | (cab[:, :, 1] << 8)
    da2 = cab[:, :, 2] | (cab[:, :, 3] << 8)
    off = cab[:, :, 4]
    dist = np.stack((da1 & 0xFFFC, da2 & 0xFFFC), axis=2).reshape(-1, 32)
    dtheta = np.stack(((off & 0x0F) | ((da1 & 0x3) << 4),
                       (off >> 4) | ((da2 & 0x3) << 4)), axis=2).reshape(-1, 32)
    raw_q16, nxt = _interpolated(prev_q8, inc_q16, 32)
    angle_q6 = _wrap_q6((raw_q16 - (dtheta << 13)) >> 10)
    sync = (nxt % FULL_TURN_Q16) < inc_q16[:, None]
    quality = np.where(dist != 0, QUALITY_CAPSULE, 0)
    return _q6_to_q14(angle_q6).ravel(), dist.ravel(), quality.ravel(), sync.ravel()


# ---------------------------------------------------------------- 0x84

_VBS_BASE = np.array([3328, 1792, 1280, 512, 0], dtype=np.int64)
_VBS_LEVEL = np.array([4, 3, 2, 1, 0], dtype=np.int64)
_VBS_TARGET = np.array([16384, 4096, 2048, 512, 0], dtype=np.int64)
_ULTRA_OFFSET_NEAR_Q16 = int(7.5 * 3.1415926535 * (1 << 16) / 180.0)
_ULTRA_OFFSET_FAR_Q16 = int(8 * 3.1415926535 * (1 << 16) / 180)


def varbitscale_decode(scaled: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """12-bit variable-bit-scale distance -> (mm value, scale level) (§1.8)."""
    band = np.searchsorted(-_VBS_BASE, -scaled, side="left")
    band = np.clip(band, 0, 4)
    level = _VBS_LEVEL[band]
    return _VBS_TARGET[band] + ((scaled - _VBS_BASE[band]) << level), level


def _sign_extend10(v: np.ndarray) -> np.ndarray:
    return np.where(v & 0x200, v - 0x400, v)


def decode_ultra_capsules(caps: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Run of m consecutive (m, 132) ultra capsules -> samples of the first m-1 (§1.8)."""
    prev_q8, diff_q8 = _angle_increments(caps)
    inc_q16 = (diff_q8 << 3) // 3
    words = caps[:, 4:].reshape(-1, 32, 4).astype(np.int64)
    x3 = words[:, :, 0] | (words[:, :, 1] << 8) | (words[:, :, 2] << 16) | (words[:, :, 3] << 24)
    major_all = x3 & 0xFFF
    major = major_all[:-1]
    major2 = np.concatenate((major_all[:-1, 1:], major_all[1:, :1]), axis=1)
    p1 = _sign_extend10((x3[:-1] >> 12) & 0x3FF)
    p2 = _sign_extend10((x3[:-1] >> 22) & 0x3FF)
    d_major, lvl1 = varbitscale_decode(major)
    d_major2, lvl2 = varbitscale_decode(major2)
    borrow = (d_major == 0) & (d_major2 != 0)
    base1 = np.where(borrow, d_major2, d_major)
    lvl1 = np.where(borrow, lvl2, lvl1)
    invalid1 = (p1 == 0x1FF) | (p1 == -512)
    invalid2 = (p2 == 0x1FF) | (p2 == -512)
    d1 = np.where(invalid1, 0, (((p1 << lvl1) + base1) << 2) & 0xFFFFFFFF)
    d2 = np.where(invalid2, 0, (((p2 << lvl2) + d_major2) << 2) & 0xFFFFFFFF)
    dist = np.stack((d_major << 2, d1, d2), axis=2).reshape(-1, 96)
    raw_q16, nxt = _interpolated(prev_q8, inc_q16, 96)
    sync = (nxt % FULL_TURN_Q16) < inc_q16[:, None]
    k2 = 98361 // np.maximum(dist, 1)
    offset_q16 = np.where(dist >= 200, _ULTRA_OFFSET_FAR_Q16 - (k2 << 6) - (k2 ** 3) // 98304,
                          _ULTRA_OFFSET_NEAR_Q16)
    offset_q6_q16 = np.trunc((offset_q16 * 180).astype(np.float64) / 3.14159265).astype(np.int64)
    angle_q6 = _wrap_q6((raw_q16 - offset_q6_q16) >> 10)
    quality = np.where(dist != 0, QUALITY_CAPSULE, 0)
    return _q6_to_q14(angle_q6).ravel(), dist.ravel(), quality.ravel(), sync.ravel()


# ---------------------------------------------------------------- 0x85

def decode_dense_capsules(caps: np.ndarray, sample_duration_us: int, last_sync: bool
                          ) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray, bool]:
    """Run of m consecutive (m, 84) dense capsules -> samples of the first m-1 (§1.7).

    Pairs whose angle step implies > 100 Hz rotation are skipped, as in the SDK;
    returns the samples, the mask of decoded pairs and the sync state to carry."""
    prev_q8, diff_q8 = _angle_increments(caps)
    max_diff_q8 = ((360 * 100 * 40) // (1000000 // max(int(sample_duration_us), 1))) << 8
    keep = diff_q8 <= max_diff_q8
    prev_q8, diff_q8 = prev_q8[keep], diff_q8[keep]
    inc_q16 = (diff_q8 << 8) // 40
    d = caps[:-1][keep, 4:].reshape(-1, 40, 2).astype(np.int64)
    dist = (d[:, :, 0] | (d[:, :, 1] << 8)) << 2
    raw_q16, nxt = _interpolated(prev_q8, inc_q16, 40)
    angle_q6 = _wrap_q6(raw_q16 >> 10)
    level = ((nxt % FULL_TURN_Q16) < (inc_q16[:, None] << 1)).ravel()
    # edge detect: sync_k = level_k & !sync_{k-1}; a run of levels gives 1,0,1,0...
    sync = _edge_detect(level, last_sync)
    carry = bool(sync[-1]) if sync.size else last_sync
    quality = np.where(dist != 0, QUALITY_CAPSULE, 0)
    return (_q6_to_q14(angle_q6).ravel(), dist.ravel(), quality.ravel(), sync), keep, carry


def _edge_detect(level: np.ndarray, last: bool) -> np.ndarray:
    """``s_k = level_k & !s_{k-1}`` (the SDK's ``(sync ^ last) & sync``), vectorised:
    inside a run of true levels the output alternates, starting with 1 unless the
    sample before the run was itself a sync."""
    n = level.size
    if n == 0:
        return level.astype(bool)
    lv = level.astype(bool)
    idx = np.arange(n)
    run_start = lv & ~np.concatenate(([False], lv[:-1]))
    start_idx = np.maximum.accumulate(np.where(run_start, idx, -1))
    pos = idx - start_idx
    first_blocked = np.zeros(n, dtype=bool)
    if last and lv[0]:
        first_blocked[start_idx == 0] = True
    out = lv & (((pos % 2) == 0) ^ first_blocked)
    return out
