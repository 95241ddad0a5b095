"""Device-side encoding of RPLIDAR measurement packets (the emulator's half of
the protocol).  Pure numpy; the exact inverse of the layouts in
``rplidar_protocol`` (§1.5-1.8 of the protocol notes).

Distances are millimetres (float, ``0``/non-finite = invalid); angles are the
device's clockwise degrees.
"""
from __future__ import annotations

import numpy as np

from lidar_driver.rplidar.protocol import _VBS_BASE, _VBS_LEVEL, _VBS_TARGET, capsule_checksum

_NEAR_Q16 = int(7.5 * 3.1415926535 * (1 << 16) / 180.0)
_FAR_Q16 = int(8 * 3.1415926535 * (1 << 16) / 180)


def _clean_mm(dist_mm: np.ndarray, max_mm: float) -> np.ndarray:
    d = np.asarray(dist_mm, dtype=np.float64)
    return np.where(np.isfinite(d) & (d > 0) & (d <= max_mm), d, 0.0)


def angle_to_q6(angle_deg: np.ndarray) -> np.ndarray:
    """Angles (deg) as the protocol's Q6 fixed point in [0, 360 * 64)."""
    return np.round(np.mod(angle_deg, 360.0) * 64).astype(np.int64) % (360 << 6)


def encode_standard_nodes(angle_deg: np.ndarray, dist_mm: np.ndarray, quality: np.ndarray,
                          start: np.ndarray) -> bytes:
    """0x81 nodes: quality 0..63, angle q6, distance q2 (§1.5)."""
    a = angle_to_q6(angle_deg)
    d = np.round(_clean_mm(dist_mm, 16383.75) * 4).astype(np.int64)
    s = np.asarray(start, dtype=np.int64)
    q = np.clip(np.asarray(quality, dtype=np.int64), 0, 63)
    out = np.empty((a.size, 5), dtype=np.uint8)
    out[:, 0] = (q << 2) | s | ((1 - s) << 1)
    out[:, 1] = ((a << 1) | 1) & 0xFF
    out[:, 2] = a >> 7
    out[:, 3] = d & 0xFF
    out[:, 4] = d >> 8
    return out.tobytes()


def _capsule_header(out: np.ndarray, start_deg: np.ndarray, start_flag: np.ndarray) -> None:
    w = angle_to_q6(start_deg) | (np.asarray(start_flag, dtype=np.int64) << 15)
    out[:, 2] = w & 0xFF
    out[:, 3] = w >> 8
    chk = capsule_checksum(out)
    out[:, 0] = 0xA0 | (chk & 0x0F)
    out[:, 1] = 0x50 | (chk >> 4)


def encode_legacy_capsules(start_deg: np.ndarray, start_flag: np.ndarray, dist_mm: np.ndarray,
                           dtheta_q3: np.ndarray) -> np.ndarray:
    """(m, 32) distances and 6-bit angle compensations -> (m, 84) capsules (§1.6)."""
    m = len(start_deg)
    d = np.round(_clean_mm(dist_mm, 16383)).astype(np.int64).reshape(m, 16, 2)
    dt = np.asarray(dtheta_q3, dtype=np.int64).reshape(m, 16, 2) & 0x3F
    da = (d << 2) | (dt >> 4)
    cab = np.empty((m, 16, 5), dtype=np.uint8)
    cab[:, :, 0] = da[:, :, 0] & 0xFF
    cab[:, :, 1] = da[:, :, 0] >> 8
    cab[:, :, 2] = da[:, :, 1] & 0xFF
    cab[:, :, 3] = da[:, :, 1] >> 8
    cab[:, :, 4] = (dt[:, :, 0] & 0xF) | ((dt[:, :, 1] & 0xF) << 4)
    out = np.zeros((m, 84), dtype=np.uint8)
    out[:, 4:] = cab.reshape(m, 80)
    _capsule_header(out, start_deg, start_flag)
    return out


def encode_dense_capsules(start_deg: np.ndarray, start_flag: np.ndarray, dist_mm: np.ndarray) -> np.ndarray:
    """(m, 40) distances -> (m, 84) dense capsules (§1.7)."""
    m = len(start_deg)
    d = np.round(_clean_mm(dist_mm, 65535)).astype(np.int64).reshape(m, 40)
    out = np.zeros((m, 84), dtype=np.uint8)
    out[:, 4::2] = d & 0xFF
    out[:, 5::2] = d >> 8
    _capsule_header(out, start_deg, start_flag)
    return out


