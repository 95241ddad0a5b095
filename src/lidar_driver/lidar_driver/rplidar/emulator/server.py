"""RPLIDAR emulator on a pseudo-terminal, with fault injection.

``rplidar_emulator --model A1 --link /tmp/rplidar_a1`` serves an
:class:`~lidar_driver.rplidar.emulator.device.EmulatedDevice` on a pty, reachable at a
stable symlink (so "replug at the same path" works), prints that path and runs
until Ctrl-C.  Lines on stdin inject faults: ``garbage N``, ``corrupt N``,
``stall SECONDS``, ``unplug``, ``replug``, ``rpm R`` (motor speed change
mid-stream), ``epoch UNIX_S`` (move the scene's clock: scene time 0 at that
wall time; before it a sim walk stands at its start, so a test can start the
walk once its drivers stream).  Like a real UART device it only understands the host at the
model's baud rate: the host's termios speed is read on the slave side
(``TCGETS2``) and requests at another rate are dropped (``--any-baud`` turns
that off).  Packets are written at their due time (not on a polling tick) and
every write is logged (due time, write time) so that tests can measure the
emulator's own lateness.  ``--truth-log FILE`` appends, for every sample
sent, its true acquisition time, clockwise angle and range with its packet's
due and write times (:class:`TruthLog`, float64 rows; read with
:func:`read_truth_log`).  The executable runs on the wall clock (the ROS
clock), so a driver's stamps compare directly with the log.  The stdin line
``status`` prints one JSON line (mode, rpm, requests seen, byte counters).
"""
from __future__ import annotations

import argparse
import fcntl
import json
import math
import os
import select
import signal
import struct
import sys
import tempfile
import threading
import time
import tty
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np

from lidar_driver.rplidar.emulator.device import EmulatedDevice, Packet, Scene, Truth, room_scene
from lidar_driver.rplidar.models import PROFILES

PREPARE_AHEAD = 0.04   # s of packets encoded per batch (at least MIN_BATCH packets)
TCGETS2 = 0x802C542A   # Linux: struct termios2 (44 B), c_ispeed at byte 36


TRUTH_COLUMNS = ("time", "angle_deg", "range_m", "due", "written")
FLUSH_PERIOD = 0.05    # s between truth-log appends


class TruthLog:
    """Append-only log of every sample sent: acquisition time, clockwise angle
    (the angle the SDK decodes), range (inf = sent invalid), and the due and
    write times of its packet; float64 rows of :data:`TRUTH_COLUMNS`."""

    def __init__(self, path: str) -> None:
        self.path = path
        self._rows: list[np.ndarray] = []
        self._flushed = 0.0
        open(path, "wb").close()

    def add(self, truth: Truth, due: float, written: float) -> None:
        """Queue the truth of one packet's samples with its due and written times."""
        n = truth.time.size
        self._rows.append(np.column_stack((truth.time, truth.angle_deg, truth.range_m,
                                           np.full(n, due), np.full(n, written))))

    def flush(self, now: float, force: bool = False) -> None:
        """Append the queued rows to the file (float64 LE) once per FLUSH_PERIOD, or now if ``force``."""
        if self._rows and (force or now - self._flushed >= FLUSH_PERIOD):
            with open(self.path, "ab") as f:
                np.concatenate(self._rows).astype("<f8").tofile(f)
            self._rows.clear()
            self._flushed = now


