"""One leg centre seen by one sensor in one scan: the detector's output."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

Side = Literal["left", "right", "unknown"]
SIDES: tuple[str, str] = ("left", "right")
METHODS: tuple[str, ...] = ("gls", "ls", "centroid")


@dataclass(frozen=True)
class LegObservation:
    sensor: str
    side: Side
    side_confidence: float
    """Probability-like confidence of ``side`` in [0, 1] (0 for 'unknown')."""
    t: float
    """Observation time (s): when the beam swept the fitted centre's bearing."""
    centre: np.ndarray
    """(2,) centre in the sensor frame (m)."""
    covariance: np.ndarray
    """(2, 2) error covariance of the centre (m^2)."""
    n_points: int
    method: str
    """Centre estimator: 'gls' (eq. 5-11), 'ls' (eq. 12) or 'centroid'."""

    def with_side(self, side: Side, confidence: float) -> "LegObservation":
        return LegObservation(self.sensor, side, float(confidence), self.t, self.centre,
                              self.covariance, self.n_points, self.method)
