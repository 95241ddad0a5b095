"""replay over real DDS: a subprocess `replay` publishes a recording written
with known content; an in-process subscriber must get the same bytes in the
same order, and /clock carrying exactly the recorded log times."""
from __future__ import annotations

import os
import subprocess
import threading
from pathlib import Path

import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import LaserScan
from std_msgs.msg import String

from lidar_driver.recording import Channel, RawMessage, Recording, RecordingWriter
from lidar_driver.recording.replay_node import ReplayOptions, paced, parse_args, parse_remaps, wall_offset
from lidar_driver.scan import Scan

REPLAY = Path(__file__).resolve().parents[4] / "install/lidar_driver/lib/lidar_driver/replay"
REAL = Path(os.environ["GAIT_REAL_SCANS"])


def write_walk(path: Path, n: int = 20) -> Path:
    rng = np.random.default_rng(3)
    with RecordingWriter(path) as w:
        w.add_topic("/note", "std_msgs/msg/String")
        w.write_message("/note", int(49.95e9), w.typestore.types["std_msgs/msg/String"](data="go"))
        for k in range(n):
            w.write_scan("/front/scan", Scan("front", 50.0 + 0.1 * k, 0.0, -0.0175, 2.8e-4, 0.1, 0.15, 12.0,
                                             rng.uniform(0.2, 11.0, 360)))
    return path


class Listener:
    """Raw subscriptions, spun in a thread for the duration of a replay."""

    def __init__(self, context: object, topics: dict[str, type], sim_time: bool = False) -> None:
        overrides = [Parameter("use_sim_time", value=sim_time)]
        self.node = Node("listener", context=context, parameter_overrides=overrides)
        self.got: dict[str, list[bytes]] = {t: [] for t in topics}
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
        for topic, cls in topics.items():
            self.node.create_subscription(cls, topic, lambda m, t=topic: self.got[t].append(m), qos, raw=True)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.done = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while not self.done.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def run(self, *args: str) -> subprocess.CompletedProcess:
        try:
            return subprocess.run([str(REPLAY), *args], capture_output=True, text=True, timeout=60,
                                  env=os.environ.copy())
        finally:
            self.executor.spin_once(timeout_sec=0.3)
            self.done.set()
            self.thread.join()

    def close(self) -> None:
        self.node.destroy_node()


def same_payload(got: bytes, want: bytes) -> bool:
    """Equal bytes, up to the zero padding DDS adds to a 4-byte boundary."""
    pad = got[len(want):]
    return got[:len(want)] == want and len(pad) < 4 and not pad.strip(b"\0")


def clock_ns(raw: bytes) -> int:
    c = deserialize_message(raw, Clock)
    return c.clock.sec * 1_000_000_000 + c.clock.nanosec


def test_wall_offset_is_log_time_over_rate() -> None:
    assert wall_offset(3_500_000_000, 1_500_000_000, 4.0) == pytest.approx(0.5, abs=1e-12)
    assert parse_remaps(["/a:=/b"]) == {"/a": "/b"}
    with pytest.raises(ValueError, match="from:=to"):
        parse_remaps(["/a=/b"])
    with pytest.raises(SystemExit):
        parse_args(["x.mcap", "--rate", "0"])
    with pytest.raises(SystemExit):
        parse_args(["x.mcap", "--wait-subscribers", "5", "--min-subscribers", "0"])
    assert parse_args(["x.mcap", "--wait-subscribers", "5", "--min-subscribers", "2"]).min_subscribers == 2


def test_paced_compares_integer_nanoseconds() -> None:
    """At epoch log times a float is 256 ns coarse: float(t0) lies above t0
    here, so a float comparison would drop the first message (and the one on
    the start offset's boundary)."""
    t0 = 1_400_000_000_000_000_200
    assert float(t0) > t0
    ch = Channel("/a", "std_msgs/msg/String")
    msgs = [RawMessage("/a", ch.msgtype, t0 + k * 100_000_000, b"", ch) for k in range(10)]
    got = list(paced(msgs, ReplayOptions(Path("x"), fast=True), threading.Event()))
    assert [m.log_time_ns for m in got] == [m.log_time_ns for m in msgs]
    got = list(paced(msgs, ReplayOptions(Path("x"), fast=True, start_offset=0.5), threading.Event()))
    assert [m.log_time_ns for m in got] == [m.log_time_ns for m in msgs[5:]]


def test_paced_plays_every_message_of_a_real_bag() -> None:
    msgs = list(Recording(REAL / "positive_2.bag").messages())
    assert len(msgs) == 243
    assert len(list(paced(msgs, ReplayOptions(REAL / "positive_2.bag", fast=True), threading.Event()))) == 243


def test_topics_before_or_after_the_recording(tmp_path: Path) -> None:
    bag = write_walk(tmp_path / "walk")
    for argv in (["--topics", "/front/scan", "/note", str(bag)], [str(bag), "--topics", "/front/scan", "/note"],
                 ["--topics", "/front/scan", str(bag), "--topics", "/note", "--rate", "2"]):
        opts = parse_args(argv)
        assert (opts.recording, opts.topics) == (bag, ["/front/scan", "/note"]), argv
    with pytest.raises(SystemExit):
        parse_args(["--topics", "/front/scan"])
    help_text = subprocess.run([str(REPLAY), "--help"], capture_output=True, text=True, timeout=30).stdout
    assert "rosbag2 directory" in help_text and "start again from the beginning" in help_text


