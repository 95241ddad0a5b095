"""rplidar_node (real rclpy, real DDS) driving the in-process emulator over a real pty:
faults, motor services, parameters, mode fallback.  The truth tests (ranges,
angles, per-sample times) run the emulator and the node in separate processes:
test_lidar_driver_rplidar_truth.py.
"""
from __future__ import annotations

import time
from collections.abc import Callable, Iterator

import pytest
from rclpy.parameter import Parameter
from rplidar_listener import ScanListener  # noqa: E402
from sensor_msgs.msg import LaserScan
from std_srvs.srv import Empty

from lidar_driver.node_runtime import ParameterError
from lidar_driver.rplidar.emulator.device import EmulatedDevice, room_scene
from lidar_driver.rplidar.emulator.server import PtyEmulator
from lidar_driver.rplidar.models import PROFILES
from lidar_driver.rplidar.node import RplidarNode
from lidar_driver.rplidar.protocol import Command

pytestmark = pytest.mark.ros
SCENE = room_scene()


class Rig(ScanListener):
    def __init__(self, context: object, model: str, **params: object) -> None:
        self.device = EmulatedDevice(PROFILES[model], SCENE)
        self.emu = PtyEmulator(self.device, clock=time.time).start()   # truth in the node's clock
        overrides = [Parameter("serial_port", value=self.emu.link)]
        overrides += [Parameter(k, value=v) for k, v in params.items()]
        super().__init__(RplidarNode(context=context, parameter_overrides=overrides), "scan", context)

    def collect(self, n: int, timeout: float = 10.0) -> list[LaserScan]:
        return super().collect(n, timeout, lambda: f"; status {self.node._supervisor.status}")

    def call(self, name: str) -> None:
        cli = self.node.create_client(Empty, name)
        assert cli.wait_for_service(timeout_sec=5.0)
        fut = cli.call_async(Empty.Request())
        assert self.spin_until(fut.done, 5.0)

    def close(self) -> None:
        self.node.destroy_node()
        self.emu.stop()


@pytest.fixture
def rig(ros_context: object) -> Iterator[Callable[..., Rig]]:
    made: list[Rig] = []

    def make(model: str, **params: object) -> Rig:
        made.append(Rig(ros_context, model, **params))
        return made[-1]
    yield make
    for r in made:
        r.close()


def test_faults_node_survives_and_reconnects(rig: Callable[..., Rig]) -> None:
    r = rig("A2", scan_mode="Express", watchdog_timeout=0.4)
    r.collect(3)
    r.emu.inject_garbage(bytes(range(256)) * 2)
    r.emu.corrupt(4)
    r.collect(5)
    st = r.node._supervisor.status
    # 4 capsules sent with a broken checksum: each is counted; 512 garbage bytes discarded
    assert st.checksum_failures >= 4 and st.discarded_bytes >= 512
    assert r.spin_until(lambda: int((_diag_values(r) or {}).get("checksum_failures", 0)) >= 4, 3.0)
    r.emu.stall(1.2)                       # silent device: watchdog -> reconnect
    assert r.spin_until(lambda: st.reconnects >= 1, 5.0)
    r.collect(3)
    r.emu.unplug()
    assert r.spin_until(lambda: not st.connected, 3.0)
    count = len(r.scans)
    r.spin_until(lambda: False, 0.5)
    assert len(r.scans) == count            # nothing while unplugged, node still up
    r.emu.replug()
    t_back = time.monotonic()
    r.collect(1, timeout=5.0)
    reconnect = time.monotonic() - t_back
    print(f"reconnect: first scan {reconnect:.3f} s after replug")
    assert reconnect < 5.0                  # functional bound; the measured figure is reported
    r.collect(3)
    # /diagnostics over DDS: the stall (a reconnect, and another if the device still
    # stays silent after the restart) and the unplug; the count equals the driver's
    assert r.spin_until(lambda: (_diag_values(r) or {}).get("reconnects") == str(st.reconnects), 3.0)
    assert st.reconnects >= 2 and int(_diag_values(r)["checksum_failures"]) >= 4


