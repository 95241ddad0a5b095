"""rplidar_node (real rclpy, real DDS) driving the emulator over a real pty.

Truth is the emulator's: the scene (analytic room + circles) evaluated at the
direction and time of every sample it sent.  Tolerances are derived below
from the protocol's quantisation and the grid construction.
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import LaserScan
from std_srvs.srv import Empty

from lidar_driver.node_runtime import ParameterError
from lidar_driver.rplidar_device import EmulatedDevice, room_scene
from lidar_driver.rplidar_emulator import PtyEmulator
from lidar_driver.rplidar_encoder import ultra_angle_offset_deg
from lidar_driver.rplidar_models import PROFILES
from lidar_driver.rplidar_node import RplidarNode
from lidar_driver.scan_msg import scan_from_msg

pytestmark = pytest.mark.ros
SCENE = room_scene()
TIME_ERRORS: list[tuple[float, float]] = []


def pty_delivery_latency(trials: int = 60) -> float:
    """Median time from a write on a pty master to a pyserial read returning it
    on the slave, measured here and now: the transport latency this host adds
    to every packet, which no driver can see or remove."""
    import os
    import threading

    import serial
    master, slave = os.openpty()
    port = serial.Serial(os.ttyname(slave), 115200, timeout=0.5)
    lat = []
    try:
        for _ in range(trials):
            t_w = [0.0]
            th = threading.Thread(target=lambda: (time.sleep(0.002), t_w.__setitem__(0, time.time()),
                                                  os.write(master, b"x")))
            th.start()
            port.read(1)
            lat.append(time.time() - t_w[0])
            th.join()
    finally:
        port.close()
        os.close(master)
        os.close(slave)
    return float(np.median(lat))


class Rig:
    def __init__(self, context: object, model: str, **params: object) -> None:
        self.device = EmulatedDevice(PROFILES[model], SCENE)
        self.emu = PtyEmulator(self.device, clock=time.time).start()   # truth in the node's clock
        overrides = [Parameter("serial_port", value=self.emu.link)]
        overrides += [Parameter(k, value=v) for k, v in params.items()]
        self.node = RplidarNode(context=context, parameter_overrides=overrides)
        self.scans: list[LaserScan] = []
        self.diag: list[DiagnosticArray] = []
        self.node.create_subscription(LaserScan, "scan", self.scans.append, qos_profile_sensor_data)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self.diag.append, 10)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)

    def spin_until(self, cond: Callable[[], bool], timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.02)
            if cond():
                return True
        return False

    def collect(self, n: int, timeout: float = 10.0) -> list[LaserScan]:
        start = len(self.scans)
        assert self.spin_until(lambda: len(self.scans) >= start + n, timeout), \
            f"only {len(self.scans) - start} scans in {timeout} s; status {self.node._supervisor.status}"
        return self.scans[start:start + n]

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


def _check_against_truth(rig: Rig, scans: list[LaserScan], period: float, angle_comp_spread: float,
                         transport: float) -> None:
    sizes = {len(m.ranges) for m in scans}
    assert len(sizes) == 1, f"N varies: {sizes}"
    for msg in scans:
        scan = scan_from_msg(msg)
        n = scan.size
        assert scan.angle_increment == pytest.approx(-2 * math.pi / n, rel=1e-6)
        assert scan.time_increment > 0
        a = scan.angles()
        # Angle window: the bin's sample is within half a bin of the bin angle,
        # plus the decoder's truncations (1/64 deg of q6, 90/16384 deg of q14).
        half_bin = math.pi / n + math.radians(1 / 64 + 90 / 16384)
        # Range: worst rounding is half the 4 mm step of 0x84 at 2-4 m (room < 3.7 m);
        # q2 and 1 mm roundings of the other formats are smaller; float32 adds < 1 um.
        tol_r = 0.0025
        offs = np.linspace(-1.0, 1.0, 41) * half_bin
        truth = SCENE((a[:, None] + offs[None, :]), np.zeros((1, 1)))
        lo, hi = truth.min(axis=1), truth.max(axis=1)
        fin = np.isfinite(scan.ranges)
        # closed room: every bin has a return, except where 0x84 predictions cannot
        # span a range jump (circle edges) and the device sends them invalid
        assert fin.mean() > 0.93, "bins without a return in a closed room"
        r = scan.ranges[fin]
        assert np.all((r >= lo[fin] - tol_r) & (r <= hi[fin] + tol_r)), \
            f"max excess {np.max(np.maximum(lo[fin] - r, r - hi[fin])):.4f} m"
        # Times: the bin's time vs the emulator's acquisition time of the sample
        # nearest in angle.  Bound, term by term: half a sample period (the bin
        # holds the sample nearest its angle, the grid being coarser than the
        # samples) + half a period for the estimator (zero-latency runs of the same
        # pipeline stay within T/2, see bench) = one period T; + the spread of a
        # distance-dependent angle compensation over omega (0x84 only; the stamp
        # centres it); + `transport`, the measured delivery latency of this
        # host's pty path (emulator write lateness + pty read wake-up, medians),
        # which the lower-envelope fit removes only down to its floor.
        t_bins = scan.sample_times()
        tr = rig.device.truth_window(scan.stamp - 0.02, scan.stamp + scan.scan_time + 0.02)
        theta_bins = np.mod(-np.degrees(a), 360.0)
        d = np.abs((tr.angle_deg[None, :] - theta_bins[:, None] + 180.0) % 360.0 - 180.0)
        d = d + 1e3 * (np.abs(tr.time[None, :] - t_bins[:, None]) > scan.scan_time / 2)
        t_truth = tr.time[np.argmin(d, axis=1)]
        err = t_bins - t_truth
        TIME_ERRORS.append((float(np.median(err)), float(np.max(np.abs(err)))))
        tol_t = period + angle_comp_spread / (360.0 / scan.scan_time) + transport
        assert np.max(np.abs(err)) <= tol_t, f"time error {np.max(np.abs(err)) * 1e6:.0f} us > {tol_t * 1e6:.0f} us"


@pytest.mark.parametrize("model,mode", [("A1", "Standard"), ("A1", "Express"), ("A3", "Sensitivity"),
                                        ("S2", "DenseBoost")])
def test_scans_match_scene_truth(rig: Callable[..., Rig], model: str, mode: str) -> None:
    r = rig(model, scan_mode=mode, frame_id="front")
    r.collect(2, timeout=10.0)           # grid sized from the first turn, period settled
    scans = r.collect(4)
    st = r.node._supervisor.status
    assert st.mode.name == mode and st.checksum_failures == 0
    period = st.mode.us_per_sample * 1e-6
    spread = 0.0
    if mode == "Sensitivity":   # 0x84 compensation depends on the distance (room ranges seen)
        seen = np.concatenate([t.range_m[np.isfinite(t.range_m)] for t in list(r.device.truth)[-200:]])
        off = ultra_angle_offset_deg(np.round(seen * 4000.0))
        spread = float(off.max() - off.min())
    writes = np.array(r.emu.writes)
    emulator_late = float(np.median(writes[:, 1] - writes[:, 0]))
    transport = emulator_late + pty_delivery_latency()
    TIME_ERRORS.clear()
    _check_against_truth(r, scans, period, spread, transport)
    bias, worst = np.median([e[0] for e in TIME_ERRORS]), max(e[1] for e in TIME_ERRORS)
    print(f"{model} {mode}: T {period * 1e6:.1f} us, stamp bias {bias * 1e6:.0f} us, worst {worst * 1e6:.0f} us, "
          f"transport {transport * 1e6:.0f} us (emulator {emulator_late * 1e6:.0f}), "
          f"compensation spread {spread / (360.0 / scans[0].scan_time) * 1e6:.0f} us")
    assert scans[0].header.frame_id == "front"


def test_faults_node_survives_and_reconnects(rig: Callable[..., Rig]) -> None:
    r = rig("A2", scan_mode="Express", watchdog_timeout=0.4)
    r.collect(3)
    r.emu.inject_garbage(bytes(range(256)) * 2)
    r.emu.corrupt(4)
    r.collect(5)
    st = r.node._supervisor.status
    assert st.checksum_failures >= 1 and st.discarded_bytes >= 512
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
    assert r.spin_until(lambda: any(
        kv.key == "reconnects" and int(kv.value) >= 2 for d in r.diag for s in d.status for kv in s.values), 3.0)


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
    r.node._supervisor.shutdown()
    assert r.device.rpm == 0 and r.device.mode is None


def test_bad_parameters_rejected_with_reason(ros_context: object) -> None:
    with pytest.raises(ParameterError, match="serial_baudrate.*must be 0"):
        RplidarNode(context=ros_context, parameter_overrides=[Parameter("serial_baudrate", value=1234)])
    with pytest.raises(ParameterError, match="samples_per_scan"):
        RplidarNode(context=ros_context, parameter_overrides=[Parameter("samples_per_scan", value=3)])


def test_unknown_mode_falls_back_to_typical(rig: Callable[..., Rig]) -> None:
    r = rig("A1", scan_mode="NoSuchMode")
    r.collect(1)
    assert r.node._supervisor.status.mode.name == "Sensitivity"
