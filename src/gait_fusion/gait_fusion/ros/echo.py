"""``gait_echo``: print the gait topics as lines of text or JSON, for machines
without ``ros2 topic echo``.

    gait_echo [TOPIC ...] [--json] [--count N] [--wait S]

Default topics: ``/gait/steps/left``, ``/gait/steps/right`` (foot contacts,
geometry_msgs/PointStamped) and ``/gait/parameters`` (one
diagnostic_msgs/DiagnosticArray per update: a ``gait/step/<side>`` status per
released step and the ``gait/walk`` summary).  Any other topic of the graph is
accepted: the types of ../shared/ARCHITECTURE.md's topics are known by name
(``/gait/<side>/path``, ``/gait/<side>/state``, ``/gait/markers``,
``/diagnostics``, ``/<s>/legs/<side>``, ``/<s>/scan``), any other topic's type
is read from the graph once a publisher appears.

Text: one line per message (a DiagnosticArray: one line per status), the
topic first.  ``--json``: one JSON object per line, ``{"topic", "type",
"stamp", "message"}`` with the message's fields (a DiagnosticStatus' values
as a ``{key: value}`` mapping, numbers as numbers).  ``--count N`` exits after
N messages; Ctrl-C or SIGTERM exits 0.
"""
from __future__ import annotations

import argparse
import json
import math
import re
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

DEFAULT_TOPICS = ("/gait/steps/left", "/gait/steps/right", "/gait/parameters")
KNOWN_TYPES = (
    (re.compile(r"^/gait/steps/(left|right)$"), "geometry_msgs/msg/PointStamped"),
    (re.compile(r"^/gait/(left|right)/path$"), "nav_msgs/msg/Path"),
    (re.compile(r"^/gait/(left|right)/state$"), "nav_msgs/msg/Odometry"),
    (re.compile(r"^/gait/parameters$"), "diagnostic_msgs/msg/DiagnosticArray"),
    (re.compile(r"^/diagnostics$"), "diagnostic_msgs/msg/DiagnosticArray"),
    (re.compile(r"^(/gait|/[A-Za-z][A-Za-z0-9_]*/legs)/markers$"), "visualization_msgs/msg/MarkerArray"),
    (re.compile(r"^/[A-Za-z][A-Za-z0-9_]*/legs/(left|right)$"), "geometry_msgs/msg/PoseWithCovarianceStamped"),
    (re.compile(r"^/[A-Za-z][A-Za-z0-9_]*/scan$"), "sensor_msgs/msg/LaserScan"),
)
"""the topics of ../shared/ARCHITECTURE.md and their types"""
STEP_STATUS = "gait/step/"
LEVELS = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}


def known_type(topic: str) -> str | None:
    """The type ARCHITECTURE.md gives ``topic`` ('pkg/msg/Type'), None if it names none."""
    for pattern, msgtype in KNOWN_TYPES:
        if pattern.match(topic):
            return msgtype
    return None


def value_of(text: str) -> float | str:
    """A DiagnosticStatus value: a number as float (nan for undefined), else the text."""
    try:
        return float(text)
    except ValueError:
        return text


def stamp_seconds(header: Any) -> float:
    """A header's stamp in float seconds."""
    return float(header.stamp.sec + header.stamp.nanosec * 1e-9)


def to_plain(msg: Any) -> Any:
    """An rclpy message as JSON-ready Python values (DiagnosticStatus values as a mapping)."""
    if hasattr(msg, "get_fields_and_field_types"):
        if type(msg).__name__ == "DiagnosticStatus":
            return {"level": int.from_bytes(msg.level, "little") if isinstance(msg.level, bytes) else int(msg.level),
                    "name": msg.name, "message": msg.message, "hardware_id": msg.hardware_id,
                    "values": {kv.key: to_plain(value_of(kv.value)) for kv in msg.values}}
        return {name: to_plain(getattr(msg, name)) for name in msg.get_fields_and_field_types()}
    if isinstance(msg, (bytes, bytearray)):
        return list(msg)
    if isinstance(msg, float):
        return msg if math.isfinite(msg) else None
    if isinstance(msg, (list, tuple)) or type(msg).__name__ in ("array", "ndarray"):
        return [to_plain(v) for v in msg]
    return msg


