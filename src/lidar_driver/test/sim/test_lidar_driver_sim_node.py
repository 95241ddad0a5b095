"""The live sim_lidar node over real DDS: every sensor's /<s>/scan arrives in
the project convention, stamped on the node's clock, with the static scene
(room walls) where geometry puts it."""
from __future__ import annotations

import math
import time

import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import LaserScan

from lidar_driver.node_runtime import ParameterError
from lidar_driver.scan_msg import scan_from_msg
from lidar_driver.sim.node import SimLidarNode

pytestmark = pytest.mark.ros


def test_live_scans_from_every_sensor_follow_the_convention(ros_context: object, spin_until) -> None:
    sim = SimLidarNode(context=ros_context)
    listener = Node("listener", context=ros_context)
    got: dict[str, list] = {s.name: [] for s in sim.scenario.sensors}
    for name in got:
        listener.create_subscription(LaserScan, f"/{name}/scan", lambda m, n=name: got[n].append(scan_from_msg(m)),
                                     qos_profile_sensor_data)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(sim)
    ex.add_node(listener)
    spin_until(ex, lambda: min(len(v) for v in got.values()) >= 5, 30.0)
    now = sim.get_clock().now().nanoseconds * 1e-9
    ex.shutdown()
    sim.destroy_node()
    listener.destroy_node()
    assert min(len(v) for v in got.values()) >= 5, {k: len(v) for k, v in got.items()}
    for name, scans in got.items():
        spec = sim.scenario.sensor(name)
        stamps = np.array([s.stamp for s in scans])
        turns = np.diff(stamps) / 0.1                  # whole turns apart (best effort may drop one); jitter 0.2 ms
        assert np.all(turns > 0.5) and np.abs(turns - np.round(turns)).max() < 0.05
        assert stamps[-1] < now and now - stamps[-1] < 5.0                  # stamped on the ROS clock
        for s in scans:
            assert s.frame_id == name and s.size == 720
            assert s.angle_increment == pytest.approx(-2 * math.pi / 720) and s.time_increment > 0
            # returns beyond the walkway (> 0.8 m from it) are room walls: |x - 2.5| = 5 or |y| = 3
            c, sn = math.cos(spec.yaw), math.sin(spec.yaw)
            w = s.points()[s.valid_mask()] @ np.array([[c, sn], [-sn, c]]) + [spec.x, spec.y]
            walls = w[(np.abs(w[:, 1]) > 0.8) & (np.hypot(w[:, 0] - 6.6, w[:, 1] + 2.3) > 0.3)]
            off = np.minimum(np.abs(np.abs(walls[:, 0] - 2.5) - 5.0), np.abs(np.abs(walls[:, 1]) - 3.0))
            # range std 0.001 d <= 9 mm at 9 m: 6 sigma
            assert off.max() < 0.055


def test_bad_parameters_are_rejected_with_a_reason(ros_context: object) -> None:
    with pytest.raises(ParameterError, match="layout.*must be one of"):
        SimLidarNode(context=ros_context, parameter_overrides=[Parameter("layout", value="square")])
    with pytest.raises(ParameterError, match="publish_clock"):
        SimLidarNode(context=ros_context, parameter_overrides=[Parameter("rate", value=2.0)])


