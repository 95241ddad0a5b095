"""config/foxglove_layout.json shows topics the graph publishes, with message
paths that exist in their message types (read from the running nodes)."""
from __future__ import annotations

import importlib
import json
import re
from pathlib import Path
from typing import Any

from rclpy.parameter import Parameter

from gait_fusion.ros.node import GaitFusionNode
from leg_detector.ros.node import LegDetectorNode
from leg_detector.shared.config import load_yaml_params

LAYOUT = Path(__file__).resolve().parents[1] / "config" / "foxglove_layout.json"
CONFIG = LAYOUT.parent / "triangle.yaml"
SCAN_TOPIC_TYPE = {"/lidar1/scan": "sensor_msgs/msg/LaserScan"}
"""published by the driver or a source, not by the nodes started here"""


def _panel_ids(tree: Any) -> set[str]:
    if isinstance(tree, str):
        return {tree}
    return _panel_ids(tree["first"]) | _panel_ids(tree["second"])


def _message_paths(config: dict[str, Any]) -> list[str]:
    """Every topic or message path a panel reads: 3D topics, plot paths, raw-message paths."""
    paths: list[str] = []
    for panel_id, panel in config.items():
        kind = panel_id.split("!")[0]
        if kind == "3D":
            paths += list(panel["topics"])
        elif kind == "Plot":
            paths += [p["value"] for p in panel["paths"]]
        elif kind == "RawMessages":
            paths.append(panel["topicPath"])
    return paths


def _message_class(type_name: str) -> type:
    pkg, *_, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def _resolve(type_name: str, fields: str) -> None:
    """Walk ``.a.b[:]{key==value}.c`` through the message definitions; AssertionError names what is missing."""
    cls = _message_class(type_name)
    for token in re.findall(r"\.([A-Za-z_][A-Za-z0-9_]*)|(\[:\])|\{([A-Za-z_]+)==\"[^\"]*\"\}", fields):
        field, _, filter_key = token
        if field:
            types = cls.get_fields_and_field_types()
            assert field in types, f"{cls.__name__} has no field {field!r} ({fields})"
            field_type = types[field]
            inner = re.fullmatch(r"sequence<(.+)>", field_type)
            element = inner.group(1) if inner else field_type
            cls = _message_class(element) if "/" in element else type(None)
        elif filter_key:
            assert filter_key in cls.get_fields_and_field_types(), f"{cls.__name__} has no {filter_key!r}"


def test_layout_panels_are_consistent() -> None:
    layout = json.loads(LAYOUT.read_text(encoding="utf-8"))
    assert _panel_ids(layout["layout"]) == set(layout["configById"])
    reference = load_yaml_params([CONFIG], "gait_fusion")["reference_sensor"]
    scene = next(c for k, c in layout["configById"].items() if k.startswith("3D!"))
    assert scene["followTf"] == reference, "the 3D panel shows the shipped config's reference frame"
    assert all(t.startswith(("/gait/", f"/{reference}/")) for t in scene["topics"]), scene["topics"]


def test_layout_reads_published_topics_and_existing_fields(ros_context) -> None:
    layout = json.loads(LAYOUT.read_text(encoding="utf-8"))
    fusion = GaitFusionNode(context=ros_context, parameter_overrides=[Parameter("sensors", value=["lidar1"])])
    detector = LegDetectorNode(context=ros_context, parameter_overrides=[
        Parameter("sensor", value="lidar1"), Parameter("sensors", value=["lidar1"])])
    try:
        published = dict(SCAN_TOPIC_TYPE)
        for node in (fusion, detector):
            for topic, types in node.get_publisher_names_and_types_by_node(node.get_name(), node.get_namespace()):
                published[topic] = types[0]
    finally:
        fusion.destroy_node()
        detector.destroy_node()
    paths = _message_paths(layout["configById"])
    assert any(p.startswith("/gait/parameters") for p in paths) and any("/gait/steps/" in p for p in paths)
    for path in paths:
        topic = re.match(r"(/[A-Za-z0-9_/]+?)(?=[.\[{]|$)", path)
        assert topic is not None, path
        assert topic.group(1) in published, f"{topic.group(1)} is not published by the graph"
        _resolve(published[topic.group(1)], path[topic.end():])


def test_resolver_rejects_a_missing_field() -> None:
    try:
        _resolve("nav_msgs/msg/Odometry", ".pose.pose.positon.x")
    except AssertionError as exc:
        assert "positon" in str(exc)
    else:
        raise AssertionError("a misspelt field passed")
