"""2-D rigid transforms between a sensor frame and the reference frame.

The extrinsics of sensor ``s`` are ``(x, y, yaw)``: ``p_ref = R(yaw) p_s + (x, y)``
(the paper's eq. 13/24 with theta = yaw and T = (x, y)).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def rotation(yaw: float) -> np.ndarray:
    """2x2 rotation matrix of ``yaw`` (rad)."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s], [s, c]])


@dataclass(frozen=True)
class Pose2D:
    """A 2D pose (x, y, yaw) of a child frame in its parent: the extrinsic of a sensor in the reference frame (eq. 24)."""
    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0

    @classmethod
    def from_sequence(cls, values: "list[float] | tuple[float, ...] | np.ndarray") -> "Pose2D":
        """A pose from three finite numbers [x, y, yaw]; ValueError otherwise."""
        vals = [float(v) for v in values]
        if len(vals) != 3 or not all(np.isfinite(vals)):
            raise ValueError(f"extrinsics must be three finite numbers [x, y, yaw], got {list(values)}")
        return cls(*vals)

    def as_list(self) -> list[float]:
        """[x, y, yaw]."""
        return [self.x, self.y, self.yaw]

    @property
    def translation(self) -> np.ndarray:
        """(2,) translation [x, y]."""
        return np.array([self.x, self.y])

    @property
    def matrix(self) -> np.ndarray:
        """Rotation matrix R of the yaw."""
        return rotation(self.yaw)

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Map (..., 2) points from this frame into the parent frame (eq. 24)."""
        return np.asarray(points) @ self.matrix.T + self.translation

    def apply_covariance(self, covs: np.ndarray) -> np.ndarray:
        """Map (..., 2, 2) covariances into the parent frame: R P R^T.

        The paper's eq. 25 writes R^T P R, which is the inverse map; a
        covariance of p_ref = R p_s + T is R P R^T.
        """
        r = self.matrix
        return r @ np.asarray(covs) @ r.T

    def inverse(self) -> "Pose2D":
        """The parent's pose in this frame (R^T, -R^T t)."""
        r_t = self.matrix.T
        t = -r_t @ self.translation
        return Pose2D(float(t[0]), float(t[1]), -self.yaw)

    def compose(self, child: "Pose2D") -> "Pose2D":
        """This pose applied after ``child`` (parent <- self <- child)."""
        t = self.apply(child.translation)
        return Pose2D(float(t[0]), float(t[1]), float(wrap_angle(self.yaw + child.yaw)))


def wrap_angle(a: float | np.ndarray) -> float | np.ndarray:
    """Wrap to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi if isinstance(a, np.ndarray) \
        else float((a + np.pi) % (2.0 * np.pi) - np.pi)
