"""One leg centre seen by one sensor in one scan: the detector's output."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

Side = Literal["left", "right", "unknown"]
SIDES: tuple[str, str] = ("left", "right")
METHODS: tuple[str, ...] = ("gls", "ls", "centroid")
_set = object.__setattr__


@dataclass(frozen=True, init=False)
class LegObservation:
    """One leg centre seen by one sensor: side and its confidence, time, centre and covariance in the sensor frame, points, method."""
    sensor: str
    side: Side
    side_confidence: float
    """Probability that ``guess`` is right, in [0.5, 1] for the person's legs
    (0.5 = no idea); 0 for clutter."""
    t: float
    """Observation time (s): when the beam swept the fitted centre's bearing."""
    centre: np.ndarray
    """(2,) centre in the sensor frame (m)."""
    covariance: np.ndarray
    """(2, 2) error covariance of the centre (m^2)."""
    n_points: int
    method: str
    """Centre estimator: 'gls' (eq. 5-11), 'ls' (eq. 12) or 'centroid'."""
    guess: str | None = None
    """Best-guess side ('left' | 'right') of a leg of the tracked person, whatever
    the confidence (``side`` is 'unknown' below the classifier's min_confidence);
    None for a candidate that is not the person's (clutter).  The node publishes
    every observation with a guess on /<s>/legs/<guess>."""

    def __init__(self, sensor: str, side: Side, side_confidence: float, t: float, centre: np.ndarray,
                 covariance: np.ndarray, n_points: int, method: str, guess: str | None = None) -> None:
        # the generated frozen __init__ sets each field by object.__setattr__; one
        # dict is the same instance at less than half the cost (a few per scan)
        _set(self, "__dict__", {"sensor": sensor, "side": side, "side_confidence": side_confidence, "t": t,
                                "centre": centre, "covariance": covariance, "n_points": n_points,
                                "method": method, "guess": guess})

    def with_side(self, side: Side, confidence: float, guess: str | None = None) -> "LegObservation":
        """The same observation with another side, confidence and guess."""
        return LegObservation(self.sensor, side, float(confidence), self.t, self.centre,
                              self.covariance, self.n_points, self.method,
                              guess if guess is not None else (side if side in SIDES else None))
