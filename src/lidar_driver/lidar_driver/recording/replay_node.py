"""``replay``: play a recording into the graph (rosbag2 sqlite3/mcap, plain
.mcap, ROS 1 .bag) at the recorded pace scaled by ``--rate``, with /clock.

    replay <recording> [--topics T ...] [--remap from:=to ...] [--rate R]
           [--start-offset S] [--loop] [--fast] [--no-clock] [--delay D]
           [--wait-subscribers TIMEOUT [--min-subscribers K]]

``--topics`` may also come before the recording (``replay --topics T ... <recording>``);
a topic the recording lacks is named with the topics it has (exit 2).

CDR payloads are published as stored (``Publisher.publish(bytes)``, no decode
and encode round trip); ROS 1 payloads are converted to the ROS 2 definition
of the type first.  Before each data message a rosgraph_msgs/Clock with the
message's log time is published, so nodes with ``use_sim_time`` follow the
recording.  A LaserScan whose payload does not decode is not published: it is
logged (topic, index, log time, reason), counted, and playing goes on.  A
damaged recording (storage damage) plays up to the damage, then the node logs
where it broke and exits with code 1.
"""
from __future__ import annotations

import argparse
import importlib
import sys
import threading
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock

from lidar_driver.node_runtime import FinishingNode, run_node
from lidar_driver.recording.channels import LASER_SCAN, Channel, RawMessage
from lidar_driver.recording.errors import RecordingDamaged, RecordingError, SkippedMessage
from lidar_driver.recording.reader import Recording, decode_or_skip


@dataclass
class ReplayOptions:
    """What to replay and how: recording, topics, remaps, rate, start offset, loop, clock, waits."""
    recording: Path
    topics: list[str] | None = None
    remap: dict[str, str] = field(default_factory=dict)
    rate: float = 1.0
    start_offset: float = 0.0
    loop: bool = False
    fast: bool = False
    clock: bool = True
    delay: float = 0.5
    wait_subscribers: float = 0.0
    min_subscribers: int = 1


def parse_remaps(pairs: Iterable[str]) -> dict[str, str]:
    """``from:=to`` topic remaps as a dict; a pair without ``:=`` is an error."""
    out = {}
    for pair in pairs:
        src, sep, dst = pair.partition(":=")
        if not sep or not src or not dst:
            raise ValueError(f"--remap {pair!r}: expected from:=to")
        out[src] = dst
    return out


def parse_args(argv: Sequence[str]) -> ReplayOptions:
    """The replay command line (before --ros-args) as ReplayOptions."""
    p = argparse.ArgumentParser(prog="replay", description=__doc__.split("\n\n")[0])
    p.add_argument("recording", type=Path, nargs="?",
                   help="rosbag2 directory (sqlite3 or mcap), .mcap, .db3 or ROS 1 .bag; before or after --topics")
    p.add_argument("--topics", nargs="+", action="extend", default=None, metavar="T",
                   help="recorded topics to play (default all); each must be in the recording")
    p.add_argument("--remap", nargs="+", default=[], metavar="FROM:=TO")
    p.add_argument("--rate", type=float, default=1.0, help="pace factor (2 = twice as fast)")
    p.add_argument("--start-offset", type=float, default=0.0, help="skip the first S seconds")
    p.add_argument("--loop", action="store_true", help="start again from the beginning at the end (until Ctrl-C)")
    p.add_argument("--fast", action="store_true", help="as fast as possible")
    p.add_argument("--no-clock", action="store_true", help="do not publish /clock")
    p.add_argument("--delay", type=float, default=0.5, help="seconds to wait for discovery first")
    p.add_argument("--wait-subscribers", type=float, default=0.0, metavar="TIMEOUT",
                   help="first wait (up to TIMEOUT s) until every played topic has --min-subscribers")
    p.add_argument("--min-subscribers", type=int, default=1, metavar="K",
                   help="subscribers each played topic needs before playing starts (with --wait-subscribers; "
                        "e.g. 2 for a consumer and a recorder)")
    a = p.parse_args(list(argv))
    if a.recording is None:
        if not a.topics or len(a.topics) < 2:
            p.error("the recording is required")
        a.recording = Path(_recording_among(a.topics))
        a.topics.remove(str(a.recording))
    if not a.rate > 0:
        p.error(f"--rate {a.rate}: must be > 0")
    if a.start_offset < 0 or a.delay < 0:
        p.error("--start-offset and --delay must be >= 0")
    if a.min_subscribers < 1:
        p.error(f"--min-subscribers {a.min_subscribers}: must be >= 1")
    try:
        remap = parse_remaps(a.remap)
    except ValueError as exc:
        p.error(str(exc))
    return ReplayOptions(a.recording, a.topics, remap, a.rate, a.start_offset, a.loop, a.fast,
                         not a.no_clock, a.delay, a.wait_subscribers, a.min_subscribers)


