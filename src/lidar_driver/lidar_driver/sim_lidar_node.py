"""sim_lidar: publish live ``/<s>/scan`` for every simulated sensor, in real time.

Each scan is published when its turn ends (like a real driver), stamped on the
ROS clock: scenario time t maps to ``start + (t - t0) + loop * duration``, where
``start`` is the node's clock at start-up.  With ``publish_clock`` the node
also publishes ``/clock`` (the mapped simulation time, advancing ``rate``
times faster than the wall clock); without it ``rate`` must stay 1.
"""
from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import LaserScan

from lidar_driver.node_runtime import ParameterError, ParameterSet, float_range, run_node
from lidar_driver.scan import Scan, seconds_to_stamp
from lidar_driver.scan_msg import scan_to_msg
from lidar_driver.sim_scene import KINDS, LAYOUTS, SPEEDS, Scenario, preset
from lidar_driver.simulator import simulate


def _one_of(options: tuple[str, ...]) -> Any:
    return lambda v: None if v in options else f"must be one of {list(options)}"


class SimLidarNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("sim_lidar", **kwargs)
        params = ParameterSet(self)
        layout = params.declare("layout", "triangle", "sensor layout of the paper", _one_of(LAYOUTS), read_only=True)
        kind = params.declare("kind", "walk", "'walk' (a person) or 'calib' (the cylinder)", _one_of(KINDS),
                              read_only=True)
        speed = params.declare("speed", "normal", "walking speed preset", _one_of(tuple(SPEEDS)), read_only=True)
        seed = params.declare("seed", 0, "random seed (gait variability and sensor noise)",
                              lambda v: None if v >= 0 else "must be >= 0", read_only=True)
        self._loop = params.declare("loop", True, "restart the scenario when it ends", read_only=True)
        self._publish_clock = params.declare("publish_clock", False, "publish /clock (simulation time)",
                                             read_only=True)
        self._rate = params.declare("rate", 1.0, "simulation speed / wall-clock speed",
                                    lambda v: None if 0.1 <= v <= 10.0 else "must be in [0.1, 10]",
                                    read_only=True, floating_point_range=float_range(0.1, 10.0))
        duration = params.declare("duration", 0.0, "scenario length in s (0 = the preset's)",
                                  lambda v: None if 0.0 <= v <= 3600.0 else "must be in [0, 3600]",
                                  read_only=True, floating_point_range=float_range(0.0, 3600.0))
        if self._rate != 1.0 and not self._publish_clock:
            raise ParameterError(f"rate={self._rate} needs publish_clock=true (stamps would run ahead of now())")
        overrides = {"duration": duration} if duration > 0 else {}
        try:
            self.scenario: Scenario = preset(layout, kind, speed, seed=seed, **overrides)
        except ValueError as exc:
            raise ParameterError(str(exc)) from exc
        self._pubs = {s.name: self.create_publisher(LaserScan, f"/{s.name}/scan", qos_profile_sensor_data)
                      for s in self.scenario.sensors}
        self._clock_pub = self.create_publisher(Clock, "/clock", 10) if self._publish_clock else None
        self._ros_start = self.get_clock().now().nanoseconds * 1e-9
        self._wall_start = time.monotonic()
        self._pass = 0
        self._stream: Iterator[Scan] = simulate(self.scenario)
        self._next: Scan | None = next(self._stream, None)
        self.published = 0
        self.create_timer(0.005, self._tick)
        self.get_logger().info(f"simulating {self.scenario.name}: sensors "
                               f"{[s.name for s in self.scenario.sensors]}, {self.scenario.duration:.1f} s per pass")

    def _scenario_now(self) -> float:
        """Scenario-relative elapsed simulation time, across passes."""
        return (time.monotonic() - self._wall_start) * self._rate

    def _tick(self) -> None:
        elapsed = self._scenario_now()
        sc = self.scenario
        if self._clock_pub is not None:
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = seconds_to_stamp(self._ros_start + elapsed)
            self._clock_pub.publish(msg)
        while True:
            if self._next is None:
                if not self._loop:
                    return
                self._pass += 1
                self._stream = simulate(sc)
                self._next = next(self._stream, None)
                if self._next is None:
                    return
            offset = self._pass * sc.duration - sc.t0
            if self._next.stamp + self._next.scan_time + offset > elapsed:
                return
            scan = self._next
            scan.stamp = self._ros_start + scan.stamp + offset
            self._pubs[scan.frame_id].publish(scan_to_msg(scan))
            self.published += 1
            self._next = next(self._stream, None)


def main(args: list[str] | None = None) -> int:
    return run_node(SimLidarNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
