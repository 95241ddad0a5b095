"""The cross-package contract: frames, noise model, leg observation, shared configuration and parameters."""

from leg_detector.shared.config import (
    SENSOR_NAME,
    DEFAULT_LEG_RADIUS,
    DEFAULT_CYLINDER_RADIUS,
    check_sensors,
    check_radius,
    check_polygon,
    check_extrinsics,
    SharedConfig,
    flatten_ros_params,
    load_yaml_params,
)
from leg_detector.shared.frames import rotation, Pose2D, wrap_angle
from leg_detector.shared.noise_model import DEFAULT_RANGE_NOISE_PER_M, DEFAULT_ANGLE_NOISE_DEG, NoiseModel
from leg_detector.shared.observation import Side, SIDES, METHODS, LegObservation

__all__ = [
    "SENSOR_NAME",
    "DEFAULT_LEG_RADIUS",
    "DEFAULT_CYLINDER_RADIUS",
    "check_sensors",
    "check_radius",
    "check_polygon",
    "check_extrinsics",
    "SharedConfig",
    "flatten_ros_params",
    "load_yaml_params",
    "rotation",
    "Pose2D",
    "wrap_angle",
    "DEFAULT_RANGE_NOISE_PER_M",
    "DEFAULT_ANGLE_NOISE_DEG",
    "NoiseModel",
    "Side",
    "SIDES",
    "METHODS",
    "LegObservation",
]
