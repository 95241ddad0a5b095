"""Run the emulator and the driver node as separate processes (pure: no rclpy).

Used by the tests and the demo: each process has its own interpreter, so the
emulator's write schedule does not depend on the driver's (or a test's) load
on the GIL, as with a real device on a real USB port.  The emulator's truth
log gives every sent sample's acquisition time in the wall clock, which is
the clock the node stamps scans in.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time
import tty
from collections import deque
from pathlib import Path

import numpy as np

from lidar_driver.rplidar.emulator.server import read_truth_log


class EmulatorProcess:
    """``rplidar_emulator`` in a child process, commanded over its stdin."""

    def __init__(self, model: str, scene: str = "room", any_baud: bool = False,
                 workdir: str | None = None) -> None:
        self._own_dir = workdir is None
        self._dir = workdir or tempfile.mkdtemp(prefix="rplidar_emu_")
        self.link = os.path.join(self._dir, "tty")
        self.truth_path = os.path.join(self._dir, "truth.bin")
        cmd = [sys.executable, "-m", "lidar_driver.rplidar.emulator.server", "--model", model, "--scene", scene,
               "--link", self.link, "--truth-log", self.truth_path] + (["--any-baud"] if any_baud else [])
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True, bufsize=1)
        self._lines: deque[str] = deque()
        self._cv = threading.Condition()
        assert self.proc.stdin is not None and self.proc.stdout is not None and self.proc.stderr is not None
        first = self.proc.stdout.readline().strip()
        if first != self.link:
            err = self.proc.stderr.read() if self.proc.poll() is not None else ""
            raise RuntimeError(f"emulator did not start: {first!r} {err}")
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            with self._cv:
                self._lines.append(line.strip())
                self._cv.notify_all()

    def send(self, command: str) -> None:
        """Write one command line (fault, epoch, status) to the emulator's stdin."""
        assert self.proc.stdin is not None
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def status(self, timeout: float = 5.0) -> dict:
        """The emulator's JSON status line (mode, rpm, requests seen, counters)."""
        with self._cv:
            self._lines.clear()
        self.send("status")
        end = time.monotonic() + timeout
        with self._cv:
            while time.monotonic() < end:
                while self._lines:
                    line = self._lines.popleft()
                    if line.startswith("{"):
                        return json.loads(line)
                self._cv.wait(0.05)
        raise TimeoutError("no status line from the emulator")

    def truth(self) -> dict[str, np.ndarray]:
        """Every sample sent so far (flushed every 50 ms): see :func:`read_truth_log`."""
        return read_truth_log(self.truth_path)

    def close(self) -> int:
        """Ctrl-C the emulator (it flushes its log and closes the pty), remove its files."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(5.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        for f in (self.proc.stdin, self.proc.stdout, self.proc.stderr):
            assert f is not None
            try:
                f.close()
            except OSError:
                pass
        if self._own_dir:
            shutil.rmtree(self._dir, ignore_errors=True)   # the truth log: MBs a second at S2 rates
        return self.proc.returncode


_PROBE_READER = """
import struct, sys, time, serial
port = serial.Serial(sys.argv[1], 115200, timeout=0.05)
buf, lat = b"", []
print("ready", flush=True)
while len(lat) < int(sys.argv[2]):
    data = port.read(max(1, port.in_waiting))
    if data and port.in_waiting:
        data += port.read(port.in_waiting)
    now = time.time()
    buf += data
    while len(buf) >= 8:
        lat.append(now - struct.unpack("<d", buf[:8])[0])
        buf = buf[8:]
lat.sort()
print(lat[0], lat[len(lat) // 2], flush=True)
"""


def pty_delivery_latency(trials: int = 40) -> tuple[float, float]:
    """Lowest and median time from a write on a pty master in this process to a
    pyserial read returning it in another process (the driver's read path: select,
    wake-up, read), measured here and now under the machine's current load."""
    master, slave = os.openpty()
    tty.setraw(slave)
    try:
        reader = subprocess.Popen([sys.executable, "-c", _PROBE_READER, os.ttyname(slave), str(trials)],
                                  stdout=subprocess.PIPE, text=True)
        assert reader.stdout is not None
        reader.stdout.readline()
        for _ in range(trials):
            time.sleep(0.003)
            os.write(master, struct.pack("<d", time.time()))
        out, _ = reader.communicate(timeout=10.0)
        lo, med = (float(v) for v in out.split())
        return lo, med
    finally:
        os.close(master)
        os.close(slave)


def node_executable() -> list[str]:
    """What ``ros2 run lidar_driver rplidar_node`` executes (the colcon install),
    else the module under this interpreter."""
    try:
        from ament_index_python.packages import get_package_prefix
        exe = Path(get_package_prefix("lidar_driver")) / "lib" / "lidar_driver" / "rplidar_node"
        if exe.exists():
            return [sys.executable, str(exe)]
    except (ImportError, LookupError, ValueError):
        pass
    return [sys.executable, "-m", "lidar_driver.rplidar.node"]


class NodeProcess:
    """``rplidar_node --ros-args -p k:=v ...`` as a child process; its log is
    collected (so a chatty node never blocks on a full pipe)."""

    def __init__(self, params: dict[str, object], remaps: dict[str, str] | None = None) -> None:
        args = ["--ros-args"]
        for k, v in params.items():
            value = str(v).lower() if isinstance(v, bool) else str(v)
            args += ["-p", f"{k}:={value}"]
        for k, v in (remaps or {}).items():
            args += ["-r", f"{k}:={v}"]
        self.proc = subprocess.Popen(node_executable() + args, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True)
        self.lines: list[str] = []
        self._pump = threading.Thread(target=self._read, daemon=True)
        self._pump.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip())

    @property
    def log(self) -> str:
        """Everything the node printed so far, one line per output line."""
        return "\n".join(self.lines)

    def running(self) -> bool:
        """Whether the node process is still alive."""
        return self.proc.poll() is None

    def stop(self, timeout: float = 10.0) -> int:
        """SIGINT (Ctrl-C) and wait; the exit code (killed after ``timeout``: -9)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self._pump.join(2.0)
        assert self.proc.stdout is not None
        self.proc.stdout.close()
        return self.proc.returncode
