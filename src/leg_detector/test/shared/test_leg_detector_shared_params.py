"""Shared parameters on a real rclpy node: declared with descriptors, bad values
rejected with a reason at start-up and at run time, updates delivered."""
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter

from leg_detector.shared.config import SharedConfig, load_yaml_params
from leg_detector.shared.params import declare_shared
from lidar_driver.node_runtime import ParameterError, ParameterSet


def _node(ctx, **overrides):
    return Node("shared_params_probe", context=ctx,
                parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])


def test_declares_and_updates(ros_context):
    node = _node(ros_context, sensors=["a", "b"], **{"extrinsics.b": [1.0, 2.0, 0.5]})
    try:
        updates: list[SharedConfig] = []
        cfg = declare_shared(ParameterSet(node), node, on_update=updates.append)
        assert cfg.sensors == ["a", "b"] and cfg.reference_sensor == "a"
        assert cfg.pose_of("b").as_list() == [1.0, 2.0, 0.5]
        assert cfg.pose_of("a").as_list() == [0.0, 0.0, 0.0]
        bad = node.set_parameters([Parameter("leg_radius", value=-1.0)])[0]
        assert not bad.successful and "leg_radius" in bad.reason
        bad = node.set_parameters([Parameter("walkway", value=[1.0, 2.0])])[0]
        assert not bad.successful and "vertices" in bad.reason
        bad = node.set_parameters([Parameter("extrinsics.b", value=[1.0, 2.0])])[0]
        assert not bad.successful and "three finite" in bad.reason
        ok = node.set_parameters([Parameter("extrinsics.b", value=[3.0, 0.0, 1.0])])[0]
        assert ok.successful and updates[-1].pose_of("b").as_list() == [3.0, 0.0, 1.0]
    finally:
        node.destroy_node()


def test_bad_start_up_value_is_rejected_with_reason(ros_context):
    node = _node(ros_context, sensors=["a", "9bad"])
    try:
        with pytest.raises(ParameterError, match="9bad"):
            declare_shared(ParameterSet(node), node)
    finally:
        node.destroy_node()


def test_yaml_merge_order(tmp_path):
    shared = tmp_path / "graph.yaml"
    shared.write_text("/**:\n  ros__parameters:\n    sensors: [a, b]\n    leg_radius: 0.06\n"
                      "gait_fusion:\n  ros__parameters:\n    leg_radius: 0.07\n")
    calib = tmp_path / "extrinsics.yaml"
    calib.write_text("/**:\n  ros__parameters:\n    extrinsics:\n      b: [1.0, 0.0, 0.2]\n")
    params = load_yaml_params([shared, calib], node_name="gait_fusion")
    cfg = SharedConfig.from_params(params)
    assert cfg.leg_radius == 0.07 and cfg.pose_of("b").yaw == 0.2
    assert SharedConfig.from_params(load_yaml_params([shared])).leg_radius == 0.06