def _number(v: Any, digits: int = 3) -> str:
    return f"{v:.{digits}f}" if isinstance(v, float) and math.isfinite(v) else "-"


def step_line(values: dict[str, float | str], t0: float = 0.0) -> str:
    """A released step's parameters (a ``gait/step/<side>`` status' values) on one
    line; its contact time ``t`` less ``t0``."""
    t = values.get("t")
    return (f"step {values.get('side', '?'):5s} t={_number(t - t0 if isinstance(t, float) else t)} s  "
            f"x={_number(values.get('x'))} y={_number(values.get('y'))} m  "
            f"step {_number(values.get('step_length'))} m  stride {_number(values.get('stride_length'))} m  "
            f"width {_number(values.get('step_width'))} m  step time {_number(values.get('step_time'))} s")


def status_line(status: Any) -> str:
    """A DiagnosticStatus on one line: a step as ``step_line``, else name [level] message: key=value ..."""
    values = {kv.key: value_of(kv.value) for kv in status.values}
    if status.name.startswith(STEP_STATUS):
        return step_line(values)
    level = status.level if isinstance(status.level, int) else int.from_bytes(status.level, "little")
    pairs = " ".join(f"{k}={_number(v, 4) if isinstance(v, float) else v}" for k, v in values.items())
    return f"{status.name} [{LEVELS.get(level, level)}] {status.message}" + (f": {pairs}" if pairs else "")


def text_lines(topic: str, msg: Any) -> list[str]:
    """The text lines of one message (the topic first on each)."""
    kind = type(msg).__name__
    if kind == "DiagnosticArray":
        return [f"{topic} {status_line(s)}" for s in msg.status]
    if kind == "PointStamped":
        return [f"{topic} t={stamp_seconds(msg.header):.3f} s x={msg.point.x:.3f} y={msg.point.y:.3f} m "
                f"({msg.header.frame_id})"]
    if kind == "Odometry":
        p, v = msg.pose.pose.position, msg.twist.twist.linear
        return [f"{topic} t={stamp_seconds(msg.header):.3f} s x={p.x:.3f} y={p.y:.3f} m "
                f"vx={v.x:.3f} vy={v.y:.3f} m/s ({msg.header.frame_id})"]
    if kind == "Path":
        if not msg.poses:
            return [f"{topic} 0 poses ({msg.header.frame_id})"]
        first, last = msg.poses[0], msg.poses[-1]
        return [f"{topic} {len(msg.poses)} poses t={stamp_seconds(first.header):.3f}..{stamp_seconds(last.header):.3f} s, "
                f"last x={last.pose.position.x:.3f} y={last.pose.position.y:.3f} m ({msg.header.frame_id})"]
    if kind == "PoseWithCovarianceStamped":
        p, c = msg.pose.pose.position, msg.pose.covariance
        return [f"{topic} t={stamp_seconds(msg.header):.3f} s x={p.x:.3f} y={p.y:.3f} m "
                f"sd={math.sqrt(max(c[0], 0.0)):.4f},{math.sqrt(max(c[7], 0.0)):.4f} m ({msg.header.frame_id})"]
    if kind == "LaserScan":
        finite = sum(1 for r in msg.ranges if math.isfinite(r))
        return [f"{topic} t={stamp_seconds(msg.header):.3f} s {len(msg.ranges)} ranges, {finite} returns "
                f"({msg.header.frame_id})"]
    if kind == "MarkerArray":
        return [f"{topic} {len(msg.markers)} markers"]
    return [f"{topic} {json.dumps(to_plain(msg), separators=(',', ':'))}"]