def test_replay_names_a_topic_the_recording_lacks(tmp_path: Path) -> None:
    bag = write_walk(tmp_path / "walk")
    result = subprocess.run([str(REPLAY), str(bag), "--topics", "/front/scan", "/nope"],
                            capture_output=True, text=True, timeout=30)
    assert result.returncode == 2, result.stderr
    line = result.stderr.strip()
    assert "\n" not in line and "Traceback" not in line
    assert "has no topic /nope" in line
    assert "/front/scan [sensor_msgs/msg/LaserScan]" in line and "/note [std_msgs/msg/String]" in line


def test_replay_same_bytes_clock_and_remap(tmp_path: Path, ros_context: object) -> None:
    bag = write_walk(tmp_path / "walk")
    recorded = list(Recording(bag).messages())
    scans = [m for m in recorded if m.topic == "/front/scan"]
    listener = Listener(ros_context, {"/x/scan": LaserScan, "/note": String, "/clock": Clock}, sim_time=True)
    try:
        result = listener.run(str(bag), "--rate", "4", "--wait-subscribers", "30", "--delay", "1", "--remap", "/front/scan:=/x/scan")
        assert result.returncode == 0, result.stderr
        assert listener.got["/x/scan"] == [m.data for m in scans]  # byte for byte, in order
        assert len(listener.got["/note"]) == 1 and same_payload(listener.got["/note"][0], recorded[0].data)
        clocks = [clock_ns(c) for c in listener.got["/clock"]]
        assert clocks == sorted(clocks) and clocks == [m.log_time_ns for m in recorded]
        # the use_sim_time node's clock follows /clock: it is at the last log time
        assert listener.node.get_clock().now().nanoseconds == recorded[-1].log_time_ns
    finally:
        listener.close()


def test_replay_ros1_bag_from_offset(ros_context: object) -> None:
    """Scans of a real ROS 1 bag from 29 s on, converted to ROS 2 CDR: the
    fields equal the ROS 1 deserialisation of the same messages."""
    rec = Recording(REAL / "positive_2.bag")
    msgs = list(rec.messages())
    tail = [m for m in msgs if m.log_time_ns >= msgs[0].log_time_ns + 29_000_000_000]
    listener = Listener(ros_context, {"right_scan": LaserScan})
    try:
        result = listener.run(str(REAL / "positive_2.bag"), "--start-offset", "29", "--rate", "2",
                              "--wait-subscribers", "30", "--delay", "1", "--no-clock")
        assert result.returncode == 0, result.stderr
        got = [deserialize_message(b, LaserScan) for b in listener.got["right_scan"]]
        assert len(got) == len(tail) > 10
        for g, m in zip(got, tail):
            want = rec.deserialize(m)
            assert (g.header.stamp.sec, g.header.stamp.nanosec) == (want.header.stamp.sec, want.header.stamp.nanosec)
            np.testing.assert_array_equal(np.asarray(g.ranges), want.ranges)
    finally:
        listener.close()


def test_replay_truncated_plays_to_damage_and_says_where(tmp_path: Path, ros_context: object) -> None:
    bag = write_walk(tmp_path / "walk")
    full = [m.data for m in Recording(bag).messages(["/front/scan"])]
    data = next(bag.glob("*.mcap")).read_bytes()
    cut = data.index(full[12]) + 100  # inside scan 12
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(data[:cut])
    listener = Listener(ros_context, {"/front/scan": LaserScan})
    try:
        result = listener.run(str(broken), "--topics", "/front/scan", "--fast", "--wait-subscribers", "30", "--delay", "1")
        assert result.returncode == 1
        assert "damaged at byte offset" in result.stderr and str(broken) in result.stderr
        assert listener.got["/front/scan"] == full[:12]
    finally:
        listener.close()


def test_replay_rejects_missing_recording(tmp_path: Path) -> None:
    result = subprocess.run([str(REPLAY), str(tmp_path / "none.mcap")], capture_output=True, text=True, timeout=30)
    assert result.returncode == 2 and "does not exist" in result.stderr


def test_replay_skips_undecodable_scans_and_names_them(tmp_path: Path, ros_context: object) -> None:
    """Scans 4 and 11 of the walk get a ranges count of 0x7FFFFFF0 in the stored file:
    the replay publishes every other scan byte for byte, names the two (topic, index,
    log time) and ends normally (exit 0)."""
    bag = write_walk(tmp_path / "walk")
    scans = list(Recording(bag).messages(["/front/scan"]))
    f = next(bag.glob("*.mcap"))
    data = f.read_bytes()
    bad = (4, 11)
    count = (360).to_bytes(4, "little")
    for k in bad:
        p = scans[k].data
        at = p.index(count)
        data = data.replace(p, p[:at] + (0x7FFFFFF0).to_bytes(4, "little") + p[at + 4:], 1)
    f.write_bytes(data)
    listener = Listener(ros_context, {"/front/scan": LaserScan, "/note": String})   # every played topic heard
    try:
        result = listener.run(str(bag), "--fast", "--wait-subscribers", "30", "--delay", "1", "--no-clock")
        assert result.returncode == 0, result.stderr
        assert "playing anyway" not in result.stderr, result.stderr
        assert listener.got["/front/scan"] == [m.data for k, m in enumerate(scans) if k not in bad]
        for k in bad:
            assert (f"/front/scan message {k} (log time {scans[k].log_time_ns * 1e-9:.9f} s) does not decode"
                    in result.stderr), result.stderr
        assert "2 undecodable LaserScans skipped" in result.stderr
    finally:
        listener.close()
