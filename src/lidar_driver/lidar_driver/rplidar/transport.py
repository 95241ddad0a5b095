"""RPLIDAR over pyserial: the start-up handshake and a self-healing read loop.

No rclpy here.  :class:`RplidarClient` speaks request/response over an open
port (stop, flush, info + health with retries, reset on a health error, mode
enumeration, motor per model, start scan).  :class:`RplidarSupervisor` owns a
read thread that opens the port (``serial_for_url``: device paths, by-path
links, ptys and ``loop://``), streams scans to a callback, and on a serial
error, a silent device (data watchdog) or a garbage flood (error budget)
closes, backs off and reopens by itself.
"""
from __future__ import annotations

import dataclasses
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TypeVar

import serial

from lidar_driver.rplidar import protocol as proto
from lidar_driver.rplidar.models import (
    KNOWN_BAUDRATES,
    LEGACY_TYPICAL,
    MotorControl,
    legacy_modes,
    motor_control,
    native_baudrate,
    supports_conf_commands,
)
from lidar_driver.rplidar.protocol import AnswerType, Command, ConfType, Descriptor, DeviceInfo, Health, ScanMode
from lidar_driver.rplidar.scan_assembly import AssemblerConfig, ScanAssembler
from lidar_driver.rplidar.stream import ScanStreamParser
from lidar_driver.scan import Scan

_T = TypeVar("_T")

PROCESS_PERIOD = 0.01  # s: reads are stamped one by one, decoded together at most this often
PROBE_TIMEOUT = 0.15   # s for one GET_INFO while auto-detecting the baud rate (answer: 27 B, < 3 ms)


NATIVE_RATES_TEXT = "A1/A2 115200, A3 256000, C1 460800, S2/S3 1000000"
WARN_EVERY = 10.0      # s between repeated warnings about the same connection failure


class DeviceError(RuntimeError):
    """The device did not answer as the protocol says (timeout, bad answer)."""


