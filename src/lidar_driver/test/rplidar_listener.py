"""Test support shared by the rplidar test files: a subscriber of LaserScans and
/diagnostics on a given node, spun by its own executor."""
from __future__ import annotations

from collections.abc import Callable

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from ros_support import spin_until
from sensor_msgs.msg import LaserScan


class ScanListener:
    """Collects ``topic`` scans and /diagnostics arriving at ``node``."""

    def __init__(self, node: Node, topic: str, context: object) -> None:
        self.node = node
        self.scans: list[LaserScan] = []
        self.diag: list[DiagnosticArray] = []
        node.create_subscription(LaserScan, topic, self.scans.append, qos_profile_sensor_data)
        node.create_subscription(DiagnosticArray, "/diagnostics", self.diag.append, 10)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(node)

    def spin_until(self, cond: Callable[[], bool], timeout: float) -> bool:
        """:func:`ros_support.spin_until` on this listener's executor."""
        return spin_until(self.executor, cond, timeout, period=0.02)

    def collect(self, n: int, timeout: float, detail: Callable[[], str] = lambda: "") -> list[LaserScan]:
        start = len(self.scans)
        assert self.spin_until(lambda: len(self.scans) >= start + n, timeout), \
            f"only {len(self.scans) - start} scans in {timeout} s{detail()}"
        return self.scans[start:start + n]