def test_motor_services_and_stop_on_shutdown(rig: Callable[..., Rig]) -> None:
    r = rig("S2", scan_mode="DenseBoost", scan_frequency=8.0)
    scans = r.collect(3)
    assert r.device.rpm == pytest.approx(480.0)
    assert scans[-1].scan_time == pytest.approx(1 / 8.0, rel=0.01)
    r.call("stop_motor")
    assert r.spin_until(lambda: r.device.rpm == 0, 3.0)
    n = len(r.scans)
    r.spin_until(lambda: False, 0.4)
    assert len(r.scans) <= n + 1
    r.call("start_motor")
    r.collect(2)
    r.node._supervisor.shutdown()   # wrote STOP and PWM/RPM 0; the emulator thread handles them when it runs
    assert r.spin_until(lambda: r.device.rpm == 0 and r.device.mode is None, 3.0)


def test_bad_parameters_rejected_with_reason(ros_context: object) -> None:
    with pytest.raises(ParameterError, match="serial_baudrate.*must be 0"):
        RplidarNode(context=ros_context, parameter_overrides=[Parameter("serial_baudrate", value=1234)])
    with pytest.raises(ParameterError, match="samples_per_scan"):
        RplidarNode(context=ros_context, parameter_overrides=[Parameter("samples_per_scan", value=3)])


def test_unknown_mode_falls_back_to_typical(rig: Callable[..., Rig]) -> None:
    r = rig("A1", scan_mode="NoSuchMode")
    r.collect(1)
    assert r.node._supervisor.status.mode.name == "Sensitivity"


def _diag_values(r: Rig) -> dict[str, str] | None:
    for msg in r.diag[::-1]:
        for st in msg.status:
            level = int.from_bytes(st.level, "little") if isinstance(st.level, bytes) else int(st.level)
            return {**{kv.key: kv.value for kv in st.values}, "level": str(level), "message": st.message}
    return None


def test_legacy_firmware_starts_legacy_express(rig: Callable[..., Rig]) -> None:
    """Firmware 1.20 (no GET_LIDAR_CONF): modes from GET_SAMPLERATE, EXPRESS with
    working mode 0 -> the device streams legacy 0x82 capsules, and they decode."""
    r = rig("A2-legacy", scan_mode="Express", diagnostics_period=0.2)
    scans = r.collect(2)
    st = r.node._supervisor.status
    assert st.mode.name == "Express" and st.mode.answer_type == 0x82
    assert r.device.mode is not None and r.device.mode.answer_type == 0x82   # what the device really streams
    assert Command.GET_SAMPLERATE in r.device.requests and Command.EXPRESS_SCAN in r.device.requests
    # 250 us/sample (GET_SAMPLERATE's express figure) at 600 rpm: 400 samples a turn,
    # bins 0.9 deg / 0.97 + 1/64 deg wide -> 380 -> 376 (a multiple of 8)
    assert len(scans[-1].ranges) == 376
    assert r.spin_until(lambda: (_diag_values(r) or {}).get("scan_mode") == "Express", 3.0)


@pytest.mark.parametrize("model", ["A3", "S2"])
def test_baud_autodetect_finds_native_rate(rig: Callable[..., Rig], model: str) -> None:
    """The strict-baud emulator answers only at the model's rate; serial_baudrate 0
    tries the known rates from 115200 up and settles on the model's."""
    r = rig(model)
    r.collect(1)
    assert r.node._supervisor.status.baudrate == PROFILES[model].baudrate
    assert r.emu.misbaud_bytes > 0          # the probes at the wrong rates reached it as garbage


def test_wrong_fixed_baud_is_diagnosed_and_retried(rig: Callable[..., Rig]) -> None:
    """An A1 (115200) opened at a fixed 256000: no answer; the node stays up, says why
    on /diagnostics, and keeps trying (each attempt reaches the device as garbage)."""
    r = rig("A1", serial_baudrate=256000, diagnostics_period=0.2)
    assert r.spin_until(lambda: "baud" in (_diag_values(r) or {}).get("message", ""), 8.0), _diag_values(r)
    d = _diag_values(r)
    assert d["level"] == "2"                # ERROR
    assert "serial_baudrate=256000" in d["message"] and "auto-detect" in d["message"], d["message"]
    assert d["baudrate"] == "256000" and d["model"] == ""
    seen = r.emu.misbaud_bytes
    assert seen > 0
    assert r.spin_until(lambda: r.emu.misbaud_bytes > seen, 5.0)   # retried
    assert r.node._supervisor._thread.is_alive() and not r.scans
