"""What the calibration cores exchange: the cylinder as one sensor saw it at one
position (paper section III-C: the points s_{i,L,k} of LiDAR L at position k)."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from leg_detector.shared.noise_model import NoiseModel


@dataclass(frozen=True)
class CylinderObservation:
    """All points of the cylinder seen by ``sensor`` at ``position`` (sensor frame)."""

    sensor: str
    position: int
    points: np.ndarray
    """(n, 2) points in the sensor frame (m)."""
    covariances: np.ndarray
    """(n, 2, 2) covariance of each point, eq. 4."""
    time_window: tuple[float, float] = (np.nan, np.nan)
    n_scans: int = 0
    notes: tuple[str, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        pts = np.asarray(self.points, dtype=np.float64)
        covs = np.asarray(self.covariances, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 2:
            raise ValueError(f"{self.sensor} position {self.position}: points must be (n >= 2, 2), "
                             f"got shape {pts.shape}")
        if covs.shape != (pts.shape[0], 2, 2):
            raise ValueError(f"{self.sensor} position {self.position}: covariances must be "
                             f"({pts.shape[0]}, 2, 2), got {covs.shape}")
        if not (np.all(np.isfinite(pts)) and np.all(np.isfinite(covs))):
            raise ValueError(f"{self.sensor} position {self.position}: non-finite points or covariances")
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "covariances", covs)

    @property
    def n_points(self) -> int:
        """Number of points of the cylinder."""
        return int(self.points.shape[0])

    @classmethod
    def from_points(cls, sensor: str, position: int, points: np.ndarray, noise: NoiseModel,
                    **kwargs: Any) -> "CylinderObservation":
        """Covariances from the noise model at each point's range and bearing (eq. 1-4)."""
        pts = np.asarray(points, dtype=np.float64)
        ranges = np.hypot(pts[:, 0], pts[:, 1])
        angles = np.arctan2(pts[:, 1], pts[:, 0])
        return cls(sensor, position, pts, noise.point_covariances(ranges, angles), **kwargs)


class CalibrationError(ValueError):
    """The captured data cannot give a calibration; the message says why and what to do.
    No result is written when it is raised."""
