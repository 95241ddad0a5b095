#!/usr/bin/env python3
"""A consumer of the gait topics written as other robot software would write
it: plain rclpy and common_interfaces messages only, no import from this
project.  See docs/consumers.md for every topic's layout.

    python tools/example_subscriber.py [--json] [--count N]

Prints one line per step as it is published (``--json``: one JSON object a
line), and on Ctrl-C (or after ``--count`` steps) the walk summary and the
length of both trajectories received.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from nav_msgs.msg import Odometry, Path
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

SIDES = ("left", "right")
STEP_STATUS = "gait/step/"
WALK_STATUS = "gait/walk"
LATENCY_STATUS = "gait_fusion: latency"
FINAL_DATA_LAG = 0.1
"""s: an update whose settled samples reach the newest data (the fusion's end-of-data flush);
ordinary updates settle ``lag`` (0.6 s by default) behind the newest data"""


def stamp_seconds(header: Any) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def value_of(text: str) -> float | str:
    """DiagnosticStatus values are strings: numbers as float ('nan' for undefined), names as str."""
    try:
        return float(text)
    except ValueError:
        return text


def status_values(status: Any) -> dict[str, float | str]:
    return {kv.key: value_of(kv.value) for kv in status.values}


@dataclass
class Trajectory:
    """The latest nav_msgs/Path of one leg as plain lists (time, x, y in the reference frame)."""

    frame_id: str = ""
    t: list[float] = field(default_factory=list)
    x: list[float] = field(default_factory=list)
    y: list[float] = field(default_factory=list)


class GaitListener(Node):
    """Collects steps (/gait/parameters), contacts (/gait/steps/<side>), trajectories
    (/gait/<side>/path), leg states (/gait/<side>/state) and the fusion's diagnostics."""

    def __init__(self, on_step: Callable[[dict[str, float | str]], None] | None = None, **kwargs: Any) -> None:
        super().__init__(kwargs.pop("node_name", "gait_listener"), **kwargs)
        self.on_step = on_step
        self.steps: list[dict[str, float | str]] = []
        self.walk: dict[str, float | str] = {}
        self.contacts: list[dict[str, float | str]] = []
        self.paths = {side: Trajectory() for side in SIDES}
        self.states: dict[str, dict[str, float]] = {}
        self.latency: dict[str, float | str] = {}
        self.final_flushes = 0
        self.create_subscription(DiagnosticArray, "/gait/parameters", self._on_parameters, 100)
        self.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 100)
        for side in SIDES:
            self.create_subscription(PointStamped, f"/gait/steps/{side}",
                                     lambda m, s=side: self._on_contact(m, s), 100)
            self.create_subscription(Path, f"/gait/{side}/path", lambda m, s=side: self._on_path(m, s), 10)
            self.create_subscription(Odometry, f"/gait/{side}/state", lambda m, s=side: self._on_state(m, s), 10)

    def _on_parameters(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.startswith(STEP_STATUS):
                step = status_values(status)
                self.steps.append(step)
                if self.on_step is not None:
                    self.on_step(step)
            elif status.name == WALK_STATUS:
                self.walk = status_values(status)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == LATENCY_STATUS:
                self.latency = status_values(status)
                lag = self.latency.get("data_lag_s")
                if isinstance(lag, float) and lag < FINAL_DATA_LAG:
                    self.final_flushes += 1

    def _on_contact(self, msg: PointStamped, side: str) -> None:
        self.contacts.append({"side": side, "t": stamp_seconds(msg.header), "x": msg.point.x, "y": msg.point.y})

    def _on_path(self, msg: Path, side: str) -> None:
        p = self.paths[side] = Trajectory(msg.header.frame_id)
        for pose in msg.poses:
            p.t.append(stamp_seconds(pose.header))
            p.x.append(pose.pose.position.x)
            p.y.append(pose.pose.position.y)

    def _on_state(self, msg: Odometry, side: str) -> None:
        self.states[side] = {"t": stamp_seconds(msg.header), "x": msg.pose.pose.position.x,
                             "y": msg.pose.pose.position.y, "vx": msg.twist.twist.linear.x,
                             "vy": msg.twist.twist.linear.y}

    def walk_complete(self) -> bool:
        """The fusion flushed at the end of the data and every step it released has arrived."""
        released = self.latency.get("steps")
        return self.final_flushes > 0 and isinstance(released, float) and len(self.steps) >= released

    def report(self) -> dict[str, Any]:
        return {"steps": self.steps, "walk": self.walk, "contacts": self.contacts,
                "paths": {s: vars(p) for s, p in self.paths.items()}, "states": self.states,
                "latency": self.latency}


def step_line(step: dict[str, float | str]) -> str:
    def f(key: str) -> str:
        v = step.get(key, math.nan)
        return f"{v:7.3f}" if isinstance(v, float) and math.isfinite(v) else "      -"
    return f"{step.get('side', '?'):5s} t={step.get('t', math.nan):.3f} step {f('step_length')} m  " \
           f"stride {f('stride_length')} m  width {f('step_width')} m"


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--json", action="store_true", help="one JSON object a line; the report as the last line")
    p.add_argument("--count", type=int, default=0, help="exit after this many steps (0: until Ctrl-C)")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.count < 0:
        print("--count must be >= 0", file=sys.stderr)
        return 2
    printer = (lambda s: print(json.dumps({"step": s}), flush=True)) if args.json else \
        (lambda s: print(step_line(s), flush=True))
    rclpy.init()
    node = GaitListener(on_step=printer)
    print(json.dumps({"ready": True}) if args.json else "listening on /gait/...", flush=True)
    try:
        while rclpy.ok() and not (args.count and len(node.steps) >= args.count):
            rclpy.spin_once(node, timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        if rclpy.ok():
            raise
        # Ctrl-C shut the context down while a message was being taken: a clean stop too
    report = node.report()
    if args.json:
        print(json.dumps({"report": report}), flush=True)
    else:
        print(f"{len(node.steps)} steps; walk: {node.walk}")
        print(", ".join(f"{s} path {len(p.t)} poses" for s, p in node.paths.items()))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