def test_renamed_sensors_on_a_shared_scene_clock(ros_context: object, spin_until) -> None:
    """``sensor_names`` renames topics and frame ids; ``start_time`` (2 s ahead) is
    scenario time t0 on the ROS clock, nothing is published before it, and the
    stamps are whole turns of the preset's phases after start_time."""
    start = time.time() + 2.0
    overrides = [Parameter("sensor_names", value=["s4", "s5", "s6"]), Parameter("start_time", value=start)]
    sim = SimLidarNode(context=ros_context, parameter_overrides=overrides)
    listener = Node("listener", context=ros_context)
    got: dict[str, list] = {n: [] for n in ("s4", "s5", "s6", "lidar1")}
    arrived: list[float] = []
    for name in got:
        listener.create_subscription(LaserScan, f"/{name}/scan",
                                     lambda m, n=name: (got[n].append(scan_from_msg(m)), arrived.append(time.time())),
                                     qos_profile_sensor_data)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(sim)
    ex.add_node(listener)
    spin_until(ex, lambda: min(len(got[n]) for n in ("s4", "s5", "s6")) >= 3, 30.0)
    ex.shutdown()
    sim.destroy_node()
    listener.destroy_node()
    assert not got["lidar1"] and min(len(got[n]) for n in ("s4", "s5", "s6")) >= 3
    assert min(arrived) > start
    for name, spec in zip(("s4", "s5", "s6"), sim.scenario.sensors):
        assert all(s.frame_id == name for s in got[name])
        turns = (np.array([s.stamp for s in got[name]]) - start - spec.phase) / 0.1
        # the simulated motor's turn-to-turn jitter, as in the test above
        assert np.all(turns > -0.05) and np.abs(turns - np.round(turns)).max() < 0.05, turns


def test_sensor_names_must_rename_every_sensor(ros_context: object) -> None:
    with pytest.raises(ParameterError, match="sensor_names must give 3 distinct names"):
        SimLidarNode(context=ros_context, parameter_overrides=[Parameter("sensor_names", value=["a", "a", "b"])])


def test_clock_rate_and_looping(ros_context: object, spin_until) -> None:
    from rosgraph_msgs.msg import Clock

    overrides = [Parameter("duration", value=0.5), Parameter("publish_clock", value=True),
                 Parameter("rate", value=2.0), Parameter("kind", value="calib")]
    sim = SimLidarNode(context=ros_context, parameter_overrides=overrides)
    listener = Node("listener", context=ros_context)
    stamps: list[float] = []
    clocks: list[float] = []
    listener.create_subscription(LaserScan, "/lidar2/scan", lambda m: stamps.append(scan_from_msg(m).stamp),
                                 qos_profile_sensor_data)
    listener.create_subscription(Clock, "/clock", lambda m: clocks.append(m.clock.sec + m.clock.nanosec * 1e-9), 10)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(sim)
    ex.add_node(listener)
    def clock_passed_turn_14() -> bool:  # /clock and the scans are two topics: wait for both
        return len(stamps) >= 14 and bool(clocks) and max(clocks) >= stamps[13] + 0.1 - 0.01

    spin_until(ex, clock_passed_turn_14, 30.0)
    ex.shutdown()
    sim.destroy_node()
    listener.destroy_node()
    assert len(stamps) >= 14                      # 4 whole turns per 0.5 s pass: at least 3 passes
    stamps = stamps[:14]
    gaps = np.diff(stamps)
    assert np.all(gaps > 0)                       # stamps keep increasing across passes
    # within a pass turns are 0.1 s apart, across a pass boundary 0.5 - 0.3 = 0.2 s: always whole
    # turns (best-effort delivery may drop a scan), never the partial turn a wrong offset would give
    turns = gaps / 0.1
    assert np.abs(turns - np.round(turns)).max() < 0.05
    assert clock_passed_turn_14()                 # each turn's /clock comes after the turn ended


def test_walker_parameter_picks_a_family_member(ros_context: object) -> None:
    from lidar_driver.sim.gait_family import FamilyWalker

    sim = SimLidarNode(context=ros_context, parameter_overrides=[Parameter("walker", value="stepping_turn"),
                                                                 Parameter("walker_seed", value=3),
                                                                 Parameter("effects", value="realistic")])
    try:
        assert isinstance(sim.scenario.walker, FamilyWalker) and sim.scenario.walker.spec.seed == 3
        assert all(s.effects is not None and s.range_noise_per_m == 0.0015 for s in sim.scenario.sensors)
        assert sim.scenario.duration == pytest.approx(sim.scenario.walker.duration)
    finally:
        sim.destroy_node()
    with pytest.raises(ParameterError, match="walker.*must be one of"):
        SimLidarNode(context=ros_context, parameter_overrides=[Parameter("walker", value="moonwalk")])
