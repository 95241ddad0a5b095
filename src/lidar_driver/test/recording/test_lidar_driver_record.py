"""record over real DDS: a live publisher with known messages, `record` in a
subprocess, Ctrl-C, and the bag read back must hold exactly those messages."""
from __future__ import annotations

import os
import signal
import subprocess
from pathlib import Path

import numpy as np
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import LaserScan
from std_msgs.msg import String

from lidar_driver.recording import Recording, read_scans
from lidar_driver.scan import Scan
from lidar_driver.scan_msg import scan_to_msg

RECORD = Path(__file__).resolve().parents[4] / "install/lidar_driver/lib/lidar_driver/record"
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


def test_record_live_topics_and_read_back(tmp_path: Path, ros_context: object, spin_until) -> None:
    node = Node("talker", context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    pose = node.create_publisher(String, "/multi_calib/extrinsics", LATCHED)
    pose.publish(String(data="front: [0, 0, 0]"))  # before the recorder exists: latched
    scans_pub = node.create_publisher(LaserScan, "/front/scan", RELIABLE)
    rng = np.random.default_rng(5)
    truth = [Scan("front", 20.0 + 0.1 * k, 0.0, -0.0175, 2.8e-4, 0.1, 0.15, 12.0, rng.uniform(0.2, 11.0, 360))
             for k in range(20)]
    out = tmp_path / "session"
    proc = subprocess.Popen([str(RECORD), "-o", str(out)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, env=os.environ.copy())
    try:
        assert spin_until(executor, lambda: scans_pub.get_subscription_count() > 0
                          and pose.get_subscription_count() > 0)
        late = node.create_publisher(String, "/gait/late", RELIABLE)  # appears after the recorder started
        assert spin_until(executor, lambda: late.get_subscription_count() > 0)
        sent = [scan_to_msg(s) for s in truth]
        for msg in sent:
            scans_pub.publish(msg)
            executor.spin_once(timeout_sec=0.01)
        late.publish(String(data="late"))
        spin_until(executor, lambda: False, timeout=1.5)  # let reliable delivery finish
    finally:
        proc.send_signal(signal.SIGINT)
        log, _ = proc.communicate(timeout=30)
        node.destroy_node()
    assert proc.returncode == 0, log
    got = list(read_scans(out, ["/front/scan"]))
    assert len(got) == len(truth)
    for (_, s), want in zip(got, truth):
        np.testing.assert_array_equal(s.ranges, want.ranges.astype(np.float32))
        assert abs(s.stamp - want.stamp) < 1e-9
    rec = Recording(out)
    data = {m.topic: [] for m in rec.messages()}
    for m in rec.messages():
        data[m.topic].append(m)
    assert [m.data for m in data["/front/scan"]] == [serialize_message(m) for m in sent]  # byte for byte
    assert [rec.deserialize(m).data for m in data["/multi_calib/extrinsics"]] == ["front: [0, 0, 0]"]
    assert rec.channels["/multi_calib/extrinsics"].latched
    assert [rec.deserialize(m).data for m in data["/gait/late"]] == ["late"]
    assert "/rosout" not in data


def test_record_refuses_existing_output(tmp_path: Path) -> None:
    result = subprocess.run([str(RECORD), "-o", str(tmp_path)], capture_output=True, text=True, timeout=30)
    assert result.returncode == 2 and "exists already" in result.stderr


def test_record_logs_the_node_clock_under_sim_time(tmp_path: Path, ros_context: object, spin_until) -> None:
    """With use_sim_time the log times are the /clock values (epoch-sized: an
    integer check), a latched message published before the first /clock is
    logged at that first /clock, and the metadata names ros_distro jazzy."""
    node = Node("clock_talker", context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    latched = node.create_publisher(String, "/calib/result", LATCHED)
    latched.publish(String(data="before any clock"))
    clock = node.create_publisher(Clock, "/clock", RELIABLE)
    data = node.create_publisher(String, "/gait/note", RELIABLE)
    out = tmp_path / "session"
    proc = subprocess.Popen([str(RECORD), "-o", str(out), "--ros-args", "-p", "use_sim_time:=true"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=os.environ.copy())
    t0 = 1_700_000_000_123_456_789
    times = [t0 + k * 100_000_000 for k in range(5)]
    try:
        ok = spin_until(executor, lambda: latched.get_subscription_count() > 0 and data.get_subscription_count() > 0
                          and clock.get_subscription_count() > 0)
        assert ok, (latched.get_subscription_count(), data.get_subscription_count(), clock.get_subscription_count())
        spin_until(executor, lambda: False, timeout=1.0)   # the latched sample reaches the recorder first
        for k, t in enumerate(times):
            c = Clock()
            c.clock.sec, c.clock.nanosec = divmod(t, 1_000_000_000)
            clock.publish(c)
            spin_until(executor, lambda: False, timeout=0.5)   # the recorder's clock takes it before the data
            data.publish(String(data=f"note {k}"))
            spin_until(executor, lambda: False, timeout=0.1)
        spin_until(executor, lambda: False, timeout=1.0)
    finally:
        proc.send_signal(signal.SIGINT)
        log, _ = proc.communicate(timeout=30)
        node.destroy_node()
    assert proc.returncode == 0, log
    rec = Recording(out)
    got: dict[str, list] = {"/calib/result": [], "/gait/note": []}
    for m in rec.messages(list(got)):
        got[m.topic].append((m.log_time_ns, rec.deserialize(m).data))
    assert got["/calib/result"] == [(times[0], "before any clock")]
    assert got["/gait/note"] == [(t, f"note {k}") for k, t in enumerate(times)]
    assert "ros_distro: jazzy" in (out / "metadata.yaml").read_text()

