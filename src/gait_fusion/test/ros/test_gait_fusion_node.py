"""gait_fusion_node over real DDS: leg observations of an analytic walk in,
paths / contacts / gait parameters / diagnostics out, against the truth."""

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PointStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry, Path
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from visualization_msgs.msg import Marker, MarkerArray

from gait_fusion.core.combination import LEFT, RIGHT
from gait_fusion.ros.node import GaitFusionNode
from gait_fusion.testing.synthetic import AnalyticWalk, SensorModel, observe, triangle_sensors
from leg_detector.ros.observation_msg import observation_to_msg
from leg_detector.shared.observation import LegObservation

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
        self.markers: list[MarkerArray] = []
        self.create_subscription(MarkerArray, "/gait/markers", self.markers.append, 100)


def _stamp(h) -> float:
    return h.stamp.sec + h.stamp.nanosec * 1e-9


def _check_markers(probe: Probe) -> None:
    """The last MarkerArray: a line strip per leg along its path, and the
    contacts as diamonds (a CUBE_LIST whose frame is turned 45 deg about z) at
    the published contacts' positions, coloured by side."""
    last = probe.markers[-1].markers
    strips = {m.id: m for m in last if m.ns == "gait/trajectory"}
    for i, side in enumerate(("left", "right")):
        path = probe.paths[side].poses
        assert strips[i].type == Marker.LINE_STRIP and strips[i].header.frame_id == "lidar1"
        assert (strips[i].points[-1].x, strips[i].points[-1].y) in [(p.pose.position.x, p.pose.position.y)
                                                                    for p in path[-2:]]
    (diamonds,) = [m for m in last if m.ns == "gait/contacts"]
    assert diamonds.type == Marker.CUBE_LIST
    q = diamonds.pose.orientation
    yaw = 2 * np.arctan2(q.z, q.w)
    assert abs(yaw - np.pi / 4) < 1e-9
    shown = np.array([[np.cos(yaw) * p.x - np.sin(yaw) * p.y, np.sin(yaw) * p.x + np.cos(yaw) * p.y]
                      for p in diamonds.points])
    contacts = sorted(probe.steps, key=lambda sm: _stamp(sm[1].header))
    expected = np.array([[m.point.x, m.point.y] for _, m in contacts])
    assert shown.shape == expected.shape and np.allclose(shown, expected, atol=1e-9)
    blue = [c.b > c.r for c in diamonds.colors]
    assert blue == [s == "left" for s, _ in contacts]


