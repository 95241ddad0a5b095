"""``record``: write the running graph's topics to rosbag2 (mcap storage).

    record -o <dir> [topics ...]      (no topics: every topic in the graph)

Types are discovered from the graph (``get_topic_names_and_types``, polled so
topics that appear later are picked up); each topic is subscribed raw and its
CDR bytes are written as received.  A message's log time is the node's clock
at its arrival: wall time, or with ``--ros-args -p use_sim_time:=true`` the
last /clock received (under a replay the replayed log times; gait_graph sets it
for ``--record`` with a replay source); messages that arrive before the first
/clock are written with its time.  The metadata names ``ros_distro: jazzy``.  Latched
(transient-local) publishers, such as the calibration's pose and parameter
topics, are subscribed transient-local so their last sample is recorded too.
Ctrl-C closes the bag cleanly.
"""
from __future__ import annotations

import argparse
import sys
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from lidar_driver.node_runtime import FinishingNode, ParameterSet, run_node
from lidar_driver.param_spec import ParamSpec, first_paragraph, format_parameters
from lidar_driver.recording.errors import RecordingError
from lidar_driver.recording.replay_node import message_class
from lidar_driver.recording.writer import RecordingWriter

IGNORED = {"/rosout", "/parameter_events"}
ROS_DISTRO = "jazzy"
"""the distribution named in the metadata of the recordings ``record`` writes"""
PARAMETERS = (
    ParamSpec("discovery_period", 0.5, "seconds between graph polls for new topics", bounds=(0.01, 10.0),
              validator=lambda v: None if 0.01 <= v <= 10 else "must be in [0.01, 10] s"),
)
"""``record``'s ROS parameters (after ``--ros-args``)."""


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    """The record command line (output path, topics, --include-rosout) before --ros-args."""
    p = argparse.ArgumentParser(prog="record", description=first_paragraph(__doc__),
                                epilog=format_parameters(PARAMETERS),
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("-o", "--output", type=Path, required=True, help="new rosbag2 directory")
    p.add_argument("topics", nargs="*", help="topics to record (default: all)")
    p.add_argument("--include-rosout", action="store_true", help="also record /rosout and /parameter_events")
    return p.parse_args(list(argv))


class RecordNode(FinishingNode):
    """Subscribes to every discovered topic (or the given ones) and writes each raw message, stamped with
    the node clock at its arrival (sim time under use_sim_time), to a recording."""
    def __init__(self, output: Path, topics: Sequence[str] = (), include_rosout: bool = False,
                 **kwargs: Any) -> None:
        super().__init__("record", **kwargs)
        params = ParameterSet(self)
        period = params.declare_all(PARAMETERS)["discovery_period"]
        self.writer: RecordingWriter | None = RecordingWriter(output, ros_distro=ROS_DISTRO)
        self._before_clock: list[tuple[str, bytes]] = []
        """messages received under use_sim_time before the first /clock"""
        self.wanted = set(topics) or None
        self.ignored = set() if include_rosout else IGNORED
        self.counts: dict[str, int] = {}
        self._lock = threading.Lock()
        self._subs: dict[str, Any] = {}
        self.discover()
        self.create_timer(period, self.discover, clock=Clock(clock_type=ClockType.STEADY_TIME))   # sim time may stand still
        self.get_logger().info(f"recording {'all topics' if self.wanted is None else sorted(self.wanted)} "
                               f"to {output}")

    def _qos(self, topic: str) -> QoSProfile:
        infos = self.get_publishers_info_by_topic(topic)
        latched = bool(infos) and all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
        reliable = bool(infos) and all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
        return QoSProfile(depth=100,
                          reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)

    def discover(self) -> None:
        """Subscribe to the topics that appeared since the last look (each once it has a publisher, to learn its QoS)."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs or topic in self.ignored or (self.wanted and topic not in self.wanted):
                continue
            if len(types) != 1:
                self.get_logger().warning(f"{topic} has several types {types}; not recorded")
                self._subs[topic] = None
                continue
            if not self.get_publishers_info_by_topic(topic):
                continue  # only subscribers so far: wait for a publisher to learn its QoS
            self._subscribe(topic, types[0])

    def _subscribe(self, topic: str, msgtype: str) -> None:
        qos = self._qos(topic)
        try:
            cls = message_class(msgtype)
            with self._lock:
                if self.writer is None:   # closed
                    return
                self.writer.add_topic(topic, msgtype, latched=qos.durability == DurabilityPolicy.TRANSIENT_LOCAL,
                                      reliable=qos.reliability == ReliabilityPolicy.RELIABLE)
        except (ImportError, AttributeError, RecordingError) as exc:
            self.get_logger().error(f"{topic} ({msgtype}) cannot be recorded: {exc}")
            self._subs[topic] = None
            return
        self.counts[topic] = 0
        self._subs[topic] = self.create_subscription(cls, topic, lambda raw, t=topic: self._write(t, raw),
                                                     qos, raw=True)
        self.get_logger().info(f"recording {topic} [{msgtype}]")

    def _write(self, topic: str, raw: bytes) -> None:
        with self._lock:
            if self.writer is None:
                return
            clock = self.get_clock()
            now = clock.now().nanoseconds
            if now == 0 and getattr(clock, "ros_time_is_active", False):   # sim time, no /clock yet
                self._before_clock.append((topic, raw))
                return
            self._flush_before_clock(now)
            self.writer.write(topic, now, raw)
            self.counts[topic] += 1

    def _flush_before_clock(self, now: int) -> None:
        assert self.writer is not None
        for topic, raw in self._before_clock:
            self.writer.write(topic, now, raw)
            self.counts[topic] += 1
        self._before_clock.clear()

    def close(self) -> None:
        """Close the recording (idempotent) and log the message count of each topic."""
        with self._lock:
            if self.writer is not None:
                if self._before_clock:
                    self.get_logger().warning(f"use_sim_time but no /clock received: {len(self._before_clock)} "
                                              "messages written at log time 0")
                    self._flush_before_clock(0)
                self.writer.close()
                self.get_logger().info(f"closed {self.writer.path}: {self.counts}")
                self.writer = None

    def finish(self) -> None:
        """Close the recording."""
        self.close()


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``record``: records until Ctrl-C; exit code 0, 2 on bad arguments."""
    argv = list(sys.argv if args is None else args)
    cut = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
    opts = parse_args(argv[1:cut])
    if opts.output.exists():
        what = "a directory" if opts.output.is_dir() else "a file"
        print(f"record: -o {opts.output}: exists already ({what}); expected the path of a new recording directory",
              file=sys.stderr)
        return 2
    try:   # the recording's parent, before the node starts: no traceback from the writer
        opts.output.absolute().parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f"record: -o {opts.output}: cannot create its parent directory ({exc.strerror or exc})",
              file=sys.stderr)
        return 2
    return run_node(lambda: RecordNode(opts.output, opts.topics, opts.include_rosout), argv[:1] + argv[cut:])


if __name__ == "__main__":
    sys.exit(main())
