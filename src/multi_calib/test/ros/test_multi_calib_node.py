"""calib_node over real DDS: simulated scans published on /<s>/scan, the
capture/solve/save/reset services, extrinsics pushed to a stand-in fusion
node, the latched PoseArray received by a late subscriber, the YAML written."""
from __future__ import annotations

import re

import numpy as np
import pytest
import rclpy
import rclpy.exceptions
from geometry_msgs.msg import PoseArray, TransformStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ros_support import spin_until
from sensor_msgs.msg import LaserScan
from std_srvs.srv import Trigger

from lidar_driver.scan_msg import scan_to_msg
from lidar_driver.sim.raycast import simulate
from lidar_driver.sim.scene import preset
from lidar_driver.sim.truth import GroundTruth
from multi_calib.calib_io import read_extrinsics_yaml
from multi_calib.calibration import SolveSettings
from multi_calib.ros.node import LATCHED, CalibNode

pytestmark = pytest.mark.ros


def _value(node, name):
    try:
        return node.get_parameter(name).value
    except rclpy.exceptions.ParameterUninitializedException:
        return None


def _call(ex, node, name):
    cli = node.create_client(Trigger, f"/calib_node/{name}")
    assert spin_until(ex, cli.service_is_ready)
    fut = cli.call_async(Trigger.Request())
    assert spin_until(ex, fut.done)
    return fut.result()


def test_node_capture_solve_push_save(ros_context, tmp_path):
    scen = preset("triangle", "calib", seed=3)
    names = [s.name for s in scen.sensors]
    out = tmp_path / "extrinsics.yaml"
    calib = CalibNode(context=ros_context, parameter_overrides=[
        Parameter("sensors", value=names), Parameter("reference_sensor", value="lidar1"),
        Parameter("cylinder_radius", value=scen.cylinder.radius), Parameter("output_path", value=str(out)),
        Parameter("detector_nodes", value=["none_legs"])])
    fusion = Node("gait_fusion", context=ros_context)
    for s in names:
        fusion.declare_parameter(f"extrinsics.{s}", Parameter.Type.DOUBLE_ARRAY)
    feeder = Node("feeder", context=ros_context)
    pubs = {s: feeder.create_publisher(LaserScan, f"/{s}/scan",
                                       QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE))
            for s in names}
    ex = SingleThreadedExecutor(context=ros_context)
    for n in (calib, fusion, feeder):
        ex.add_node(n)
    try:
        assert spin_until(ex, lambda: all(p.get_subscription_count() for p in pubs.values()))
        assert not _call(ex, feeder, "solve").success          # nothing captured yet
        for k, (t0, t1) in enumerate(scen.cylinder.windows()):
            sent = {s: 0 for s in names}
            for scan in simulate(scen, t0, t1):      # paced: the sensor-data QoS keeps only 5
                pubs[scan.frame_id].publish(scan_to_msg(scan))
                sent[scan.frame_id] += 1
                spin_until(ex, lambda: calib.buffers[scan.frame_id] and
                            calib.buffers[scan.frame_id][-1].stamp == pytest.approx(scan.stamp, abs=1e-6), 2.0)
            assert spin_until(ex, lambda: all(calib.buffers[s] and abs(calib.buffers[s][-1].stamp - t1) < 0.2
                                               for s in names))
            reply = _call(ex, feeder, "capture")
            assert reply.success, reply.message
            assert f"position {k}" in reply.message
        reply = _call(ex, feeder, "solve")
        assert reply.success, reply.message
        truth = GroundTruth.from_scenario(scen).extrinsics
        # pushed parameters reach the stand-in fusion node; 3 mm / 0.1 deg is > 5 GLS sigmas
        assert spin_until(ex, lambda: _value(fusion, "extrinsics.lidar3") is not None)
        for s in names:
            got = np.array(fusion.get_parameter(f"extrinsics.{s}").value)
            assert np.all(np.abs(got[:2] - truth[s][:2]) < 3e-3) and abs(got[2] - truth[s][2]) < np.deg2rad(0.1)
            assert list(calib.get_parameter(f"extrinsics.{s}").value) == list(got)
        assert read_extrinsics_yaml(out)["lidar2"].as_list() == list(fusion.get_parameter("extrinsics.lidar2").value)
        late = Node("late_listener", context=ros_context)
        ex.add_node(late)
        got_msgs: list[PoseArray] = []
        late.create_subscription(PoseArray, "/calib_node/extrinsics", got_msgs.append, LATCHED)
        assert spin_until(ex, lambda: bool(got_msgs))
        assert got_msgs[0].header.frame_id == "lidar1" and len(got_msgs[0].poses) == 3
        assert abs(got_msgs[0].poses[1].position.x - truth["lidar2"][0]) < 3e-3
        tfs: list[TransformStamped] = []
        late.create_subscription(TransformStamped, "/calib_node/transforms/lidar3", tfs.append, LATCHED)
        assert spin_until(ex, lambda: bool(tfs))
        assert tfs[0].header.frame_id == "lidar1" and tfs[0].child_frame_id == "lidar3"
        yaw = 2 * np.arctan2(tfs[0].transform.rotation.z, tfs[0].transform.rotation.w)
        assert abs(tfs[0].transform.translation.y - truth["lidar3"][1]) < 3e-3
        assert abs(yaw - truth["lidar3"][2]) < np.deg2rad(0.1)
        assert calib.get_parameter("cylinder_radius_var").value == pytest.approx(SolveSettings.radius_var)
        # a measured distance between positions 0 and 2 (the simulator's, to the mm): the solve reports the
        # common range scale it gives (the simulated sensors have none: within 3 of its sigmas of 0)
        length = float(np.hypot(*np.subtract(scen.cylinder.positions[0], scen.cylinder.positions[2])))
        bad = calib.set_parameters([Parameter("known_distances", value=["0:0:1.0"])])[0]
        assert not bad.successful and "the same position" in bad.reason, bad.reason
        assert calib.set_parameters([Parameter("known_distances", value=[f"0:2:{length:.4f}"])])[0].successful
        reply = _call(ex, feeder, "solve")
        assert reply.success, reply.message
        line = next(x for x in reply.message.splitlines() if "common range scale from 1 known distance" in x)
        kappa, sd = (float(v) for v in re.search(r"([+-][0-9.]+) % \(1-sigma ([0-9.]+) %\)", line).groups())
        assert abs(kappa) < 3 * sd, line
        out.unlink()
        assert _call(ex, feeder, "save").success and out.exists()
        assert _call(ex, feeder, "reset").success
        assert "at least two positions" in _call(ex, feeder, "solve").message
    finally:
        ex.shutdown()
        for n in (calib, fusion, feeder):
            n.destroy_node()
