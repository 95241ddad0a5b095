"""Protocol-exact emulated RPLIDAR device (pure: bytes in, bytes out, time given).

Answers requests as the profile's model does (info, health, sample rate, scan
modes via GET_LIDAR_CONF, accessory-board flag, motor PWM / RPM, ASCII banner
after RESET) and streams a scene in the selected mode's format at the mode's
sample period.  Sample j of a scan is acquired at ``t_start + j*T`` while the
head turns clockwise at the motor speed; a packet is written when its last
sample is done plus the SDK's delay model (filter 1 T, half a sample, the
packet's transmission time at the model's baud rate; reference §1.12).  The
direction each sample is rendered at is the angle the SDK will decode for it
(§1.6-1.8), so the scene's truth is known at the decoded angle.  For ultra
capsules that angle depends on the distance the SDK reconstructs (its
distance-dependent compensation, integer k2), so range and angle are solved
together: a sample whose range and direction cannot agree (a range jump inside
the compensation's reach) is sent invalid, like a triangulation device's mixed
pixel.  Cabin 31's prediction refers to the next capsule's first major, so the
device renders one capsule ahead.
"""
from __future__ import annotations

import math
import struct
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from lidar_driver.rplidar.emulator import encoder as enc
from lidar_driver.rplidar.models import ModelProfile, MotorControl
from lidar_driver.rplidar.protocol import (
    PACKET_SIZE,
    SAMPLES_PER_PACKET,
    SYNC1,
    AnswerType,
    Command,
    ConfType,
    Descriptor,
    DeviceInfo,
    Health,
    SampleRate,
    ScanMode,
)

Scene = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""(angles REP-103 in the sensor frame [rad], times [s]) -> ranges [m], inf = no hit."""

ULTRA_SOLVE_ROUNDS = 6
MIN_BATCH = 8            # packets per encoded batch at least: numpy call overhead dominates below


def _half_step_mm(sent_mm: np.ndarray) -> np.ndarray:
    """Half the varbitscale step at this distance (1, 2, 4, 8, 16 mm bands) + 0.5 mm rounding."""
    step = np.select([sent_mm < 512, sent_mm < 2048, sent_mm < 4096, sent_mm < 16384], [1, 2, 4, 8], 16)
    return step / 2 + 0.5

LEGACY_DTHETA_Q3 = 12   # a constant 1.5 deg compensation, so angle order matches time order


def room_scene(half_x: float = 3.0, half_y: float = 2.0, circles: tuple[tuple[float, float, float], ...] =
               ((1.0, 0.3, 0.06), (1.3, -0.25, 0.06), (-1.5, 1.0, 0.2))) -> Scene:
    """Analytic static scene: a rectangular room centred on the sensor and a few circles."""
    def scene(angles: np.ndarray, times: np.ndarray) -> np.ndarray:
        c, s = np.cos(angles), np.sin(angles)
        with np.errstate(divide="ignore"):
            tx = np.where(np.abs(c) > 1e-12, half_x / np.abs(c), np.inf)
            ty = np.where(np.abs(s) > 1e-12, half_y / np.abs(s), np.inf)
        r = np.minimum(tx, ty)
        for cx, cy, rad in circles:
            b = c * cx + s * cy
            disc = b * b - (cx * cx + cy * cy - rad * rad)
            hit = (disc >= 0) & (b > 0)
            t = b - np.sqrt(np.where(hit, disc, 0.0))
            r = np.where(hit & (t > 0) & (t < r), t, r)
        return r
    return scene


@dataclass
class Truth:
    """What the device measured: acquisition time, clockwise angle, range (inf = none)."""

    time: np.ndarray
    angle_deg: np.ndarray
    range_m: np.ndarray


@dataclass
class Packet:
    """One scan packet on the wire: when it is due, its bytes, its samples' truth."""

    due: float
    data: bytes
    truth: Truth


