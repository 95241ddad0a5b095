"""The project's shared parameters (one YAML, ``/**: ros__parameters:``), as a
pure value with validation.  Nodes declare them through
``leg_detector.shared.params``; offline tools read them with :func:`load_yaml_params`.
Their descriptions, defaults and ranges: ``leg_detector.shared.params.SHARED_PARAMETERS``
(docs/parameters.md is generated from it).
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from leg_detector.shared.frames import Pose2D
from leg_detector.shared.noise_model import DEFAULT_ANGLE_NOISE_DEG, DEFAULT_RANGE_NOISE_PER_M, NoiseModel

SENSOR_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
DEFAULT_LEG_RADIUS = 0.055
DEFAULT_CYLINDER_RADIUS = 0.05
SOURCES = ("measured", "given")


def check_sensors(names: list[str]) -> str | None:
    """Why a list of sensor names is invalid (empty, duplicated, not a topic-safe word), or None."""
    if not names:
        return "at least one sensor name is needed"
    for n in names:
        if not SENSOR_NAME.match(n):
            return f"sensor name {n!r} must match {SENSOR_NAME.pattern} (it becomes a topic namespace and a frame)"
    if len(set(names)) != len(names):
        return "sensor names must be unique"
    return None


def check_radius(r: float) -> str | None:
    """Why ``r`` is not a radius in [0.005, 1.0] m, or None."""
    return None if np.isfinite(r) and 0.005 <= r <= 1.0 else "must be a radius in [0.005, 1.0] m"


def check_polygon(flat: list[float]) -> str | None:
    """Empty (no mask) or at least three finite vertices as x1, y1, x2, y2, ..."""
    if len(flat) == 0:
        return None
    if len(flat) % 2 or len(flat) < 6:
        return "needs an even number of values, at least three vertices (x1, y1, x2, y2, x3, y3, ...)"
    if not np.all(np.isfinite(flat)):
        return "vertices must be finite"
    return None


def check_extrinsics(values: list[float]) -> str | None:
    """Why ``values`` are not an extrinsic [x, y, yaw], or None."""
    try:
        Pose2D.from_sequence(values)
    except ValueError as exc:
        return str(exc)
    return None


def check_extrinsics_sensors(names: Any, sensors: list[str]) -> str | None:
    """Extrinsics only for sensors of ``sensors`` (another name is a typo or a missing sensor)."""
    stray = sorted(n for n in names if n not in sensors)
    if stray:
        return (f"extrinsics.{stray[0]}: {stray[0]!r} is not in sensors {list(sensors)} "
                "(add it to sensors or remove its extrinsics)")
    return None


@dataclass
class SharedConfig:
    """The parameters every node shares: sensors, reference, extrinsics, radii, noise model, walkway."""
    sensors: list[str] = field(default_factory=lambda: ["lidar1"])
    reference_sensor: str = "lidar1"
    extrinsics: dict[str, Pose2D] = field(default_factory=dict)
    range_bias: dict[str, float] = field(default_factory=dict)
    """Per sensor, m its ranges read too long (multi_calib estimates it); absent = 0."""
    leg_radius: float = DEFAULT_LEG_RADIUS
    cylinder_radius: float = DEFAULT_CYLINDER_RADIUS
    range_noise_per_m: float = DEFAULT_RANGE_NOISE_PER_M
    angle_noise_deg: float = DEFAULT_ANGLE_NOISE_DEG
    walkway: list[float] = field(default_factory=list)
    sensor_noise: dict[str, NoiseModel] = field(default_factory=dict)
    """Per sensor, its own noise model (``noise.<s>: [k, R_phi deg, floor m]``); absent = the shared one."""
    noise_source: str = "measured"
    """'measured': every sensor's noise from its own scans (the models above until then); 'given'."""
    radius_source: str = "measured"
    """'measured': the walker's leg radius from the data (leg_radius the prior); 'given'."""

    def noise_of(self, sensor: str) -> NoiseModel:
        """Sensor ``sensor``'s noise model: its own ``noise.<s>`` if given, else the shared one."""
        return self.sensor_noise.get(sensor, self.noise)

    def validate(self) -> None:
        """Raise ValueError naming the first invalid parameter and why."""
        for name, reason in (("sensors", check_sensors(self.sensors)),
                             ("leg_radius", check_radius(self.leg_radius)),
                             ("cylinder_radius", check_radius(self.cylinder_radius)),
                             ("walkway", check_polygon(self.walkway))):
            if reason:
                raise ValueError(f"{name}: {reason}")
        if self.reference_sensor not in self.sensors:
            raise ValueError(f"reference_sensor {self.reference_sensor!r} is not in sensors {self.sensors}")
        reason = check_extrinsics_sensors(self.extrinsics, self.sensors)
        if reason:
            raise ValueError(reason)
        stray = [s for s in self.range_bias if s not in self.sensors]
        if stray:
            raise ValueError(f"range_bias.{stray[0]}: {stray[0]!r} is not in sensors {list(self.sensors)}")
        NoiseModel(self.range_noise_per_m, self.angle_noise_deg)
        for name, value in (("noise_source", self.noise_source), ("radius_source", self.radius_source)):
            if value not in SOURCES:
                raise ValueError(f"{name}: expected one of {SOURCES}, got {value!r}")
        stray = [s for s in self.sensor_noise if s not in self.sensors]
        if stray:
            raise ValueError(f"noise.{stray[0]}: {stray[0]!r} is not in sensors {list(self.sensors)}")

    @property
    def noise(self) -> NoiseModel:
        """The shared noise model (eq. 1-4)."""
        return NoiseModel(self.range_noise_per_m, self.angle_noise_deg)

    def pose_of(self, sensor: str) -> Pose2D:
        """Extrinsics of ``sensor``; the reference sensor is the identity."""
        if sensor == self.reference_sensor:
            return Pose2D()
        if sensor not in self.extrinsics:
            raise KeyError(f"no extrinsics.{sensor} given (calibrate first, or set it in the YAML)")
        return self.extrinsics[sensor]

    def walkway_polygon(self) -> np.ndarray:
        """The walkway polygon (k, 2) in the reference frame (empty: no walkway)."""
        return np.asarray(self.walkway, dtype=np.float64).reshape(-1, 2)

    @classmethod
    def from_params(cls, params: dict[str, Any]) -> "SharedConfig":
        """From a flat parameter dict (dotted names, as rclpy or a YAML gives them)."""
        base = cls()
        _expect(params, "sensors", "a list of sensor names", lambda v: isinstance(v, (list, tuple))
                and all(isinstance(n, str) for n in v))
        for name in ("leg_radius", "cylinder_radius", "range_noise_per_m", "angle_noise_deg"):
            _expect(params, name, "a number", lambda v: isinstance(v, (int, float)) and not isinstance(v, bool))
        _expect(params, "reference_sensor", "a sensor name", lambda v: isinstance(v, str))
        _expect(params, "walkway", "a list of numbers x1, y1, x2, y2, ...", lambda v: isinstance(v, (list, tuple))
                and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v))
        sensors = list(params.get("sensors", base.sensors))
        cfg = cls(
            sensors=sensors,
            reference_sensor=str(params.get("reference_sensor", sensors[0] if sensors else "")),
            leg_radius=float(params.get("leg_radius", base.leg_radius)),
            cylinder_radius=float(params.get("cylinder_radius", base.cylinder_radius)),
            range_noise_per_m=float(params.get("range_noise_per_m", base.range_noise_per_m)),
            angle_noise_deg=float(params.get("angle_noise_deg", base.angle_noise_deg)),
            walkway=[float(v) for v in params.get("walkway", [])],
            noise_source=str(params.get("noise_source", base.noise_source)),
            radius_source=str(params.get("radius_source", base.radius_source)),
        )
        for key, value in params.items():
            if key.startswith("noise.") and not (isinstance(value, (list, tuple)) and len(value) == 0):
                _expect(params, key, "[k, R_phi deg, floor m] (two or three numbers)",
                        lambda v: isinstance(v, (list, tuple)) and len(v) in (2, 3)
                        and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v))
                try:
                    cfg.sensor_noise[key.split(".", 1)[1]] = NoiseModel(*(float(x) for x in value))
                except ValueError as exc:
                    raise ValueError(f"{key}: {exc}") from None
            if key.startswith("range_bias."):
                _expect(params, key, "a number (m)", lambda v: isinstance(v, (int, float)) and not isinstance(v, bool))
                cfg.range_bias[key.split(".", 1)[1]] = float(value)
            if key.startswith("extrinsics."):
                _expect(params, key, "[x, y, yaw] (three numbers)", lambda v: isinstance(v, (list, tuple)))
                try:
                    cfg.extrinsics[key.split(".", 1)[1]] = Pose2D.from_sequence(value)
                except (TypeError, ValueError) as exc:
                    raise ValueError(f"{key}: {exc}") from None
        cfg.validate()
        return cfg