def test_node_end_to_end_with_late_extrinsics(ros_context, spin_until):
    ext = {f"extrinsics.{n}": m.pose.as_list() for n, m in SENSORS.items() if n != "lidar1"}
    node = GaitFusionNode(context=ros_context, parameter_overrides=[
        Parameter("sensors", value=list(SENSORS)), Parameter("reference_sensor", value="lidar1"),
        Parameter("idle_flush", value=0.5)])
    probe = Probe(ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    ex.add_node(probe)
    try:
        spin_until(ex, lambda: all(p.get_subscription_count() for p in probe.pubs.values()), 10.0)
        obs = _observations()
        half = len(obs) // 4
        for i, o in enumerate(obs):
            if i == half:  # multi_calib pushes the extrinsics after the walk began
                spin_until(ex, lambda: any(d.status[0].level == DiagnosticStatus.WARN for d in probe.diag), 10.0)
                res = node.set_parameters([Parameter(k, value=v) for k, v in ext.items()])
                assert all(r.successful for r in res)
            probe.pubs[(o.sensor, o.side)].publish(observation_to_msg(o))
            if i % 10 == 0:
                for _ in range(5):
                    ex.spin_once(timeout_sec=0.005)
        n_truth = sum(len(WALK.contact_times(s, WALK.stride_time / 2 + 0.05, WALK.duration - WALK.stride_time / 2 - 0.05))
                      for s in (LEFT, RIGHT))
        # the final update (idle_flush after the data) releases the closing contact
        spin_until(ex, lambda: node.received == len(obs) and node.flushed and len(probe.steps) == node.contacts_released
                    and len(probe.steps) >= n_truth and sum(len([st for st in a.status if st.name.startswith("gait/step")])
                                                            for a in probe.params) >= n_truth - 1)
        # the markers of the last update (published after its contacts)
        spin_until(ex, lambda: probe.markers and sum(len(m.points) for m in probe.markers[-1].markers
                                                      if m.ns == "gait/contacts") == len(probe.steps), 5.0)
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
    _check_markers(probe)
    keys = {kv.key for kv in probe.diag[-1].status[0].values}
    assert {"observation_to_settled_s", "contact_to_step_s", "data_lag_s"} <= keys


def test_node_rejects_bad_parameters_with_reason(ros_context):
    node = GaitFusionNode(context=ros_context, parameter_overrides=[Parameter("sensors", value=["lidar1"])])
    try:
        res = node.set_parameters([Parameter("alphas", value=[1e-2, 1e-2, 0.0])])[0]
        assert not res.successful and "alpha3" in res.reason
        res = node.set_parameters([Parameter("extrinsics.lidar1", value=[0.0, 1.0])])[0]
        assert not res.successful and "three finite" in res.reason
        # a valid run-time change reaches the live core and the progress counter
        assert node.set_parameters([Parameter("event_lag", value=0.2)])[0].successful
        assert node.live.cfg.event_lag == 0.2
        assert node.set_parameters([Parameter("sensor_silence", value=3.0)])[0].successful
        assert node.live.cfg.sensor_silence == 3.0 and node.progress.resync == 3.0
    finally:
        node.destroy_node()
    with pytest.raises(Exception, match="lag"):
        GaitFusionNode(context=ros_context, parameter_overrides=[Parameter("lag", value=4.0)])


def test_node_fuses_the_backlog_when_extrinsics_arrive_through_the_parameter_service(ros_context, spin_until):
    """lidar2/lidar3 have no extrinsics for the first 9 s (three windows) while
    lidar1, the reference, is blind in [1, 7] s; the extrinsics then arrive as
    multi_calib sends them (rcl_interfaces SetParameters, AsyncParameterClient).
    Their backlog is fused: the published path covers the whole walk without a
    hole and follows the truth (~5 mm smoothed error, 10 mm bound as above)."""
    from rclpy.parameter_client import AsyncParameterClient
    walk = AnalyticWalk(duration=12.0)
    per = observe(walk, SENSORS, np.random.default_rng(11))
    obs = sorted((LegObservation(n, "left" if s == LEFT else "right", 1.0, float(t), c, p, 8, "gls")
                  for n, (ts, ss, cs, ps) in per.items() for t, s, c, p in zip(ts, ss, cs, ps)
                  if not (n == "lidar1" and 1.0 <= t <= 7.0)), key=lambda o: o.t)
    node = GaitFusionNode(context=ros_context, parameter_overrides=[
        Parameter("sensors", value=list(SENSORS)), Parameter("reference_sensor", value="lidar1"),
        Parameter("idle_flush", value=0.5)])
    probe = Probe(ros_context)
    client = AsyncParameterClient(probe, "gait_fusion")
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    ex.add_node(probe)
    try:
        spin_until(ex, lambda: all(p.get_subscription_count() for p in probe.pubs.values()), 10.0)
        assert client.wait_for_services(timeout_sec=10.0)
        told = False
        for i, o in enumerate(obs):
            if not told and o.t >= 9.0:
                held = [d for d in probe.diag if d.status[0].level == DiagnosticStatus.WARN]
                assert held and int(_value(held[-1], "backlog")) > 0 and not probe.paths
                future = client.set_parameters([Parameter(f"extrinsics.{n}", value=SENSORS[n].pose.as_list())
                                                for n in ("lidar2", "lidar3")])
                spin_until(ex, future.done, 10.0)
                assert all(r.successful for r in future.result().results)
                told = True
            probe.pubs[(o.sensor, o.side)].publish(observation_to_msg(o))
            if i % 10 == 0:  # every message taken in (data order matters for the held release)
                spin_until(ex, lambda: node.received >= i + 1, 10.0)
        spin_until(ex, lambda: all(s in probe.paths and _stamp(probe.paths[s].poses[-1].header) > walk.duration - 0.2
                                    for s in ("left", "right")))
    finally:
        ex.shutdown()
    assert int(_value(probe.diag[-1], "backlog_dropped")) == 0
    for side, code in (("left", LEFT), ("right", RIGHT)):
        poses = probe.paths[side].poses
        t = np.array([_stamp(p.header) for p in poses])
        xy = np.array([[p.pose.position.x, p.pose.position.y] for p in poses])
        assert t[0] < 0.5 and np.all(np.diff(t) > 0) and np.max(np.diff(t)) < 1.5 / 50.0  # no hole in [1, 7]
        assert np.sqrt(np.mean(np.sum((xy - walk.position(code, t)) ** 2, axis=1))) < 0.010


def _value(arr: DiagnosticArray, key: str) -> str:
    return next(kv.value for kv in arr.status[0].values if kv.key == key)


def test_the_end_of_the_data_takes_two_idle_checks_in_a_row(ros_context):
    """The idle check that runs right after a long update may come before the legs queued
    behind it: one idle check does not end the data, a leg taken between two resets them,
    and two in a row make the final update."""
    import time

    node = GaitFusionNode(context=ros_context, parameter_overrides=[
        Parameter("sensors", value=list(SENSORS)), Parameter("reference_sensor", value="lidar1"),
        Parameter("idle_flush", value=0.5)])
    try:
        for o in _observations()[:30]:
            node._add(o)
        assert not node.flushed
        node.last_rx = time.monotonic() - 5.0     # as after an update that took 5 s
        node._on_idle_check()
        assert not node.flushed
        node.last_rx = time.monotonic()           # the queued legs come in before the next check
        node._on_idle_check()
        node.last_rx = time.monotonic() - 5.0
        node._on_idle_check()
        assert not node.flushed
        node._on_idle_check()
        assert node.flushed
    finally:
        node.destroy_node()