def varbitscale_encode(dist_mm: np.ndarray) -> np.ndarray:
    """mm -> 12-bit scaled value, rounded to the band's step (inverse of §1.8)."""
    d = np.clip(np.round(dist_mm).astype(np.int64), 0, None)
    band = np.searchsorted(-_VBS_TARGET, -d, side="left")
    band = np.clip(band, 0, 4)
    lvl = _VBS_LEVEL[band]
    s = _VBS_BASE[band] + ((d - _VBS_TARGET[band] + ((1 << lvl) >> 1)) >> lvl)
    return np.clip(s, 0, 0xFFF)


def _ultra_fields(dist_mm: np.ndarray, next_first_mm: float) -> tuple[np.ndarray, ...]:
    """(m, 96) distances -> major, predict1, predict2 fields and the distances (mm)
    the SDK will reconstruct from them.  Cabin 31's second prediction refers to
    the major of the *next* capsule's cabin 0, given as ``next_first_mm``."""
    from lidar_driver.rplidar.protocol import varbitscale_decode
    m = dist_mm.shape[0]
    d = _clean_mm(dist_mm, 28656).reshape(m, 32, 3)
    major = varbitscale_encode(d[:, :, 0])
    following = varbitscale_encode(_clean_mm(np.array([next_first_mm]), 28656))
    major2 = np.concatenate((major.ravel()[1:], following)).reshape(m, 32)
    v1, l1 = varbitscale_decode(major)
    v2, l2 = varbitscale_decode(major2)
    borrow = (v1 == 0) & (v2 != 0)
    base1, l1 = np.where(borrow, v2, v1), np.where(borrow, l2, l1)
    p1 = _prediction(d[:, :, 1], base1, l1)
    p2 = _prediction(d[:, :, 2], v2, l2)
    sent = np.stack((v1, _predicted(p1, base1, l1), _predicted(p2, v2, l2)), axis=2).reshape(m, 96)
    return major, p1, p2, sent


def encode_ultra_capsules(start_deg: np.ndarray, start_flag: np.ndarray, dist_mm: np.ndarray,
                          next_first_mm: float = 0.0) -> np.ndarray:
    """(m, 96) distances -> (m, 132) ultra capsules; a prediction that does not
    fit its 10 bits is sent as invalid, as the device does (§1.8)."""
    m = len(start_deg)
    major, p1, p2, _ = _ultra_fields(np.asarray(dist_mm, dtype=np.float64).reshape(m, 96), next_first_mm)
    x3 = major | (p1 << 12) | (p2 << 22)
    out = np.zeros((m, 132), dtype=np.uint8)
    words = out[:, 4:].reshape(m, 32, 4)
    for b in range(4):
        words[:, :, b] = (x3 >> (8 * b)) & 0xFF
    out[:, 4:] = words.reshape(m, 128)
    _capsule_header(out, start_deg, start_flag)
    return out


def ultra_sent_mm(dist_mm: np.ndarray, next_first_mm: float = 0.0) -> np.ndarray:
    """The integer millimetres the SDK reconstructs from ``encode_ultra_capsules``
    of these distances (varbitscale and prediction rounding; 0 = invalid)."""
    d = np.asarray(dist_mm, dtype=np.float64)
    return _ultra_fields(d.reshape(-1, 96), next_first_mm)[3].reshape(d.shape)


def _predicted(p: np.ndarray, base: np.ndarray, lvl: np.ndarray) -> np.ndarray:
    signed = np.where(p & 0x200, p - 0x400, p)
    return np.where(p == 0x1FF, 0, (signed << lvl) + base)


def _prediction(d: np.ndarray, base: np.ndarray, lvl: np.ndarray) -> np.ndarray:
    p = np.round((d - base) / (1 << lvl)).astype(np.int64)
    bad = (d <= 0) | (p < -511) | (p > 510)
    return np.where(bad, 0x1FF, p) & 0x3FF


def ultra_angle_offset_deg(dist_q2: np.ndarray) -> np.ndarray:
    """The angle (deg) the SDK subtracts from an ultra sample whose reconstructed
    distance is ``dist_q2`` (1/4 mm): its integer k2 = 98361 // d and the
    truncation of ``off_q16 * 180 / 3.14159265`` (§1.8)."""
    dq2 = np.asarray(dist_q2, dtype=np.int64)
    k2 = 98361 // np.maximum(dq2, 1)
    far = _FAR_Q16 - (k2 << 6) - (k2 ** 3) // 98304
    off_q16 = np.where(dq2 >= 200, far, _NEAR_Q16)
    return np.trunc(off_q16 * 180 / 3.14159265) / 65536.0