def _recording_among(values: list[str]) -> str:
    """The recording among the values ``--topics`` took when it came first
    (``replay --topics /a /b REC``): the one that is a path on disk, else the last."""
    on_disk = [v for v in values if Path(v).exists()]
    return on_disk[0] if len(on_disk) == 1 else values[-1]


def missing_topics(opts: ReplayOptions, channels: dict[str, Channel]) -> str | None:
    """Why ``--topics`` cannot be played from a recording with ``channels``
    (the topics it lacks and those it has), None when it has them all."""
    missing = [t for t in opts.topics or () if t not in channels]
    if not missing:
        return None
    present = ", ".join(f"{t} [{c.msgtype}]" for t, c in sorted(channels.items())) or "none"
    return (f"{opts.recording} has no topic {', '.join(missing)} (--topics); "
            f"its topics: {present}")


def message_class(msgtype: str) -> type:
    """'pkg/msg/Type' -> the rclpy message class pkg.msg.Type."""
    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def qos_for(channel: Channel) -> QoSProfile:
    """Sensor data for scans, transient local for latched topics, reliable otherwise."""
    if channel.latched:
        return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
    if channel.msgtype == LASER_SCAN or channel.reliable is False:
        return qos_profile_sensor_data
    return QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


def wall_offset(log_time_ns: int, first_ns: int, rate: float) -> float:
    """Wall seconds after the start at which a message is due: (t - t0) / rate."""
    return (log_time_ns - first_ns) * 1e-9 / rate


def paced(messages: Iterable[RawMessage], opts: ReplayOptions, stop: threading.Event) -> Iterator[RawMessage]:
    """Messages from ``start_offset`` on, each released at its due wall time."""
    first: int | None = None
    offset_ns = round(opts.start_offset * 1_000_000_000)
    start = time.monotonic()
    for msg in messages:
        if first is None:
            first = msg.log_time_ns + offset_ns   # integer nanoseconds: a float is 256 ns coarse at 1.4e18
        if msg.log_time_ns < first:
            continue
        if not opts.fast:
            due = wall_offset(msg.log_time_ns, first, opts.rate)
            if stop.wait(max(0.0, start + due - time.monotonic())):
                return
        if stop.is_set():
            return
        yield msg


MAX_SKIPPED_KEPT = 100
"""undecodable messages named in the log and kept in ``ReplayNode.skipped``; the rest are only counted"""