class EmulatedDevice:
    """One emulated RPLIDAR.  Call :meth:`handle` with bytes the host wrote and
    :meth:`produce` periodically; both return bytes for the host."""

    def __init__(self, profile: ModelProfile, scene: Scene | None = None, epoch: float = 0.0,
                 health: Health = Health(0, 0), serial: bytes = bytes(range(16)),
                 truth_seconds: float = 5.0) -> None:
        self.profile = profile
        self.scene = scene or room_scene()
        self.epoch = epoch
        self.health = health
        self.info = DeviceInfo(profile.model, profile.firmware, profile.hardware, serial)
        self.rpm = float(profile.nominal_rpm)
        self.dtr_asserted = False
        self.mode: ScanMode | None = None
        fastest = min(m.us_per_sample * 1e-6 * SAMPLES_PER_PACKET[AnswerType(m.answer_type)] for m in profile.modes)
        self.truth: deque[Truth] = deque(maxlen=max(8, int(truth_seconds / fastest)))   # one entry per encoded batch
        self.requests: list[int] = []
        self._rx = bytearray()
        self._t_start = 0.0
        self._theta0 = 0.0
        self._next_packet = 0
        self._corrupt = 0

    # -------------------------------------------------------------- requests

    @property
    def spinning(self) -> bool:
        """Whether the motor turns (rpm > 0 and, on a DTR-controlled model, DTR not asserted)."""
        return self.rpm > 0 and not (self.profile.motor == MotorControl.DTR and self.dtr_asserted)

    def set_rpm(self, rpm: float) -> None:
        """Motor speed change mid-stream, from the next unsent sample on: the
        sampling clock runs on, only the angular rate changes."""
        if self.mode is not None:
            t_next = float(self._sample_time(self._next_packet * self._per))
            self._theta0 = float(self._theta(t_next))
            self._t_start = t_next
            self._next_packet = 0
        self.rpm = float(rpm)

    def corrupt_next(self, packets: int) -> None:
        """Fault: the next ``packets`` scan packets go out with a bad checksum / sync."""
        self._corrupt += packets

    def handle(self, data: bytes, now: float) -> bytes:
        """Consume request bytes received at ``now``; the response bytes to send (descriptors, answers)."""
        self._rx += data
        out = bytearray()
        while True:
            i = self._rx.find(bytes((SYNC1,)))
            if i < 0:
                self._rx.clear()
                break
            del self._rx[:i]
            if len(self._rx) < 2:
                break
            cmd = self._rx[1]
            if cmd & 0x80:
                if len(self._rx) < 3 or len(self._rx) < 4 + self._rx[2]:
                    break
                n = self._rx[2]
                pkt = bytes(self._rx[:4 + n])
                del self._rx[:4 + n]
                chk = 0
                for b in pkt[:-1]:
                    chk ^= b
                if chk != pkt[-1]:
                    continue
                out += self._command(cmd, pkt[3:-1], now)
            else:
                del self._rx[:2]
                out += self._command(cmd, b"", now)
        return bytes(out)

    def _command(self, cmd: int, payload: bytes, now: float) -> bytes:
        self.requests.append(cmd)
        if cmd in (Command.STOP, Command.RESET):
            self.mode = None
            if cmd == Command.RESET:
                fw = self.profile.firmware
                return (f"RP LIDAR System.\r\nFirmware Ver {fw >> 8}.{fw & 0xFF:02d} - rc9, "
                        f"HW Ver {self.profile.hardware}\r\nModel: {self.profile.model:02X}\r\n").encode()
            return b""
        if cmd in (Command.SCAN, Command.FORCE_SCAN):
            return self._start(self.profile.modes[0], now)
        if cmd == Command.EXPRESS_SCAN and len(payload) == 5:
            mode_id = payload[0]
            if mode_id == 0:
                mode = next((m for m in self.profile.modes if m.answer_type == AnswerType.CAPSULED), None)
            else:
                mode = self.profile.modes[mode_id] if mode_id < len(self.profile.modes) else None
            return self._start(mode, now) if mode else b""
        if cmd == Command.GET_INFO:
            return self._single(AnswerType.DEVINFO, self.info.encode())
        if cmd == Command.GET_HEALTH:
            return self._single(AnswerType.DEVHEALTH, self.health.encode())
        if cmd == Command.GET_SAMPLERATE:
            std = self.profile.mode_named("Standard")
            assert std is not None, "every profile has a Standard mode"
            exp = self.profile.mode_named("Express") or std
            return self._single(AnswerType.SAMPLE_RATE, SampleRate(int(std.us_per_sample),
                                                                   int(exp.us_per_sample)).encode())
        if cmd == Command.GET_LIDAR_CONF and len(payload) >= 4 and self.profile.conf_commands:
            return self._single(AnswerType.GET_LIDAR_CONF, self._conf(payload))
        if cmd == Command.GET_ACC_BOARD_FLAG:
            flag = int(self.profile.motor == MotorControl.PWM)
            return self._single(AnswerType.ACC_BOARD_FLAG, struct.pack("<I", flag))
        if cmd == Command.SET_MOTOR_PWM and len(payload) == 2 and self.profile.motor == MotorControl.PWM:
            self.rpm = struct.unpack("<H", payload)[0] / self.profile.pwm_per_rpm
            self._anchor(now)
        if cmd == Command.HQ_MOTOR_SPEED_CTRL and len(payload) == 2 and self.profile.motor == MotorControl.RPM:
            self.rpm = float(struct.unpack("<H", payload)[0])
            self._anchor(now)
        return b""

    @staticmethod
    def _single(answer_type: int, body: bytes) -> bytes:
        return Descriptor(len(body), False, answer_type).encode() + body

    def _conf(self, payload: bytes) -> bytes:
        conf = struct.unpack("<I", payload[:4])[0]
        head = payload[:4]
        modes = self.profile.modes
        if conf == ConfType.SCAN_MODE_COUNT:
            return head + struct.pack("<H", len(modes))
        if conf == ConfType.SCAN_MODE_TYPICAL:
            return head + struct.pack("<H", self.profile.typical_mode)
        if len(payload) < 6:
            return head
        mid = struct.unpack("<H", payload[4:6])[0]
        if mid >= len(modes):
            return head
        m = modes[mid]
        if conf == ConfType.SCAN_MODE_US_PER_SAMPLE:
            return head + struct.pack("<I", round(m.us_per_sample * 256))
        if conf == ConfType.SCAN_MODE_MAX_DISTANCE:
            return head + struct.pack("<I", round(m.max_distance_m * 256))
        if conf == ConfType.SCAN_MODE_ANS_TYPE:
            return head + bytes((m.answer_type,))
        if conf == ConfType.SCAN_MODE_NAME:
            return head + m.name.encode() + b"\x00"
        return head

    def _start(self, mode: ScanMode, now: float) -> bytes:
        self.mode = mode
        self._anchor(now)
        size = PACKET_SIZE[AnswerType(mode.answer_type)]
        return Descriptor(size, True, mode.answer_type).encode()

    def _anchor(self, now: float) -> None:
        """Restart the sample schedule at ``now`` (scan start, speed change, stall end)."""
        if self.mode is not None and self._next_packet:
            self._theta0 = float(self._theta(self._sample_time(self._next_packet * self._per)))
        self._t_start = now
        self._next_packet = 0

    # -------------------------------------------------------------- streaming

    @property
    def _streaming(self) -> ScanMode:
        """The scan mode being streamed (asked only while one is)."""
        assert self.mode is not None, "not streaming"
        return self.mode

    @property
    def _per(self) -> int:
        return SAMPLES_PER_PACKET[AnswerType(self._streaming.answer_type)]

    @property
    def period(self) -> float:
        """Sample period (s) of the scan mode being streamed."""
        return self._streaming.us_per_sample * 1e-6

    def _sample_time(self, j: np.ndarray | int) -> np.ndarray:
        return self._t_start + np.asarray(j) * self.period

    def _theta(self, t: np.ndarray | float) -> np.ndarray:
        return self._theta0 + 360.0 * self.rpm / 60.0 * (np.asarray(t) - self._t_start)

    def packet_delay(self) -> float:
        """Delay (s) from a packet's last sample to its arrival: 1.5 sample periods plus its transmission time."""
        size = PACKET_SIZE[AnswerType(self._streaming.answer_type)]
        return 1.5 * self.period + size * 10.0 / self.profile.baudrate

    def skip_to(self, now: float) -> None:
        """Fault 'stall' ends: the samples of the silent interval are never sent."""
        if self.mode is not None:
            self._anchor(now)

    def produce_ahead(self, horizon: float) -> list[Packet]:
        """The packets due within ``horizon`` s of the next one (at least one),
        encoded in one vectorised batch, each with its due time and its samples' truth."""
        if self.mode is None or not self.spinning:
            return []
        first = self._next_packet
        per = self._per
        k = max(1, int(horizon / (per * self.period)), MIN_BATCH if horizon > 0 else 1)
        due = self._sample_time((first + 1 + np.arange(k)) * per - 1) + self.packet_delay()
        self._next_packet = first + k
        data = self._encode(first, first + k)
        tr = self.truth[-1]
        size = len(data) // k
        return [Packet(float(due[i]), data[i * size:(i + 1) * size],
                       Truth(tr.time[i * per:(i + 1) * per], tr.angle_deg[i * per:(i + 1) * per],
                             tr.range_m[i * per:(i + 1) * per]))
                for i in range(k)]

    def produce(self, now: float) -> bytes:
        """The encoded scan packets due by ``now`` (empty when not streaming)."""
        if self.mode is None or not self.spinning:
            return b""
        per = self._per
        due = (now - self.packet_delay() - self._t_start) / self.period + 1
        last = int(math.floor(due / per)) - 1
        if last < self._next_packet:
            return b""
        first = self._next_packet
        last = min(last, first + 2000)
        self._next_packet = last + 1
        data = self._encode(first, last + 1)
        return data

    def _encode(self, p0: int, p1: int) -> bytes:
        t = AnswerType(self._streaming.answer_type)
        per = self._per
        j = np.arange(p0 * per, p1 * per)
        times = self._sample_time(j)
        theta = self._theta(times)
        if t == AnswerType.MEASUREMENT:
            ang = theta
        else:
            ang = self._interpolated(p0, p1)
        if t == AnswerType.CAPSULED:
            ang = ang - LEGACY_DTHETA_Q3 / 8.0
        if t == AnswerType.ULTRA_CAPSULED:
            ang, rng, dist_mm, next_first_mm = self._solve_ultra(p0, p1)
        else:
            rng = self._render(ang, times)
            dist_mm = self._limited_mm(rng)
        turns = np.floor(theta / 360.0)
        prev_turns = np.floor(self._theta(times - self.period) / 360.0)
        start = turns > prev_turns
        m = p1 - p0
        if t == AnswerType.MEASUREMENT:
            q = np.where(dist_mm > 0, 47, 0)
            data = bytearray(enc.encode_standard_nodes(theta, dist_mm, q, start))
            if self._corrupt:
                n = min(self._corrupt, m)
                raw = np.frombuffer(bytes(data), np.uint8).reshape(-1, 5).copy()
                raw[:n, 0] = (raw[:n, 0] & 0xFC) | 0x03
                self._corrupt -= n
                data = bytearray(raw.tobytes())
        else:
            starts = theta[::per]
            flags = np.zeros(m, dtype=bool)
            d = dist_mm.reshape(m, per)
            if t == AnswerType.CAPSULED:
                caps = enc.encode_legacy_capsules(starts, flags, d, np.full((m, per), LEGACY_DTHETA_Q3))
            elif t == AnswerType.ULTRA_CAPSULED:
                caps = enc.encode_ultra_capsules(starts, flags, d, next_first_mm)
            else:
                caps = enc.encode_dense_capsules(starts, flags, d)
            if self._corrupt:
                n = min(self._corrupt, m)
                caps[:n, 10] ^= 0x5A
                self._corrupt -= n
            data = bytearray(caps.tobytes())
        self.truth.append(Truth(times, np.mod(ang, 360.0), np.where(dist_mm > 0, rng, np.inf)))
        return bytes(data)

    def _interpolated(self, p0: int, p1: int) -> np.ndarray:
        """The angle the SDK interpolates for each sample: from this capsule's start
        angle to the next one's, both quantised to 1/64 deg (§1.6)."""
        per = self._per
        starts = self._theta(self._sample_time(np.arange(p0, p1 + 1) * per))
        q = np.round(starts * 64) / 64
        k = np.arange(per) / per
        return (q[:-1, None] + (q[1:] - q[:-1])[:, None] * k[None, :]).ravel()

    def _solve_ultra(self, p0: int, p1: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """Capsules p0..p1-1: angles, scene ranges there (inf = sent invalid) and the
        distances to encode, such that the scene at the SDK's compensated angle is
        the distance the SDK reconstructs (within its rounding); and the first
        major of capsule p1 (rendered ahead)."""
        per = self._per
        raw = self._interpolated(p0, p1 + 1)
        times = self._sample_time(np.arange(p0 * per, (p1 + 1) * per))
        rng = self._render(raw - 7.0, times)
        for k in range(ULTRA_SOLVE_ROUNDS):   # fixed point: the compensation varies slowly with range
            sent = enc.ultra_sent_mm(self._limited_mm(rng))
            again = self._render(raw - enc.ultra_angle_offset_deg(sent * 4), times)
            valid = (sent == 0) | (np.abs(again * 1000.0 - sent) <= _half_step_mm(sent))
            if valid.all() or k == ULTRA_SOLVE_ROUNDS - 1:
                break
            rng = again
        dist_mm = self._limited_mm(np.where(valid, rng, np.inf))
        sent = enc.ultra_sent_mm(dist_mm)
        ang = raw - enc.ultra_angle_offset_deg(sent * 4)
        rng = np.where(sent > 0, self._render(ang, times), np.inf)
        n = (p1 - p0) * per
        return ang[:n], rng[:n], dist_mm[:n], float(dist_mm[n])

    def _limited_mm(self, rng: np.ndarray) -> np.ndarray:
        return np.where(np.isfinite(rng) & (rng <= self._streaming.max_distance_m), rng * 1000.0, 0.0)

    def _render(self, angle_cw_deg: np.ndarray, times: np.ndarray) -> np.ndarray:
        r = self.scene(-np.radians(angle_cw_deg), times - self.epoch)
        return np.asarray(r, dtype=np.float64)
