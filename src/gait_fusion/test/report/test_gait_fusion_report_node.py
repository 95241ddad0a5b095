"""gait_fusion_node's report over real DDS: the per-step keys of steps.csv,
the completed strides and the bout summary on /gait/parameters, and the
session report written into report_dir at the end of the data, its steps.csv
equal to what was published."""

import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from gait_fusion.core.combination import LEFT
from gait_fusion.report.schema import STEPS, STRIDES
from gait_fusion.report.tables import read_csv
from gait_fusion.ros.node import GaitFusionNode
from gait_fusion.testing.synthetic import AnalyticWalk, SensorModel, observe, triangle_sensors
from leg_detector.ros.observation_msg import observation_to_msg
from leg_detector.shared.observation import LegObservation

pytestmark = pytest.mark.ros
WALK = AnalyticWalk(duration=8.0)
SENSORS = {n: SensorModel(m.pose, m.rate_hz, m.offset, 0.002, 0.001) for n, m in triangle_sensors().items()}


def observations():
    per = observe(WALK, SENSORS, np.random.default_rng(5))
    obs = [LegObservation(n, "left" if s == LEFT else "right", 1.0, float(t), c, p, 8, "gls")
           for n, (ts, ss, cs, ps) in per.items() for t, s, c, p in zip(ts, ss, cs, ps)]
    return sorted(obs, key=lambda o: o.t)


def test_live_report(ros_context, spin_until, tmp_path):
    out = tmp_path / "report"
    ext = {f"extrinsics.{n}": m.pose.as_list() for n, m in SENSORS.items() if n != "lidar1"}
    node = GaitFusionNode(context=ros_context, parameter_overrides=[
        Parameter("sensors", value=list(SENSORS)), Parameter("reference_sensor", value="lidar1"),
        Parameter("idle_flush", value=0.5), Parameter("report_dir", value=str(out)),
        *[Parameter(k, value=v) for k, v in ext.items()]])
    probe = Node("report_probe", context=ros_context)
    pubs = {(s, side): probe.create_publisher(PoseWithCovarianceStamped, f"/{s}/legs/{side}", 100)
            for s in SENSORS for side in ("left", "right")}
    arrays: list[DiagnosticArray] = []
    probe.create_subscription(DiagnosticArray, "/gait/parameters", arrays.append, 100)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    ex.add_node(probe)
    try:
        spin_until(ex, lambda: all(p.get_subscription_count() for p in pubs.values()), 10.0)
        obs = observations()
        for i, o in enumerate(obs):
            pubs[(o.sensor, o.side)].publish(observation_to_msg(o))
            if i % 10 == 0:
                for _ in range(5):
                    ex.spin_once(timeout_sec=0.005)
        spin_until(ex, lambda: node.received == len(obs) and node.flushed and (out / "report.html").exists(), 60.0)
        spin_until(ex, lambda: sum(st.name.startswith("gait/step") for a in arrays for st in a.status)
                   == node.steps_released, 5.0)
    finally:
        ex.shutdown()
    statuses = [st for a in arrays for st in a.status]
    steps = [{kv.key: kv.value for kv in st.values} for st in statuses if st.name.startswith("gait/step/")]
    strides = [{kv.key: kv.value for kv in st.values} for st in statuses if st.name.startswith("gait/stride/")]
    bouts = [{kv.key: kv.value for kv in st.values} for st in statuses if st.name == "gait/bout"]
    assert len(steps) >= 10 and len(bouts) == len(arrays)
    assert {c.name for c in STEPS} <= set(steps[0])          # every steps.csv column, live
    assert strides and {c.name for c in STRIDES} <= set(strides[0])
    assert float(bouts[-1]["cadence"]) == pytest.approx(120 / WALK.stride_time, rel=0.05)
    # the report written at the end of the data: its steps are the published ones
    rows = read_csv(out / "steps.csv")
    assert [r["t_data_s"] for r in rows] == pytest.approx([float(s["t"]) for s in steps], abs=1e-6)
    for r, s in zip(rows, steps):
        for k in ("step_length", "step_time", "t_rel_s"):
            v = float(s[k])
            assert (math.isnan(v) and math.isnan(r[k])) or r[k] == pytest.approx(v, abs=1e-6)
    assert rows[0]["t_rel_s"] >= 0 and rows[0]["t_rel_s"] < WALK.duration
    for name in ("strides.csv", "bouts.csv", "summary.json", "walk.png", "timeline.png"):
        assert (out / name).stat().st_size > 0
