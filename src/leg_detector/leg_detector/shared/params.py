"""Declares the project's shared parameters on a node (rclpy edge of
:mod:`leg_detector.shared.config`) and keeps a validated SharedConfig current
as they change at run time (for example when multi_calib pushes extrinsics)."""
from __future__ import annotations

from collections.abc import Callable

from rclpy.node import Node
from rclpy.parameter import Parameter

from leg_detector.shared import config as sc
from lidar_driver.node_runtime import ParameterSet, float_range


def _check_noise_k(v: float) -> str | None:
    return None if v > 0.0 else "must be > 0 (standard deviation per metre of range)"


def _check_extrinsics_param(v: list[float]) -> str | None:
    return None if len(v) == 0 else sc.check_extrinsics(list(v))


def declare_shared(params: ParameterSet, node: Node,
                   on_update: Callable[[sc.SharedConfig], None] | None = None) -> sc.SharedConfig:
    """Declare sensors, reference_sensor, extrinsics.<s>, leg_radius,
    cylinder_radius, range_noise_per_m, angle_noise_deg, walkway; return the
    current config and call ``on_update`` with every accepted change."""
    sensors = params.declare("sensors", ["lidar1"], "sensor names; scan topic /<s>/scan, frame <s>",
                             validator=lambda v: sc.check_sensors(list(v)))
    params.declare("reference_sensor", sensors[0], "frame everything is fused in",
                   validator=lambda v: None if v in node.get_parameter("sensors").value
                   else f"not one of sensors {list(node.get_parameter('sensors').value)}")
    for s in sensors:
        params.declare(f"extrinsics.{s}", None, f"[x, y, yaw] of {s} in the reference frame (m, m, rad); "
                       "empty = not calibrated", validator=_check_extrinsics_param,
                       param_type=Parameter.Type.DOUBLE_ARRAY)
    params.declare("leg_radius", sc.DEFAULT_LEG_RADIUS, "shin radius at scan height (m)",
                   validator=sc.check_radius)
    params.declare("cylinder_radius", sc.DEFAULT_CYLINDER_RADIUS, "calibration cylinder radius (m)",
                   validator=sc.check_radius)
    params.declare("range_noise_per_m", sc.DEFAULT_RANGE_NOISE_PER_M,
                   "range noise std per metre: R_d = k d (paper IV-A)", validator=_check_noise_k)
    params.declare("angle_noise_deg", sc.DEFAULT_ANGLE_NOISE_DEG, "bearing noise std R_phi (deg)",
                   floating_point_range=float_range(0.0, 10.0))
    params.declare("walkway", None, "walking-area polygon x1, y1, x2, y2, ... in the reference frame",
                   validator=lambda v: sc.check_polygon(list(v)), param_type=Parameter.Type.DOUBLE_ARRAY)

    def current() -> sc.SharedConfig:
        values = {}
        for name in ("sensors", "reference_sensor", "leg_radius", "cylinder_radius",
                     "range_noise_per_m", "angle_noise_deg", "walkway"):
            v = params.get(name)
            if v is not None:
                values[name] = list(v) if isinstance(v, (list, tuple)) or hasattr(v, "tolist") else v
        for s in values["sensors"]:
            v = params.get(f"extrinsics.{s}")
            if v is not None and len(v):
                values[f"extrinsics.{s}"] = list(v)
        return sc.SharedConfig.from_params(values)

    if on_update is not None:
        shared_names = {"sensors", "reference_sensor", "leg_radius", "cylinder_radius",
                        "range_noise_per_m", "angle_noise_deg", "walkway"}
        params.on_change(lambda changed: on_update(current()) if any(
            n in shared_names or n.startswith("extrinsics.") for n in changed) else None)
    return current()
