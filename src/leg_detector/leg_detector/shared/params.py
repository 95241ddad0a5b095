"""Declares the project's shared parameters on a node (rclpy edge of
:mod:`leg_detector.shared.config`) and keeps a validated SharedConfig current
as they change at run time (for example when multi_calib pushes extrinsics)."""
from __future__ import annotations

from collections.abc import Callable

from rclpy.node import Node

from leg_detector.shared import config as sc
from lidar_driver.node_runtime import ParameterError, ParameterSet
from lidar_driver.param_spec import ParamSpec


def _check_noise_k(v: float) -> str | None:
    return None if v > 0.0 else "must be > 0 (standard deviation per metre of range)"


def _check_extrinsics_param(v: list[float]) -> str | None:
    return None if len(v) == 0 else sc.check_extrinsics(list(v))


SHARED_PARAMETERS = (
    ParamSpec("sensors", ["lidar1"], "sensor names; scan topic /<s>/scan, frame <s>",
              limits=f"unique names matching `{sc.SENSOR_NAME.pattern}`",
              validator=lambda v: sc.check_sensors(list(v))),
    ParamSpec("reference_sensor", "", "frame everything is fused in",
              limits="one of sensors", default_text="the first of sensors"),
    ParamSpec("extrinsics.<s>", None, "[x, y, yaw] of sensor <s> in the reference frame (m, m, rad); "
              "empty = not calibrated", type="double_array", limits="3 finite values, or empty",
              validator=_check_extrinsics_param),
    ParamSpec("range_bias.<s>", 0.0, "m sensor <s>'s ranges read too long (calibrate_bag / calib_node "
              "estimate it); removed before the leg fits", bounds=(-1.0, 1.0)),
    ParamSpec("leg_radius", sc.DEFAULT_LEG_RADIUS, "shin radius at scan height (m)",
              limits="[0.005, 1.0] m", validator=sc.check_radius),
    ParamSpec("cylinder_radius", sc.DEFAULT_CYLINDER_RADIUS, "calibration cylinder radius (m)",
              limits="[0.005, 1.0] m", validator=sc.check_radius),
    ParamSpec("range_noise_per_m", sc.DEFAULT_RANGE_NOISE_PER_M,
              "range noise std per metre: R_d = k d (paper IV-A)", limits="> 0", validator=_check_noise_k),
    ParamSpec("angle_noise_deg", sc.DEFAULT_ANGLE_NOISE_DEG, "bearing noise std R_phi (deg)", bounds=(0.0, 10.0)),
    ParamSpec("noise.<s>", None, "[k, R_phi deg, floor m] sensor <s>'s own noise model; empty = the shared one",
              type="double_array", limits="empty, or 2-3 values k > 0, R_phi >= 0, floor >= 0",
              validator=lambda v: None if len(v) == 0 or (len(v) in (2, 3) and v[0] > 0 and min(v) >= 0)
              else "must be empty or [k > 0, R_phi deg >= 0(, floor m >= 0)]"),
    ParamSpec("noise_source", "measured", "measured: each sensor's noise from its own scans (the given "
              "models until then); given: range_noise_per_m, angle_noise_deg / noise.<s> throughout",
              limits="measured | given", validator=lambda v: None if v in sc.SOURCES else f"must be one of {sc.SOURCES}"),
    ParamSpec("radius_source", "measured", "measured: the walker's leg radius from well-seen scans "
              "(leg_radius the prior); given: leg_radius throughout",
              limits="measured | given", validator=lambda v: None if v in sc.SOURCES else f"must be one of {sc.SOURCES}"),
    ParamSpec("walkway", None, "walking-area polygon x1, y1, x2, y2, ... in the reference frame; empty = no mask",
              type="double_array", limits="empty or >= 3 finite vertices",
              validator=lambda v: sc.check_polygon(list(v))),
)
"""The shared parameters every node declares (one YAML section ``/**``)."""
_SPEC = {spec.name: spec for spec in SHARED_PARAMETERS}


def declare_shared(params: ParameterSet, node: Node,
                   on_update: Callable[[sc.SharedConfig], None] | None = None) -> sc.SharedConfig:
    """Declare :data:`SHARED_PARAMETERS` (``extrinsics.<s>`` once per sensor);
    return the current config and call ``on_update`` with every accepted change."""
    sensors = params.declare_spec(_SPEC["sensors"])
    params.declare_spec(_SPEC["reference_sensor"], default=sensors[0],
                        validator=lambda v: None if v in node.get_parameter("sensors").value
                        else f"not one of sensors {list(node.get_parameter('sensors').value)}")
    for s in sensors:
        params.declare_spec(_SPEC["extrinsics.<s>"], name=f"extrinsics.{s}",
                            description=_SPEC["extrinsics.<s>"].description.replace("<s>", s))
        params.declare_spec(_SPEC["range_bias.<s>"], name=f"range_bias.{s}",
                            description=_SPEC["range_bias.<s>"].description.replace("<s>", s))
        params.declare_spec(_SPEC["noise.<s>"], name=f"noise.{s}",
                            description=_SPEC["noise.<s>"].description.replace("<s>", s))
    # an override of an undeclared parameter is ignored by rclpy: extrinsics.<s> of another sensor is refused
    overrides = getattr(node, "_parameter_overrides", {})
    reason = sc.check_extrinsics_sensors([n.split(".", 1)[1] for n in overrides if n.startswith("extrinsics.")],
                                         list(sensors))
    if reason:
        raise ParameterError(reason)
    for name in ("leg_radius", "cylinder_radius", "range_noise_per_m", "angle_noise_deg", "walkway",
                 "noise_source", "radius_source"):
        params.declare_spec(_SPEC[name])

    def current() -> sc.SharedConfig:
        values = {}
        for name in ("sensors", "reference_sensor", "leg_radius", "cylinder_radius",
                     "range_noise_per_m", "angle_noise_deg", "walkway", "noise_source", "radius_source"):
            v = params.get(name)
            if v is not None:
                values[name] = list(v) if isinstance(v, (list, tuple)) or hasattr(v, "tolist") else v
        for s in values["sensors"]:
            v = params.get(f"extrinsics.{s}")
            if v is not None and len(v):
                values[f"extrinsics.{s}"] = list(v)
            b = params.get(f"range_bias.{s}")
            if b:
                values[f"range_bias.{s}"] = float(b)
            n = params.get(f"noise.{s}")
            if n is not None and len(n):
                values[f"noise.{s}"] = list(n)
        return sc.SharedConfig.from_params(values)

    if on_update is not None:
        shared_names = {"sensors", "reference_sensor", "leg_radius", "cylinder_radius",
                        "range_noise_per_m", "angle_noise_deg", "walkway", "noise_source", "radius_source"}
        params.on_change(lambda changed: on_update(current()) if any(
            n in shared_names or n.startswith(("extrinsics.", "range_bias.", "noise.")) for n in changed) else None)
    return current()
