"""sim_lidar: publish live ``/<s>/scan`` for every simulated sensor, in real time.

Each scan is published when its turn ends (like a real driver), stamped on the
ROS clock: scenario time t maps to ``start + (t - t0) + loop * duration``, where
``start`` is the node's clock at start-up, or ``start_time`` (a unix time: several
simulator processes given one share one scene clock; nothing is published
before it).  ``sensor_names`` renames the preset's sensors, in order (their
topics and frame ids: one process can stand for sensors s4, s5, s6 of a larger
graph).  With ``publish_clock`` the node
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

from lidar_driver.node_runtime import ParameterError, ParameterSet, run_node
from lidar_driver.param_spec import ParamSpec, first_paragraph
from lidar_driver.scan import Scan, seconds_to_stamp
from lidar_driver.scan_msg import scan_to_msg
from lidar_driver.sim.effects import EFFECT_PRESETS
from lidar_driver.sim.gait_family import MEMBERS
from lidar_driver.sim.raycast import simulate
from lidar_driver.sim.scene import CLASSIC, KINDS, LAYOUTS, SPEEDS, Scenario, preset


def _one_of(options: tuple[str, ...]) -> Any:
    return lambda v: None if v in options else f"must be one of {list(options)}"


PARAMETERS = (
    ParamSpec("layout", "triangle", "sensor layout of the paper", limits=f"one of {list(LAYOUTS)}",
              validator=_one_of(LAYOUTS), read_only=True),
    ParamSpec("kind", "walk", "'walk' (a person) or 'calib' (the cylinder)", limits=f"one of {list(KINDS)}",
              validator=_one_of(KINDS), read_only=True),
    ParamSpec("speed", "normal", "walking speed preset", limits=f"one of {list(SPEEDS)}",
              validator=_one_of(tuple(SPEEDS)), read_only=True),
    ParamSpec("seed", 0, "random seed (gait variability and sensor noise)", limits=">= 0",
              validator=lambda v: None if v >= 0 else "must be >= 0", read_only=True),
    ParamSpec("loop", True, "restart the scenario when it ends", read_only=True),
    ParamSpec("publish_clock", False, "publish /clock (simulation time)", read_only=True),
    ParamSpec("rate", 1.0, "simulation speed / wall-clock speed; other than 1 needs publish_clock",
              bounds=(0.1, 10.0), validator=lambda v: None if 0.1 <= v <= 10.0 else "must be in [0.1, 10]",
              read_only=True),
    ParamSpec("duration", 0.0, "scenario length in s (0 = the preset's)", bounds=(0.0, 3600.0),
              validator=lambda v: None if 0.0 <= v <= 3600.0 else "must be in [0, 3600]", read_only=True),
    ParamSpec("sensor_names", [""], "new names of the preset's sensors, in order "
              "(topics /<name>/scan, frame ids); [''] = the preset's", read_only=True),
    ParamSpec("start_time", 0.0, "unix time (s) of the scene's start; 0 = now", limits=">= 0",
              validator=lambda v: None if v >= 0.0 else "must be >= 0", read_only=True),
    ParamSpec("walker", CLASSIC, "who walks: 'classic' or a member of the walker family (docs/walker_family.md)",
              limits=f"one of {[CLASSIC, *MEMBERS]}", validator=_one_of((CLASSIC, *MEMBERS)), read_only=True),
    ParamSpec("walker_seed", -1, "seed of the walker's random draws; -1 = seed", limits=">= -1",
              validator=lambda v: None if v >= -1 else "must be >= -1", read_only=True),
    ParamSpec("effects", "none", "sensor and leg effects preset (docs/lidar_driver_sim.md, Sensor effects)",
              limits=f"one of {sorted(EFFECT_PRESETS)}", validator=_one_of(tuple(sorted(EFFECT_PRESETS))),
              read_only=True),
)
"""``sim_lidar``'s parameters (all read-only: set them at start-up)."""


class SimLidarNode(Node):
    """ROS node of the simulator: publishes every sensor's LaserScans of a preset scenario in real (or scaled) time."""
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("sim_lidar", **kwargs)
        v = ParameterSet(self).declare_all(PARAMETERS)
        layout, kind, speed, seed = v["layout"], v["kind"], v["speed"], v["seed"]
        self._loop, self._publish_clock, self._rate = v["loop"], v["publish_clock"], v["rate"]
        duration, names, start_time = v["duration"], v["sensor_names"], v["start_time"]
        if self._rate != 1.0 and not self._publish_clock:
            raise ParameterError(f"rate={self._rate} needs publish_clock=true (stamps would run ahead of now())")
        overrides = {"duration": duration} if duration > 0 else {}
        try:
            self.scenario: Scenario = preset(layout, kind, speed, seed=seed, walker=v["walker"],
                                             walker_seed=None if v["walker_seed"] < 0 else v["walker_seed"],
                                             **overrides)
            if v["effects"] != "none":
                self.scenario = self.scenario.with_effects(EFFECT_PRESETS[v["effects"]])
        except ValueError as exc:
            raise ParameterError(str(exc)) from exc
        self._names = self._renaming(list(names))
        self._pubs = {s.name: self.create_publisher(LaserScan, f"/{self._names[s.name]}/scan",
                                                    qos_profile_sensor_data) for s in self.scenario.sensors}
        self._clock_pub = self.create_publisher(Clock, "/clock", 10) if self._publish_clock else None
        self._ros_start = self.get_clock().now().nanoseconds * 1e-9
        self._wall_start = time.monotonic()
        if start_time > 0.0:   # the ROS clock is the system clock here (rate 1 without /clock, or our /clock)
            self._wall_start += start_time - self._ros_start
            self._ros_start = start_time
        self._pass = 0
        self._stream: Iterator[Scan] = simulate(self.scenario)
        self._next: Scan | None = next(self._stream, None)
        self.published = 0
        self.create_timer(0.005, self._tick)
        self.get_logger().info(f"simulating {self.scenario.name}: sensors "
                               f"{list(self._names.values())}, {self.scenario.duration:.1f} s per pass")

    def _renaming(self, names: list[str]) -> dict[str, str]:
        preset_names = [s.name for s in self.scenario.sensors]
        if names == [""]:
            return dict(zip(preset_names, preset_names))
        if len(names) != len(preset_names) or len(set(names)) != len(names) or not all(names):
            raise ParameterError(f"sensor_names must give {len(preset_names)} distinct names for "
                                 f"{preset_names}, got {names}")
        return dict(zip(preset_names, names))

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
            pub, scan.frame_id = self._pubs[scan.frame_id], self._names[scan.frame_id]
            pub.publish(scan_to_msg(scan))
            self.published += 1
            self._next = next(self._stream, None)


def main(args: list[str] | None = None) -> int:
    """Entry point of ``sim_lidar``."""
    return run_node(SimLidarNode, args, parameters=PARAMETERS, summary=first_paragraph(__doc__))


if __name__ == "__main__":
    raise SystemExit(main())
