"""The live chain in one process over real DDS, for the gait_fusion tests:
a probe publishes scans on /<s>/scan -> one leg_detector node per sensor ->
gait_fusion_node; the probe subscribes to whatever the test wants to see.

Scans are fed in lock step (each one published, then a few executor turns so
that it reaches its detector and its legs reach the fusion), so a loaded
machine slows the run down but does not change what the nodes see."""
from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from ros_support import spin_until
from sensor_msgs.msg import LaserScan

from gait_fusion.ros.node import GaitFusionNode
from leg_detector.ros.node import LegDetectorNode
from leg_detector.shared.config import SharedConfig
from lidar_driver.scan import Scan
from lidar_driver.scan_msg import scan_to_msg


def stamp_seconds(header: Any) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def shared_parameters(shared: SharedConfig) -> list[Parameter]:
    """The shared parameters every node of the chain gets."""
    out = [Parameter("sensors", value=shared.sensors), Parameter("reference_sensor", value=shared.reference_sensor),
           Parameter("leg_radius", value=shared.leg_radius),
           Parameter("range_noise_per_m", value=shared.range_noise_per_m),
           Parameter("angle_noise_deg", value=shared.angle_noise_deg)]
    out += [Parameter(f"extrinsics.{s}", value=shared.pose_of(s).as_list()) for s in shared.sensors]
    walkway = [float(v) for v in shared.walkway_polygon().ravel()]
    return out + ([Parameter("walkway", value=walkway)] if walkway else [])


class LiveChain:
    """Detectors + fusion + a probe node on one executor (``ros_context``)."""

    def __init__(self, ros_context: Any, shared: SharedConfig, fusion_params: Iterable[Parameter] = ()) -> None:
        common = shared_parameters(shared)
        self.detectors = [LegDetectorNode(context=ros_context, namespace=f"/{s}",
                                          parameter_overrides=common + [Parameter("sensor", value=s)])
                          for s in shared.sensors]
        self.fusion = GaitFusionNode(context=ros_context, parameter_overrides=common + list(fusion_params))
        self.probe = Node("probe", context=ros_context)
        self.scan_pubs = {s: self.probe.create_publisher(LaserScan, f"/{s}/scan", qos_profile_sensor_data)
                          for s in shared.sensors}
        self.executor = SingleThreadedExecutor(context=ros_context)
        for n in self.detectors + [self.fusion, self.probe]:
            self.executor.add_node(n)

    def subscribe(self, msg_type: Any, topic: str, callback: Callable[[Any], None], depth: int = 100) -> None:
        self.probe.create_subscription(msg_type, topic, callback, depth)

    def feed(self, scans: Iterable[Scan], turns: int = 6) -> None:
        """Publish every scan in order, each followed by ``turns`` executor turns
        (the scan to its detector, its legs to the fusion)."""
        spin_until(self.executor, lambda: all(p.get_subscription_count() for p in self.scan_pubs.values()), 10.0)
        for scan in scans:
            self.scan_pubs[scan.frame_id].publish(scan_to_msg(scan))
            for _ in range(turns):
                self.executor.spin_once(timeout_sec=0.003)

    def finish(self, timeout: float = 20.0) -> None:
        """Until the fusion's final update after the data stopped, then deliver what it published."""
        spin_until(self.executor, lambda: self.fusion.flushed, timeout)
        spin_until(self.executor, lambda: False, 0.5)

    def shutdown(self) -> None:
        self.executor.shutdown()
