"""The live chain on simulated legs over DDS: simulator scans -> three
leg_detector nodes -> gait_fusion_node -> contacts and gait parameters,
against the simulator's truth (same tolerances as test_gait_fusion_sim)."""

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import LaserScan

from gait_fusion.ros.node import GaitFusionNode
from gait_fusion.testing.evaluation import match, sim_setup
from leg_detector.ros.node import LegDetectorNode
from lidar_driver.scan_msg import scan_to_msg
from lidar_driver.sim.raycast import simulate
from lidar_driver.sim.scene import preset

pytestmark = pytest.mark.ros


def _stamp(h) -> float:
    return h.stamp.sec + h.stamp.nanosec * 1e-9


def test_live_chain_on_simulated_walk(ros_context, spin_until):
    sc = preset("triangle", "walk", "normal", seed=2)
    shared, _ = sim_setup(sc)
    common = [Parameter("sensors", value=shared.sensors), Parameter("reference_sensor", value="lidar1")] + [
        Parameter(f"extrinsics.{s}", value=shared.pose_of(s).as_list()) for s in shared.sensors]
    detectors = [LegDetectorNode(context=ros_context, namespace=f"/{s}",
                                 parameter_overrides=common + [Parameter("sensor", value=s)]) for s in shared.sensors]
    fusion = GaitFusionNode(context=ros_context, parameter_overrides=common + [Parameter("idle_flush", value=0.5)])
    probe = Node("probe", context=ros_context)
    scan_pubs = {s: probe.create_publisher(LaserScan, f"/{s}/scan", qos_profile_sensor_data) for s in shared.sensors}
    steps, params = [], []
    for side in ("left", "right"):
        probe.create_subscription(PointStamped, f"/gait/steps/{side}", lambda m, s=side: steps.append((s, m)), 100)
    probe.create_subscription(DiagnosticArray, "/gait/parameters", params.append, 100)
    ex = SingleThreadedExecutor(context=ros_context)
    for n in detectors + [fusion, probe]:
        ex.add_node(n)
    try:
        spin_until(ex, lambda: all(p.get_subscription_count() for p in scan_pubs.values()), 10.0)
        for scan in simulate(sc):
            scan_pubs[scan.frame_id].publish(scan_to_msg(scan))
            for _ in range(6):  # the scan to its detector, its legs to the fusion
                ex.spin_once(timeout_sec=0.003)
        truth = sc.walker.contacts()
        spin_until(ex, lambda: fusion.flushed, 20.0)  # the final update after the data stop
        spin_until(ex, lambda: False, 0.5)  # deliver what it published
    finally:
        ex.shutdown()

    class Found:
        def __init__(self, side, t):
            self.side, self.t = side, t
    found = [Found(s, _stamp(m.header)) for s, m in steps]
    pairs = match(found, truth, 0.15)
    # a best-effort scan may be lost on the way; at most one contact of nine may go with it
    assert len(pairs) >= len(truth) - 1, ([(c.side, c.t - sc.t0) for c in truth], [(f.side, f.t - sc.t0) for f in found])
    assert len(found) - len(pairs) == 0  # no false steps
    assert 0 in pairs  # the gait-initiation contact: the detectors' backfill of the standing start, live
    truth_steps = {round(s.t, 6): s for s in sc.walker.steps()}
    released = {}
    for a in params:
        for st in a.status:
            if st.name.startswith("gait/step"):
                v = {kv.key: kv.value for kv in st.values}
                released[float(v["t"])] = float(v["step_length"])
    err = []
    for i, j in pairs.items():
        tr = truth_steps.get(round(truth[i].t, 6))
        est = released.get(found[j].t)
        if tr is not None and est is not None and np.isfinite(est):
            err.append(est - tr.step_length)
    assert len(err) >= 5
    assert np.sqrt(np.mean(np.square(err))) <= 0.010  # the goal, derived in test_gait_fusion_sim
