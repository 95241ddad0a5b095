"""LiDAR measurement noise model (Duong & Suh 2021, eq. 1-4 and section IV-A).

Range noise has standard deviation ``R_d = k_d * d`` (k_d = 0.001, Table 1 fit;
with an optional range-independent floor sigma_0, ``R_d^2 = sigma_0^2 + (k_d d)^2``,
as real sensors measure: leg_detector.shared.noise_estimation) and bearing noise a constant standard deviation ``R_phi`` (0.001 deg).  A point
``s = d (cos a, sin a)`` (REP-103; the paper uses ``(d sin a, d cos a)``) has the
covariance ``D diag(R_d^2, R_phi^2) D^T`` with ``D = d s / d(d, a)`` (eq. 2, 4).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DEFAULT_RANGE_NOISE_PER_M = 0.001
DEFAULT_ANGLE_NOISE_DEG = 0.001


@dataclass(frozen=True)
class NoiseModel:
    """Standard deviations: range ``hypot(range_noise_floor, range_noise_per_m * d)`` (m),
    bearing ``angle_noise_deg``."""

    range_noise_per_m: float = DEFAULT_RANGE_NOISE_PER_M
    angle_noise_deg: float = DEFAULT_ANGLE_NOISE_DEG
    range_noise_floor: float = 0.0
    """sigma_0 (m), the range-independent part of R_d."""

    def __post_init__(self) -> None:
        if not (np.isfinite(self.range_noise_per_m) and self.range_noise_per_m > 0.0):
            raise ValueError(f"range_noise_per_m must be > 0, got {self.range_noise_per_m}")
        if not (np.isfinite(self.angle_noise_deg) and self.angle_noise_deg >= 0.0):
            raise ValueError(f"angle_noise_deg must be >= 0, got {self.angle_noise_deg}")
        if not (np.isfinite(self.range_noise_floor) and self.range_noise_floor >= 0.0):
            raise ValueError(f"range_noise_floor must be >= 0 m, got {self.range_noise_floor}")

    @property
    def angle_std(self) -> float:
        """Bearing standard deviation in radians."""
        return float(np.deg2rad(self.angle_noise_deg))

    def range_std(self, ranges: np.ndarray) -> np.ndarray:
        """R_d at each range (m)."""
        if self.range_noise_floor == 0.0:
            return self.range_noise_per_m * np.asarray(ranges, dtype=np.float64)
        return np.hypot(self.range_noise_floor, self.range_noise_per_m * np.asarray(ranges, dtype=np.float64))

    def point_covariances(self, ranges: np.ndarray, angles: np.ndarray) -> np.ndarray:
        """(n, 2, 2) covariance of each point, eq. 4, vectorised."""
        d = np.asarray(ranges, dtype=np.float64)
        a = np.asarray(angles, dtype=np.float64)
        c, s = np.cos(a), np.sin(a)
        var_d = self.range_std(d) ** 2
        var_a = (d * self.angle_std) ** 2  # tangential variance d^2 R_phi^2
        cov = np.empty(d.shape + (2, 2))
        cov[..., 0, 0] = var_d * c * c + var_a * s * s
        cov[..., 1, 1] = var_d * s * s + var_a * c * c
        cov[..., 0, 1] = cov[..., 1, 0] = (var_d - var_a) * c * s
        return cov