class ReplayNode(FinishingNode):
    """Publishes a recording; ``play()`` runs one pass (or loops) and returns
    the number of messages published."""

    def __init__(self, opts: ReplayOptions, recording: Recording | None = None, **kwargs: Any) -> None:
        super().__init__("replay", **kwargs)
        self.opts = opts
        self.recording = Recording(opts.recording) if recording is None else recording
        self.stop = threading.Event()
        self.damage: RecordingDamaged | None = None
        self.skipped: list[SkippedMessage] = []
        """undecodable LaserScans not published (the first MAX_SKIPPED_KEPT of them)"""
        self.skipped_count = 0
        self._scan_index: dict[str, int] = {}
        self._pubs: dict[str, Any] = {}
        self._skipped: set[str] = set()
        self._clock = self.create_publisher(Clock, "/clock", 10) if opts.clock else None
        for topic, channel in self.recording.topics().items():
            if opts.topics is None or topic in opts.topics:
                self._publisher(RawMessage(topic, channel.msgtype, 0, b"", channel))

    def _publisher(self, msg: RawMessage) -> Any | None:
        pub = self._pubs.get(msg.topic)
        if pub is None and msg.topic not in self._skipped:
            try:
                cls = message_class(msg.msgtype)
            except (ImportError, AttributeError, ValueError):
                self.get_logger().error(f"{msg.topic}: message type {msg.msgtype} is not installed; topic skipped")
                self._skipped.add(msg.topic)
                return None
            out = self.opts.remap.get(msg.topic, msg.topic)
            pub = self._pubs[msg.topic] = self.create_publisher(cls, out, qos_for(msg.channel))
        return pub

    def _undecodable(self, msg: RawMessage) -> bool:
        """A LaserScan that does not decode: logged, counted, not published
        (a subscriber would drop it with an anonymous middleware error)."""
        if msg.msgtype != LASER_SCAN:
            return False
        index = self._scan_index[msg.topic] = self._scan_index.get(msg.topic, -1) + 1
        bad = decode_or_skip(self.recording, msg, index)
        if not isinstance(bad, SkippedMessage):
            return False
        self.skipped_count += 1
        if len(self.skipped) < MAX_SKIPPED_KEPT:
            self.skipped.append(bad)
            self.get_logger().warning(f"{bad} ({self.skipped_count} skipped so far)")
        return True

    def _publish(self, msg: RawMessage) -> bool:
        pub = self._publisher(msg)
        if pub is None or self._undecodable(msg):
            return False
        if self._clock is not None:
            c = Clock()
            c.clock.sec, c.clock.nanosec = divmod(msg.log_time_ns, 1_000_000_000)
            self._clock.publish(c)
        pub.publish(self.recording.cdr(msg))
        return True

    def _wait_for_subscribers(self) -> None:
        deadline = time.monotonic() + self.opts.wait_subscribers
        while not self.stop.is_set() and time.monotonic() < deadline:
            if all(p.get_subscription_count() >= self.opts.min_subscribers for p in self._pubs.values()):
                return
            self.stop.wait(0.05)
        lonely = {t: p.get_subscription_count() for t, p in self._pubs.items()
                  if p.get_subscription_count() < self.opts.min_subscribers}
        if lonely:
            self.get_logger().warning(f"fewer than {self.opts.min_subscribers} subscribers after "
                                      f"{self.opts.wait_subscribers} s: {lonely}; playing anyway")

    def play(self) -> int:
        """Publish the recording's messages at their recorded pace (scaled by the rate) until it ends or stop is set; the exit code."""
        if self.opts.wait_subscribers > 0:
            self._wait_for_subscribers()
        if self.opts.delay and self.stop.wait(self.opts.delay):
            return 0
        count = 0
        while not self.stop.is_set():
            self._scan_index.clear()
            try:
                for msg in paced(self.recording.messages(self.opts.topics), self.opts, self.stop):
                    count += self._publish(msg)
            except RecordingDamaged as exc:
                self.damage = exc
                self.get_logger().error(f"stopped at the damage after {count} messages{self._skip_note()}: {exc}")
                return count
            if not self.opts.loop:
                break
        self.get_logger().info(f"replayed {count} messages from {self.opts.recording}{self._skip_note()}")
        return count

    def _skip_note(self) -> str:
        return f", {self.skipped_count} undecodable LaserScans skipped" if self.skipped_count else ""

    def start(self) -> None:
        """Play in a thread, then shut the context down so the spin returns."""
        def run() -> None:
            self.play()
            if not self.stop.is_set():
                self.context.try_shutdown()
        self._worker = threading.Thread(target=run, name="replay", daemon=True)
        self._worker.start()

    def finish(self) -> None:
        """Stop the replay thread."""
        self.stop.set()
        worker = getattr(self, "_worker", None)
        if worker is not None and worker is not threading.current_thread():
            worker.join(timeout=2.0)


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``replay``: plays the recording once (or looped); exit code 0, 2 on bad input."""
    argv = list(sys.argv if args is None else args)
    cut = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
    own, ros = argv[1:cut], argv[:1] + argv[cut:]  # from:=to pairs are ours, not rcl remaps
    try:
        opts = parse_args(own)
        recording = Recording(opts.recording)
        problem = missing_topics(opts, recording.topics()) if opts.topics else None
    except RecordingError as exc:
        print(f"replay: {exc}", file=sys.stderr)
        return 2
    if problem is not None:
        print(f"replay: {problem}", file=sys.stderr)
        return 2
    nodes: list[ReplayNode] = []

    def factory() -> ReplayNode:
        nodes.append(ReplayNode(opts, recording))
        nodes[0].start()
        return nodes[0]

    code = run_node(factory, ros)
    return code or (1 if nodes and nodes[0].damage else 0)


if __name__ == "__main__":
    sys.exit(main())