def _expect(params: dict[str, Any], name: str, what: str, ok: Any) -> None:
    """ValueError '<name>: expected <what>, got <value>' unless the value (when given) passes ``ok``."""
    if name in params and not ok(params[name]):
        raise ValueError(f"{name}: expected {what}, got {params[name]!r}")


def flatten_ros_params(tree: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested mapping -> dotted names (``extrinsics: {b: [..]}`` -> ``extrinsics.b``)."""
    out: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flatten_ros_params(value, name + "."))
        else:
            out[name] = value
    return out


def load_yaml_params(paths: list[str | Path], node_name: str | None = None) -> dict[str, Any]:
    """Merge ros__parameters from YAML files: ``/**`` first, then ``node_name``
    (with or without a leading slash); later files override earlier ones."""
    import yaml

    merged: dict[str, Any] = {}
    for path in paths:
        with open(path, encoding="utf-8") as fh:
            doc = yaml.safe_load(fh) or {}
        if not isinstance(doc, dict):
            raise ValueError(f"{path}: not a ros__parameters YAML mapping")
        keys = ["/**"] + ([node_name, "/" + node_name.lstrip("/")] if node_name else [])
        for key in keys:
            section = doc.get(key)
            if isinstance(section, dict) and isinstance(section.get("ros__parameters"), dict):
                merged.update(flatten_ros_params(section["ros__parameters"]))
    return merged