def json_line(topic: str, msgtype: str, msg: Any) -> str:
    """One message as one JSON object: topic, type, header stamp (s, if any), fields."""
    header = getattr(msg, "header", None)
    stamp = stamp_seconds(header) if header is not None else None
    return json.dumps({"topic": topic, "type": msgtype, "stamp": stamp, "message": to_plain(msg)},
                      separators=(",", ":"), allow_nan=False)


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    """gait_echo's command line (the arguments before ``--ros-args``)."""
    p = argparse.ArgumentParser(prog="gait_echo", description=__doc__.split("\n\n")[0])
    p.add_argument("topics", nargs="*", metavar="TOPIC",
                   help=f"topics to print (default: {' '.join(DEFAULT_TOPICS)})")
    p.add_argument("--json", action="store_true", help="one JSON object per message and line")
    p.add_argument("--count", type=int, default=0, help="exit after this many messages (0: until Ctrl-C)")
    p.add_argument("--wait", type=float, default=0.0,
                   help="a topic whose type is not known by name: give up after this many seconds without a "
                        "publisher (0: wait until Ctrl-C)")
    opts = p.parse_args(list(argv))
    if opts.count < 0:
        p.error(f"--count {opts.count}: must be >= 0")
    if opts.wait < 0:
        p.error(f"--wait {opts.wait}: must be >= 0")
    for topic in opts.topics:
        if not re.match(r"^/[A-Za-z0-9_/~{}]+$", topic) or "//" in topic or topic.endswith("/"):
            p.error(f"topic {topic!r}: must be an absolute ROS topic name such as /gait/parameters")
    opts.topics = list(opts.topics or DEFAULT_TOPICS)
    return opts


class Echo:
    """Subscribes the topics on ``node`` (as their types become known) and hands every
    message's output lines to ``emit``."""

    def __init__(self, node: Any, topics: Sequence[str], as_json: bool, emit: Callable[[str], None]) -> None:
        self.node, self.as_json, self.emit = node, as_json, emit
        self.pending = list(topics)
        self.messages = 0
        self._subscriptions: list[Any] = []
        self.subscribe_known()

    def subscribe_known(self) -> None:
        """Subscribe every pending topic whose type is known (by name, else from the graph)."""
        graph = dict(self.node.get_topic_names_and_types()) if self.pending else {}
        for topic in list(self.pending):
            msgtype = known_type(topic) or (graph.get(topic) or [None])[0]
            if msgtype is None:
                continue
            self.pending.remove(topic)
            self._subscribe(topic, msgtype)

    def _subscribe(self, topic: str, msgtype: str) -> None:
        from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

        from lidar_driver.recording.replay_node import message_class

        qos = qos_profile_sensor_data if msgtype == "sensor_msgs/msg/LaserScan" else \
            QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self._subscriptions.append(self.node.create_subscription(
            message_class(msgtype), topic, lambda msg, t=topic, k=msgtype: self._on_message(t, k, msg), qos))

    def _on_message(self, topic: str, msgtype: str, msg: Any) -> None:
        self.messages += 1
        for line in ([json_line(topic, msgtype, msg)] if self.as_json else text_lines(topic, msg)):
            self.emit(line)


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``gait_echo``: the process exit code."""
    argv = list(sys.argv if args is None else args)
    cut = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
    opts = parse_args(argv[1:cut])
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from lidar_driver.node_stop import POLL, StopSignals

    def emit(line: str) -> None:
        print(line, flush=True)

    rclpy.init(args=argv[:1] + argv[cut:], signal_handler_options=SignalHandlerOptions.NO)
    node = None
    with StopSignals() as stop:
        try:
            node = rclpy.create_node("gait_echo", start_parameter_services=False)
            echo = Echo(node, opts.topics, opts.json, emit)
            executor = SingleThreadedExecutor()
            executor.add_node(node)
            started = time.monotonic()
            while not stop.event.is_set() and executor.context.ok():
                executor.spin_once(timeout_sec=POLL)
                if echo.pending:
                    echo.subscribe_known()
                    if echo.pending and opts.wait and time.monotonic() - started > opts.wait:
                        print(f"gait_echo: no publisher of {', '.join(echo.pending)} after {opts.wait:g} s; "
                              "its type is not known by name", file=sys.stderr)
                        return 2
                if opts.count and echo.messages >= opts.count:
                    break
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        except BrokenPipeError:   # gait_echo | head
            pass
        finally:
            stop.cleanup()
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