def read_truth_log(path: str) -> dict[str, np.ndarray]:
    """The rows logged so far (a partly written last row is ignored), by column."""
    raw = np.fromfile(path, dtype="<f8")
    rows = raw[:raw.size // len(TRUTH_COLUMNS) * len(TRUTH_COLUMNS)].reshape(-1, len(TRUTH_COLUMNS))
    return {name: rows[:, i] for i, name in enumerate(TRUTH_COLUMNS)}


def host_baudrate(fd: int) -> int | None:
    """The speed the host set on this terminal, or None where that cannot be read."""
    buf = bytearray(44)
    try:
        fcntl.ioctl(fd, TCGETS2, buf)
    except OSError:
        return None
    return struct.unpack_from("<I", buf, 36)[0]


class PtyEmulator:
    """Runs a device on a pty in a background thread."""

    def __init__(self, device: EmulatedDevice, link: str | None = None, tick: float = 0.005,
                 clock: Callable[[], float] = time.monotonic, strict_baud: bool = True,
                 truth_log: TruthLog | None = None) -> None:
        self.device = device
        self.link = link or os.path.join(tempfile.gettempdir(), f"rplidar_emu_{os.getpid()}_{id(self):x}")
        self.tick = tick
        self.clock = clock
        self._lock = threading.Lock()
        self._master = -1
        self._slave = -1
        self._garbage = bytearray()
        self._stall_until = 0.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.strict_baud = strict_baud
        self.bytes_out = 0
        self.misbaud_bytes = 0
        self.plugged_at = 0.0
        self.writes: deque[tuple[float, float]] = deque(maxlen=20000)   # (due, written)
        self.truth_log = truth_log
        self._queue: deque[Packet] = deque()
        self._ready: Packet | None = None
        self._unsent = bytearray()
        self._in_flight: list[Packet] = []   # scan packets whose last byte is not yet written
        self._stall_pending = False

    @property
    def plugged(self) -> bool:
        """Whether the pty is open (the device is plugged in)."""
        return self._master >= 0

    def start(self) -> PtyEmulator:
        """Open the pty and start the serving thread; returns self."""
        self.replug()
        self._thread = threading.Thread(target=self._run, name="rplidar-emulator", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the serving thread and close the pty."""
        self._stop.set()
        if self._thread:
            self._thread.join(2.0)
        self.unplug()
        if self.truth_log is not None:
            self.truth_log.flush(self.clock(), force=True)

    def status(self) -> dict[str, object]:
        """What a test asks the emulator process: stream state and what the host sent."""
        with self._lock:
            d = self.device
            return {"plugged": self.plugged, "mode": d.mode.name if d.mode else None, "rpm": d.rpm,
                    "spinning": d.spinning, "requests": [f"0x{c:02X}" for c in d.requests],
                    "bytes_out": self.bytes_out, "misbaud_bytes": self.misbaud_bytes}

    # -------------------------------------------------------------- faults

    def _drop_prepared(self) -> None:
        self._queue.clear()
        self._ready = None
        self._unsent = bytearray()
        self._in_flight.clear()

    def inject_garbage(self, data: bytes) -> None:
        """Send ``data`` (random bytes) into the stream before the next packet."""
        with self._lock:
            self._garbage += data

    def corrupt(self, packets: int) -> None:
        """Give the next ``packets`` scan packets a wrong checksum."""
        with self._lock:
            self.device.corrupt_next(packets)

    def stall(self, seconds: float) -> None:
        """Send nothing for ``seconds`` (the samples of that interval are lost)."""
        with self._lock:
            self._stall_until = self.clock() + seconds

    def set_rpm(self, rpm: float) -> None:
        """Motor speed change mid-stream (the sample period stays the device's)."""
        with self._lock:
            self.device.set_rpm(rpm)

    def unplug(self) -> None:
        """Close the pty (the host sees EIO / a dead port) and remove the link."""
        with self._lock:
            for fd in (self._master, self._slave):
                if fd >= 0:
                    os.close(fd)
            self._master = self._slave = -1
            self.device.mode = None
            self._drop_prepared()
            if os.path.islink(self.link):
                os.unlink(self.link)

    def replug(self) -> None:
        """A fresh pty at the same link path, the device powered up (not scanning)."""
        master, slave = os.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)
        tmp = self.link + ".new"
        if os.path.lexists(tmp):
            os.unlink(tmp)
        os.symlink(os.ttyname(slave), tmp)
        os.replace(tmp, self.link)
        with self._lock:
            self._master, self._slave = master, slave
            self.device.mode = None
            self._drop_prepared()
            self.device.rpm = float(self.device.profile.nominal_rpm)
            self.plugged_at = self.clock()

    # -------------------------------------------------------------- loop

    def _run(self) -> None:
        while not self._stop.is_set():
            fd = self._master
            if fd < 0:
                time.sleep(self.tick)
                continue
            with self._lock:
                self._prepare()
                due = self._ready.due if self._ready else None
            wait = self.tick if due is None else min(self.tick, max(0.0, due - self.clock()))
            try:
                ready, _, _ = select.select([fd], [], [], wait)
            except (OSError, ValueError):
                continue
            with self._lock:
                if self._master != fd:
                    continue
                self._step(fd, bool(ready))

    def _prepare(self) -> None:
        """Encode the next packets ahead of their due times (one vectorised batch),
        as the device's DSP has each ready when its last sample is done; each is
        then written on time."""
        if not self._queue and self.clock() >= self._stall_until:
            self._queue.extend(self.device.produce_ahead(PREPARE_AHEAD))
        self._ready = self._queue[0] if self._queue else None

    def _step(self, fd: int, readable: bool) -> None:
        now = self.clock()
        out = bytearray()
        if readable:
            try:
                data = os.read(fd, 4096)
            except (BlockingIOError, OSError):
                data = b""
            if data and self.strict_baud and host_baudrate(self._slave) not in (None, self.device.profile.baudrate):
                self.misbaud_bytes += len(data)   # framing garbage at the device's rate: ignored
                data = b""
            if data:
                self._drop_prepared()   # a command may stop, restart or re-time the stream
                out += self.device.handle(data, now)
        if now < self._stall_until:
            self._stall_pending = True
            self._drop_prepared()
        elif self._stall_pending:
            self.device.skip_to(now)
            self._stall_pending = False
        sent: list[Packet] = []
        while self._queue and now >= self._queue[0].due:   # late (a starved process): catch up in one write
            sent.append(self._queue.popleft())
        if sent:
            self._ready = None
            out += b"".join(p.data for p in sent)
            if self._garbage:
                cut = len(out) // 2
                out[cut:cut] = self._garbage
                self._garbage.clear()
        out = self._unsent + out
        self._in_flight.extend(sent)
        if out:
            try:
                n = os.write(fd, bytes(out))
            except (BlockingIOError, OSError):
                n = 0
            self.bytes_out += n
            self._unsent = out[n:]   # the pty buffer is full: the rest goes out next time, nothing lost
            if not self._unsent and self._in_flight:
                self._log_written(self.clock())

    def _log_written(self, written: float) -> None:
        for p in self._in_flight:
            self.writes.append((p.due, written))
            if self.truth_log is not None:
                self.truth_log.add(p.truth, p.due, written)
        self._in_flight.clear()
        if self.truth_log is not None:
            self.truth_log.flush(written)


AFTER_SCENE = ("hold", "empty")


class _SameTimesScenario:
    """A scenario whose ``circles_at`` remembers its last answer: the 0x84 encoder
    renders the same sample times several times (its angle-compensation fixed
    point) and the walker's positions at those times were 40 % of the emulator's CPU."""

    def __init__(self, scenario: Any) -> None:
        self._scenario = scenario
        self._times = np.zeros(0)
        self._circles: object = None

    def __getattr__(self, name: str) -> object:
        return getattr(self._scenario, name)

    def circles_at(self, t: np.ndarray) -> object:
        t = np.asarray(t, dtype=float)
        if self._circles is None or t.shape != self._times.shape or not np.array_equal(t, self._times):
            self._times, self._circles = t.copy(), self._scenario.circles_at(t)
        return self._circles


def make_scene(spec: str, after: str = "hold") -> Scene:
    """``room`` (analytic built-in) or ``sim:<layout>:<kind>:<speed>:<seed>:<sensor>``
    (the project simulator, when installed).  ``after`` the scenario's end a sim
    scene holds its last state (``hold``: the walker stands) or is empty of
    moving things (``empty``: walls and poles only, the walker gone, as when
    the simulator node stops at the end of its data)."""
    if after not in AFTER_SCENE:
        raise ValueError(f"after-scene {after!r}: use one of {AFTER_SCENE}")
    if spec == "room":
        return room_scene()
    if spec.startswith("sim:"):
        import dataclasses

        from lidar_driver.sim import scene as sim_scene  # optional: the simulator package part
        _, layout, kind, speed, seed, sensor = spec.split(":")
        try:
            pace: str | float = float(speed)
        except ValueError:
            pace = speed
        scenario = sim_scene.preset(layout, kind, pace, int(seed))
        scenario.sensor(sensor)   # unknown sensor names fail here, not mid-stream
        still = dataclasses.replace(scenario, walker=None, cylinder=None, movers=[]) if after == "empty" else None
        moving: Any = _SameTimesScenario(scenario)   # stands in for the Scenario

        def scene(angles: np.ndarray, times: np.ndarray) -> np.ndarray:
            """Seconds since the epoch (--epoch, else the emulator's start) -> the scenario's clock (walk starts at t0)."""
            t = scenario.t0 + np.asarray(times, dtype=float)
            r = sim_scene.scene_ranges(moving, sensor, angles, t)
            if still is not None and t.size and t[-1] > scenario.t_end:
                late = t > scenario.t_end
                r[late] = sim_scene.scene_ranges(still, sensor, np.asarray(angles)[late], t[late])
            return r
        return scene
    raise ValueError(f"unknown scene {spec!r}: use 'room' or 'sim:layout:kind:speed:seed:sensor'")


def _command(emu: PtyEmulator, line: str) -> None:
    words = line.split()
    if not words:
        return
    cmd, arg = words[0], (words[1] if len(words) > 1 else "")
    if cmd == "garbage":
        emu.inject_garbage(os.urandom(int(arg or 64)))
    elif cmd == "corrupt":
        emu.corrupt(int(arg or 1))
    elif cmd == "stall":
        emu.stall(float(arg or 3.0))
    elif cmd == "unplug":
        emu.unplug()
    elif cmd == "replug":
        emu.replug()
    elif cmd == "rpm":
        emu.set_rpm(float(arg or 600))
    elif cmd == "epoch":
        epoch = float(arg or "nan")
        if not math.isfinite(epoch):
            raise ValueError("give a finite unix time in seconds")
        emu.device.epoch = epoch
    elif cmd == "status":
        print(json.dumps(emu.status()), flush=True)
    else:
        print(f"unknown command {cmd!r} (garbage N | corrupt N | stall S | unplug | replug | rpm R | epoch UNIX_S | status)",
              flush=True)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``rplidar_emulator``: serves one emulated device on a pty, commanded over stdin."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default="A1", choices=sorted(PROFILES))
    ap.add_argument("--link", default=None, help="stable path of the pty (symlink)")
    ap.add_argument("--scene", default="room", help="room | sim:<layout>:<kind>:<speed>:<seed>:<sensor>")
    ap.add_argument("--after-scene", default="hold", choices=AFTER_SCENE,
                    help="after a sim scene's end: hold its last state (the walker stands) or empty it "
                         "(the walker leaves; the scan shows walls and poles only)")
    ap.add_argument("--any-baud", action="store_true", help="answer whatever baud rate the host sets")
    ap.add_argument("--truth-log", default=None, help="append every sent sample's truth to this file")
    ap.add_argument("--epoch", type=float, default=None, metavar="UNIX_S",
                    help="wall-clock time (unix s) of scene time 0 (a sim scene's t0); default: the emulator's "
                         "start-up. Give several emulators one epoch and they stream one shared scene")
    ap.add_argument("--ros-args", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    try:
        scene = make_scene(args.scene, args.after_scene)
    except (ValueError, ImportError) as exc:
        print(f"rplidar_emulator: {exc}", file=sys.stderr)
        return 2
    epoch = time.time() if args.epoch is None else args.epoch
    if not math.isfinite(epoch):
        print(f"rplidar_emulator: --epoch {args.epoch}: must be a finite unix time in seconds", file=sys.stderr)
        return 2
    log = TruthLog(args.truth_log) if args.truth_log else None
    emu = PtyEmulator(EmulatedDevice(PROFILES[args.model], scene, epoch=epoch), args.link,
                      clock=time.time, strict_baud=not args.any_baud, truth_log=log).start()
    print(emu.link, flush=True)
    signal.signal(signal.SIGTERM, _interrupt)   # terminate: stop cleanly, the truth log flushed
    try:
        for line in sys.stdin:
            try:
                _command(emu, line)
            except ValueError as exc:
                print(f"bad command {line.strip()!r}: {exc}", flush=True)
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        emu.stop()
    return 0


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


if __name__ == "__main__":
    sys.exit(main())