class RplidarClient:
    """Request/response on an open pyserial port (reference §1.2-1.4, §2.3 fixed)."""

    def __init__(self, port: serial.SerialBase, timeout: float = 0.5,
                 log: Callable[[str], None] = lambda m: None) -> None:
        self.port = port
        self.timeout = timeout
        self.log = log
        self.motor: MotorControl = MotorControl.DTR
        self.legacy = False   # firmware without GET_LIDAR_CONF: EXPRESS takes working mode 0

    def write(self, data: bytes) -> None:
        """Write ``data`` to the port and flush it."""
        self.port.write(data)
        self.port.flush()

    def stop(self) -> None:
        """Send STOP and drop whatever the device still sends."""
        self.write(proto.encode_request(Command.STOP))
        time.sleep(0.02)
        self.port.reset_input_buffer()

    def request(self, req: bytes, answer_type: int, timeout: float | None = None) -> bytes:
        """Send ``req`` and return the payload of the single response of ``answer_type``;
        bytes before the descriptor (banners, scan leftovers) are skipped."""
        self.write(req)
        deadline = time.monotonic() + (timeout or self.timeout)
        buf = bytearray()
        while time.monotonic() < deadline:
            buf += self.port.read(max(1, self.port.in_waiting))
            i = buf.find(bytes((proto.SYNC1, proto.SYNC2)))
            while i >= 0 and len(buf) >= i + proto.DESCRIPTOR_SIZE:
                d = Descriptor.parse(bytes(buf[i:i + proto.DESCRIPTOR_SIZE]))
                if d.answer_type == answer_type and not d.loop and d.size < 4096:
                    body = i + proto.DESCRIPTOR_SIZE
                    while len(buf) < body + d.size and time.monotonic() < deadline:
                        buf += self.port.read(body + d.size - len(buf))
                    if len(buf) >= body + d.size:
                        return bytes(buf[body:body + d.size])
                    break
                i = buf.find(bytes((proto.SYNC1, proto.SYNC2)), i + 1)
        raise DeviceError(f"no answer of type 0x{answer_type:02X} to request {req[:2].hex(' ')} "
                          f"within {timeout or self.timeout:.2f} s")

    def retry(self, fn: Callable[[], _T], tries: int = 3) -> _T:
        """``fn()``, retried up to ``tries`` times on a timeout or a bad answer (STOP between tries)."""
        for k in range(tries):
            try:
                return fn()
            except DeviceError:
                if k == tries - 1:
                    raise
                self.stop()
        raise AssertionError("unreachable")

    def info(self) -> DeviceInfo:
        """The device's GET_INFO answer."""
        return DeviceInfo.parse(self.retry(lambda: self.request(proto.encode_request(Command.GET_INFO),
                                                                AnswerType.DEVINFO)))

    def health(self) -> Health:
        """The device's GET_HEALTH answer; on an error status the device is reset and asked again."""
        h = Health.parse(self.retry(lambda: self.request(proto.encode_request(Command.GET_HEALTH),
                                                         AnswerType.DEVHEALTH)))
        if h.status == 2:
            self.log(f"health error (code 0x{h.error_code:04X}): resetting the device")
            self.write(proto.encode_request(Command.RESET))
            time.sleep(0.5)
            self.port.reset_input_buffer()
            h = Health.parse(self.request(proto.encode_request(Command.GET_HEALTH), AnswerType.DEVHEALTH))
        return h

    def conf(self, conf_type: int, mode_id: int | None = None) -> bytes:
        """The payload of one GET_LIDAR_CONF answer of ``conf_type``."""
        raw = self.request(proto.lidar_conf_request(conf_type, mode_id), AnswerType.GET_LIDAR_CONF)
        return proto.parse_conf_answer(raw, conf_type)

    def modes(self, info: DeviceInfo) -> tuple[list[ScanMode], ScanMode]:
        """Device scan modes and the typical one; on firmware without GET_LIDAR_CONF
        (or if enumeration fails) the legacy pair from GET_SAMPLERATE (§1.4, §1.10)."""
        if supports_conf_commands(info):
            try:
                return self._enumerate_modes()
            except (DeviceError, ValueError, IndexError, struct.error) as exc:
                self.log(f"scan-mode enumeration failed ({exc}); using the legacy modes")
        rate = proto.SampleRate.parse(self.request(proto.encode_request(Command.GET_SAMPLERATE),
                                                   AnswerType.SAMPLE_RATE))
        modes = list(legacy_modes(rate.standard_us or 476, rate.express_us or 476, 12.0))
        self.legacy = True
        return modes, modes[LEGACY_TYPICAL]

    def _enumerate_modes(self) -> tuple[list[ScanMode], ScanMode]:
        count = struct.unpack("<H", self.conf(ConfType.SCAN_MODE_COUNT)[:2])[0]
        typical = struct.unpack("<H", self.conf(ConfType.SCAN_MODE_TYPICAL)[:2])[0]
        modes = []
        for m in range(count):
            us = struct.unpack("<I", self.conf(ConfType.SCAN_MODE_US_PER_SAMPLE, m)[:4])[0] / 256
            dist = struct.unpack("<I", self.conf(ConfType.SCAN_MODE_MAX_DISTANCE, m)[:4])[0] / 256
            ans = self.conf(ConfType.SCAN_MODE_ANS_TYPE, m)[0]
            name = self.conf(ConfType.SCAN_MODE_NAME, m).split(b"\x00")[0].decode("ascii", "replace")
            if us > 0 and ans in proto.PACKET_SIZE:
                modes.append(ScanMode(m, name, us, dist, ans))
        if not modes:
            raise DeviceError(f"device reported {count} scan modes, none usable")
        return modes, next((m for m in modes if m.mode_id == typical), modes[0])

    def detect_motor(self, info: DeviceInfo) -> MotorControl:
        """How this device's motor is controlled (by its series and, on A2-A5, the accessory board flag)."""
        flag = False
        if 2 <= info.major <= 5:
            try:
                raw = self.request(proto.acc_board_flag_request(), AnswerType.ACC_BOARD_FLAG, 0.2)
                flag = bool(struct.unpack("<I", raw[:4])[0] & 1)
            except DeviceError:
                flag = False
        self.motor = motor_control(info, flag)
        return self.motor

    def set_motor(self, rpm: int) -> None:
        """0 stops; DTR asserted = stop (A1), PWM ~ 660 per 600 rpm, RPM as is."""
        if self.motor == MotorControl.RPM:
            self.write(proto.motor_rpm_request(rpm))
        elif self.motor == MotorControl.PWM:
            self.write(proto.motor_pwm_request(min(1023, round(rpm * 660 / 600))))
        else:
            try:
                self.port.dtr = rpm == 0
            except (OSError, serial.SerialException):
                pass   # DTR is not a real line on a pty

    def start_scan(self, mode: ScanMode) -> None:
        """Start streaming in ``mode`` (SCAN for the standard mode, EXPRESS_SCAN otherwise)."""
        if mode.answer_type == AnswerType.MEASUREMENT:
            self.write(proto.encode_request(Command.SCAN))
        else:
            self.write(proto.express_scan_request(0 if self.legacy else mode.mode_id))


