"""gait_fusion_node over real DDS: leg observations of an analytic walk in,
paths / contacts / gait parameters / diagnostics out, against the truth."""
import time

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PointStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry, Path
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from gait_fusion.combination import LEFT, RIGHT
from gait_fusion.gait_fusion_node import GaitFusionNode
from gait_fusion.synthetic import AnalyticWalk, SensorModel, observe, triangle_sensors
from leg_detector.observation import LegObservation
from leg_detector.observation_msg import observation_to_msg

pytestmark = pytest.mark.ros
WALK = AnalyticWalk(duration=8.0)
SENSORS = {n: SensorModel(m.pose, m.rate_hz, m.offset, 0.002, 0.001) for n, m in triangle_sensors().items()}


def _observations() -> list[LegObservation]:
    per = observe(WALK, SENSORS, np.random.default_rng(5))
    obs = [LegObservation(n, "left" if s == LEFT else "right", 1.0, float(t), c, p, 8, "gls")
           for n, (ts, ss, cs, ps) in per.items() for t, s, c, p in zip(ts, ss, cs, ps)]
    return sorted(obs, key=lambda o: o.t)


class Probe(Node):
    def __init__(self, context):
        super().__init__("probe", context=context)
        self.pubs = {(s, side): self.create_publisher(PoseWithCovarianceStamped, f"/{s}/legs/{side}", 100)
                     for s in SENSORS for side in ("left", "right")}
        self.steps, self.params, self.diag, self.paths, self.states = [], [], [], {}, {}
        for side in ("left", "right"):
            self.create_subscription(PointStamped, f"/gait/steps/{side}", lambda m, s=side: self.steps.append((s, m)), 100)
            self.create_subscription(Path, f"/gait/{side}/path", lambda m, s=side: self.paths.__setitem__(s, m), 10)
            self.create_subscription(Odometry, f"/gait/{side}/state", lambda m, s=side: self.states.__setitem__(s, m), 10)
        self.create_subscription(DiagnosticArray, "/gait/parameters", self.params.append, 100)
        self.create_subscription(DiagnosticArray, "/diagnostics", self.diag.append, 100)


def _stamp(h) -> float:
    return h.stamp.sec + h.stamp.nanosec * 1e-9


def _spin_until(executor, done, timeout=30.0):
    end = time.monotonic() + timeout
    while not done() and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.02)


def test_node_end_to_end_with_late_extrinsics(ros_context):
    ext = {f"extrinsics.{n}": m.pose.as_list() for n, m in SENSORS.items() if n != "lidar1"}
    node = GaitFusionNode(context=ros_context, parameter_overrides=[
        Parameter("sensors", value=list(SENSORS)), Parameter("reference_sensor", value="lidar1"),
        Parameter("idle_flush", value=0.5)])
    probe = Probe(ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    ex.add_node(probe)
    try:
        _spin_until(ex, lambda: all(p.get_subscription_count() for p in probe.pubs.values()), 10.0)
        obs = _observations()
        half = len(obs) // 4
        for i, o in enumerate(obs):
            if i == half:  # multi_calib pushes the extrinsics after the walk began
                _spin_until(ex, lambda: any(d.status[0].level == DiagnosticStatus.WARN for d in probe.diag), 10.0)
                res = node.set_parameters([Parameter(k, value=v) for k, v in ext.items()])
                assert all(r.successful for r in res)
            probe.pubs[(o.sensor, o.side)].publish(observation_to_msg(o))
            if i % 10 == 0:
                for _ in range(5):
                    ex.spin_once(timeout_sec=0.005)
        n_truth = sum(len(WALK.contact_times(s, WALK.stride_time / 2 + 0.05, WALK.duration - WALK.stride_time / 2 - 0.05))
                      for s in (LEFT, RIGHT))
        _spin_until(ex, lambda: len(probe.steps) >= n_truth and sum(
            len([st for st in a.status if st.name.startswith("gait/step")]) for a in probe.params) >= n_truth - 1)
    finally:
        ex.shutdown()

    waiting = [d for d in probe.diag if d.status[0].level == DiagnosticStatus.WARN]
    assert waiting and "lidar2" in waiting[0].status[0].message
    # contacts: every one between two swing peaks; within 0.12 s (a fifth of a step)
    for side, code in (("left", LEFT), ("right", RIGHT)):
        got = np.array(sorted(_stamp(m.header) for s, m in probe.steps if s == side))
        truth = WALK.contact_times(code, 0.0, WALK.duration)
        truth = truth[(truth > WALK.stride_time / 2 + 0.05) & (truth < WALK.duration - WALK.stride_time / 2 - 0.05)]
        matched = np.array([np.min(np.abs(got - t)) for t in truth])
        assert np.all(matched < 0.12), (side, got, truth)
        assert len(got) <= len(truth) + 1  # at most a closing contact more: no false steps
    lengths = np.array([float(kv.value) for a in probe.params for st in a.status if st.name.startswith("gait/step")
                        for kv in st.values if kv.key == "step_length"])
    lengths = lengths[np.isfinite(lengths)]
    # same derivation as test_gait_fusion_steps: ~14 mm std per step length -> 25 mm RMSE bound
    assert np.sqrt(np.mean((lengths - WALK.speed * WALK.stride_time / 2) ** 2)) < 0.025
    for side, code in (("left", LEFT), ("right", RIGHT)):
        poses = probe.paths[side].poses
        t = np.array([_stamp(p.header) for p in poses])
        xy = np.array([[p.pose.position.x, p.pose.position.y] for p in poses])
        rmse = np.sqrt(np.mean(np.sum((xy - WALK.position(code, t)) ** 2, axis=1)))
        assert rmse < 0.01  # ~5 mm smoothed error; 10 mm leaves room for the 2 s of one-sensor start
        assert probe.paths[side].header.frame_id == "lidar1"
        v = probe.states[side].twist.twist.linear
        t_last = _stamp(probe.states[side].header)
        assert np.hypot(v.x - WALK.velocity(code, t_last)[0], v.y) < 0.3
    keys = {kv.key for kv in probe.diag[-1].status[0].values}
    assert {"observation_to_settled_s", "contact_to_step_s", "data_lag_s"} <= keys


def test_node_rejects_bad_parameters_with_reason(ros_context):
    node = GaitFusionNode(context=ros_context, parameter_overrides=[Parameter("sensors", value=["lidar1"])])
    try:
        res = node.set_parameters([Parameter("alphas", value=[1e-2, 1e-2, 0.0])])[0]
        assert not res.successful and "alpha3" in res.reason
        res = node.set_parameters([Parameter("extrinsics.lidar1", value=[0.0, 1.0])])[0]
        assert not res.successful and "three finite" in res.reason
    finally:
        node.destroy_node()
    with pytest.raises(Exception, match="lag"):
        GaitFusionNode(context=ros_context, parameter_overrides=[Parameter("lag", value=2.9)])
