"""The cross-package contract: frames, noise model and chi-square quantiles, leg observation, shared configuration and parameters."""

from leg_detector.shared.chi_square import chi2_quantile, chi2_upper_tail
from leg_detector.shared.config import (
    DEFAULT_CYLINDER_RADIUS,
    DEFAULT_LEG_RADIUS,
    SENSOR_NAME,
    SharedConfig,
    check_extrinsics,
    check_polygon,
    check_radius,
    check_sensors,
    flatten_ros_params,
    load_yaml_params,
)
from leg_detector.shared.frames import Pose2D, rotation, wrap_angle
from leg_detector.shared.noise_model import (
    DEFAULT_ANGLE_NOISE_DEG,
    DEFAULT_RANGE_NOISE_PER_M,
    NoiseModel,
)
from leg_detector.shared.observation import METHODS, SIDES, LegObservation, Side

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
    "chi2_quantile",
    "chi2_upper_tail",
    "Side",
    "SIDES",
    "METHODS",
    "LegObservation",
]
