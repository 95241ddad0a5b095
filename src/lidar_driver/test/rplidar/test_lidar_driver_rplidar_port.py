"""A serial port that does not exist (wrong ``serial_port``, device unplugged at
start-up) must not look like a silent hang: the driver warns, naming the port,
once per WARN_EVERY seconds while it keeps retrying, and connects as soon as the
port appears."""
from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path

from lidar_driver.rplidar.emulator.device import EmulatedDevice, room_scene
from lidar_driver.rplidar.emulator.harness import NodeProcess
from lidar_driver.rplidar.emulator.server import PtyEmulator
from lidar_driver.rplidar.models import PROFILES
from lidar_driver.rplidar.scan_assembly import AssemblerConfig
from lidar_driver.rplidar.transport import WARN_EVERY, DriverConfig, RplidarSupervisor


def wait_for(cond: Callable[[], bool], timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.02)
    return cond()


def test_missing_port_warned_once_per_period_then_connects(tmp_path: Path) -> None:
    port = str(tmp_path / "rplidar_missing")
    logs: list[tuple[str, str]] = []
    scans: list[object] = []
    sup = RplidarSupervisor(DriverConfig(port, 115200, assembler=AssemblerConfig("f")), scans.append,
                            lambda level, msg: logs.append((level, msg)))
    t0 = time.monotonic()
    sup.start()
    emu = None
    try:
        # back-off 0.05, 0.1, 0.2, 0.4, 0.5 s: five failed attempts take ~1.3 s
        assert wait_for(lambda: len(logs) >= 5, 30.0), logs
        elapsed = time.monotonic() - t0
        warns = [m for level, m in logs if level == "warn"]
        assert warns and all(port in m and "serial_port" in m for m in warns), warns
        # one warning per WARN_EVERY s of retrying, the other attempts at debug level
        assert len(warns) <= 1 + math.floor(elapsed / WARN_EVERY), (elapsed, warns)
        assert len(logs) - len(warns) >= 4
        assert not sup.status.connected and port in sup.status.last_error
        emu = PtyEmulator(EmulatedDevice(PROFILES["A1"], room_scene()), link=port).start()
        assert wait_for(lambda: len(scans) >= 2, 30.0), logs[-3:]   # the port appeared: it connects by itself
    finally:
        sup.shutdown()
        if emu is not None:
            emu.stop()


def test_node_logs_missing_port_as_warning(tmp_path: Path) -> None:
    """The real node process: the line is at WARN level (visible at the default
    log level) and names the port."""
    port = str(tmp_path / "no_such_tty")
    node = NodeProcess({"serial_port": port, "frame_id": "front"})
    try:
        assert wait_for(lambda: any(port in line for line in node.lines), 30.0), node.log
        line = next(line for line in node.lines if port in line)
        assert "[WARN]" in line and "cannot start the device" in line, line
        assert node.running()
    finally:
        node.stop()