@dataclass
class DriverConfig:
    """Driver settings: port, baud rate, scan mode and frequency, watchdog and reconnect back-off, assembly."""
    port: str
    baudrate: int = 0            # 0 = native for the model, found by trying the known rates
    scan_mode: str = ""          # "" = the device's typical mode
    scan_frequency: float = 0.0  # Hz; 0 = model default
    watchdog: float = 0.5        # s without a sample -> reconnect
    backoff_max: float = 0.5
    assembler: AssemblerConfig = field(default_factory=lambda: AssemblerConfig("laser"))


@dataclass
class DriverStatus:
    """What the driver knows of the device and its stream (for /diagnostics): connection, info, health, mode, counters."""
    connected: bool = False
    info: DeviceInfo | None = None
    health: Health | None = None
    mode: ScanMode | None = None
    modes: list[ScanMode] = field(default_factory=list)
    baudrate: int = 0
    motor: str = ""
    motor_on: bool = True
    checksum_failures: int = 0
    discarded_bytes: int = 0
    pending_overflows: int = 0      # partial turns dropped at the assembler's bound (no start flag)
    reconnects: int = 0
    scans: int = 0
    sample_rate: float = 0.0
    last_error: str = ""
    connected_at: float = 0.0


class RplidarSupervisor:
    """Owns the port and the read thread; never lets an error end the thread."""

    def __init__(self, config: DriverConfig, on_scan: Callable[[Scan], None],
                 log: Callable[[str, str], None] = lambda level, msg: None,
                 clock: Callable[[], float] = time.time) -> None:
        self.config = config
        self.on_scan = on_scan
        self.log = log
        self.clock = clock
        self.status = DriverStatus()
        self._stop = threading.Event()
        self._port: serial.SerialBase | None = None
        self._client: RplidarClient | None = None
        self._lock = threading.Lock()
        self._motor_request: bool | None = None
        self._counted = (0, 0)
        self._last_warning = ("", 0.0)
        self._thread = threading.Thread(target=self._run, name="rplidar-reader", daemon=True)

    def start(self) -> None:
        """Start the read thread (connects, streams and reconnects until shutdown)."""
        self._thread.start()

    def shutdown(self) -> None:
        """Stop scanning and the motor, close the port, end the thread."""
        self._stop.set()
        port = self._port
        if port is not None:
            try:
                port.cancel_read()
            except Exception:
                pass
        self._thread.join(3.0)

    def request_motor(self, on: bool) -> None:
        """Service hook; performed by the read thread between reads."""
        self._motor_request = on

    # -------------------------------------------------------------- thread

    def _run(self) -> None:
        backoff = 0.05
        while not self._stop.is_set():
            try:
                self._session()
                backoff = 0.05
            except (serial.SerialException, OSError, DeviceError, ValueError) as exc:
                self.status.last_error = str(exc)
                if self.status.connected:
                    self.log("warn", f"lost the device: {exc}; reconnecting")
                    self.status.reconnects += 1
                else:
                    self._warn_connect(str(exc))
            finally:
                self.status.connected = False
                self._close()
            if not self._stop.is_set():
                self._stop.wait(backoff)
                backoff = min(2 * backoff, self.config.backoff_max)

    def _warn_connect(self, error: str) -> None:
        """A failed connection attempt: warned when new, then every WARN_EVERY s (it keeps retrying)."""
        now = time.monotonic()
        if error != self._last_warning[0] or now - self._last_warning[1] >= WARN_EVERY:
            self.log("warn", f"cannot start the device on serial_port {self.config.port}: {error}; "
                             f"retrying (this warning repeats every {WARN_EVERY:g} s)")
            self._last_warning = (error, now)
        else:
            self.log("debug", f"connect failed: {error}")

    def _open(self, baud: int) -> serial.SerialBase:
        url = self.config.port
        kwargs = {} if "://" in url else {"exclusive": True}
        port = serial.serial_for_url(url, baudrate=baud, timeout=0.05, write_timeout=1.0, **kwargs)
        return port

    def _handshake(self) -> tuple[RplidarClient, DeviceInfo]:
        """Open at the configured rate, or auto-detect: one quick GET_INFO per known
        rate (a device at another rate sees only framing garbage and stays silent)."""
        if self.config.baudrate:
            client = self._client_at(self.config.baudrate)
            client.stop()
            try:
                return client, client.info()
            except DeviceError as exc:
                raise DeviceError(f"no RPLIDAR answer at serial_baudrate={self.config.baudrate} on "
                                  f"{self.config.port} ({exc}); native rates: {NATIVE_RATES_TEXT}; "
                                  f"serial_baudrate:=0 auto-detects") from exc
        for baud in KNOWN_BAUDRATES:
            client = self._client_at(baud)
            try:
                client.stop()
                info = DeviceInfo.parse(client.request(proto.encode_request(Command.GET_INFO),
                                                       AnswerType.DEVINFO, PROBE_TIMEOUT))
            except DeviceError:
                self._close()
                continue
            if native_baudrate(info) != baud:
                self.log("info", f"{info.model_name} answered at {baud} baud (native {native_baudrate(info)})")
            return client, info
        raise DeviceError(f"no RPLIDAR answered on {self.config.port} at any of {KNOWN_BAUDRATES} baud")

    def _client_at(self, baud: int) -> RplidarClient:
        self._port = self._open(baud)
        self.status.baudrate = baud
        return RplidarClient(self._port, log=lambda m: self.log("warn", m))

    def _session(self) -> None:
        client, info = self._handshake()
        self._client = client
        st = self.status
        st.info = info
        st.health = client.health()
        if st.health.status == 2:
            raise DeviceError(f"device health error 0x{st.health.error_code:04X} persists after reset")
        modes, typical = client.modes(info)
        st.modes = modes
        mode = self._choose_mode(modes, typical)
        st.mode = mode
        st.motor = client.detect_motor(info).value
        rpm = round(self.config.scan_frequency * 60) if self.config.scan_frequency > 0 else 600
        self._scan(client, mode, rpm if st.motor_on else 0)
        st.connected = True
        st.connected_at = self.clock()
        self.log("info", f"{info.model_name} fw {info.firmware_text} hw {info.hardware} serial "
                         f"{info.serial_text}: health {st.health.status_text}, mode {mode.name} "
                         f"(0x{mode.answer_type:02X}, {mode.us_per_sample:g} us/sample), motor {st.motor}")
        try:
            self._stream(client, mode, rpm)
        finally:
            self._park(client)

    def _choose_mode(self, modes: list[ScanMode], typical: ScanMode) -> ScanMode:
        want = self.config.scan_mode.strip().lower()
        by_name = {m.name.lower(): m for m in modes}
        if want and want in by_name:
            return by_name[want]
        fallback = typical
        if want:
            self.log("warn", f"scan_mode '{self.config.scan_mode}' not supported by this device "
                             f"(modes: {', '.join(m.name for m in modes)}); using {fallback.name}")
        return fallback

    def _scan(self, client: RplidarClient, mode: ScanMode, rpm: int) -> None:
        client.set_motor(rpm)
        if rpm:
            client.start_scan(mode)
        self._counted = (self.status.checksum_failures, self.status.discarded_bytes)
        self._parser = ScanStreamParser(sample_duration_us=max(1, round(mode.us_per_sample)))
        cfg = self.config.assembler
        if cfg.range_max <= 0:   # 0 = the mode's maximum distance (device-reported)
            cfg = dataclasses.replace(cfg, range_max=mode.max_distance_m)
        self._assembler = ScanAssembler(cfg, mode.answer_type, mode.us_per_sample * 1e-6, self.status.baudrate)
        self._last_sample = time.monotonic()
        self._budget_mark = (time.monotonic(), 0, 0)

    def _stream(self, client: RplidarClient, mode: ScanMode, rpm: int) -> None:
        port = self._port
        assert port is not None, "streaming without an open port"
        st = self.status
        reads: list[tuple[bytes, float]] = []
        processed = time.monotonic()
        while not self._stop.is_set():
            if self._motor_request is not None:
                on, self._motor_request = self._motor_request, None
                st.motor_on = on
                client.stop()
                self._scan(client, mode, rpm if on else 0)
            data = port.read(max(1, port.in_waiting))
            if data and port.in_waiting:  # the rest of what arrived with the first byte
                data += port.read(port.in_waiting)
            rx = self.clock()             # stamped at once, decoded later: the envelope fit needs prompt stamps
            now_mono = time.monotonic()
            if data:
                reads.append((data, rx))
            if reads and (not data or now_mono - processed >= PROCESS_PERIOD):
                processed = now_mono      # decoding is batched: the reader waits in select most of the time
                self._process(reads, now_mono)
                reads = []
            c = self._parser.counters
            st.checksum_failures = self._counted[0] + c.checksum_failures
            st.discarded_bytes = self._counted[1] + c.discarded_bytes
            if st.motor_on and now_mono - self._last_sample > self.config.watchdog:
                raise DeviceError(f"no valid sample for {self.config.watchdog:.2f} s (watchdog)")
            if not st.motor_on:
                self._last_sample = now_mono
            self._check_budget(client, mode, rpm, now_mono)

    def _process(self, reads: list[tuple[bytes, float]], now_mono: float) -> None:
        st = self.status
        c = self._parser.counters
        losses = (c.discarded_bytes, c.checksum_failures, c.restarts)
        samples = self._parser.feed_chunks(reads)
        if (c.discarded_bytes, c.checksum_failures, c.restarts) != losses:
            self._assembler.stream_break()
        if samples.size:
            self._last_sample = now_mono
        overflows = self._assembler.overflows
        scans = self._assembler.add(samples)
        if self._assembler.overflows != overflows:
            st.pending_overflows += self._assembler.overflows - overflows
            self.log("warn", f"no turn start in {self._assembler.max_pending} samples: partial turn dropped "
                             f"({st.pending_overflows} so far)")
        for scan in scans:
            st.scans += 1
            st.sample_rate = 1.0 / self._assembler.period
            self.on_scan(scan)

    def _check_budget(self, client: RplidarClient, mode: ScanMode, rpm: int, now: float) -> None:
        """Error budget: if over a second more bytes are discarded than decoded packets
        carry, the stream is not worth repairing byte by byte: restart the scan."""
        t0, disc0, pk0 = self._budget_mark
        if now - t0 < 1.0:
            return
        c = self._parser.counters
        disc, pk = c.discarded_bytes - disc0, c.packets - pk0
        self._budget_mark = (now, c.discarded_bytes, c.packets)
        if disc > 256 and disc > pk * proto.PACKET_SIZE[AnswerType(mode.answer_type)]:
            self.log("warn", f"{disc} garbage bytes in 1 s: restarting the scan")
            client.stop()
            self._scan(client, mode, rpm)

    def _park(self, client: RplidarClient) -> None:
        """Leave the device stopped (scan and motor) if the port still works."""
        try:
            client.write(proto.encode_request(Command.STOP))
            client.set_motor(0)
        except (serial.SerialException, OSError):
            pass

    def _close(self) -> None:
        port, self._port = self._port, None
        if port is not None:
            try:
                port.close()
            except Exception:
                pass
