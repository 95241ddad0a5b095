"""Data combination (paper section III-D, eq. 24-25): every sensor's leg
observations into the reference frame, pooled and sorted by time.

A covariance maps as ``R P R^T`` (leg_detector.shared.frames.Pose2D.apply_covariance);
the paper's eq. 25 prints ``R^T P R``, which is the map of the inverse rotation
and is wrong for p_ref = R p_s + T (checked by Monte Carlo in the tests).
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from leg_detector.shared.frames import Pose2D
from leg_detector.shared.observation import LegObservation

LEFT, RIGHT, UNKNOWN = 0, 1, -1
SIDE_CODES = {"left": LEFT, "right": RIGHT, "unknown": UNKNOWN}


@dataclass(frozen=True)
class FusedObservations:
    """Observations of all sensors in the reference frame, sorted by time.

    ``side`` holds LEFT / RIGHT / UNKNOWN codes; ``sensor`` indexes ``sensors``;
    ``guess`` the detector's best-guess side (LEFT / RIGHT, UNKNOWN = none) and
    ``confidence`` the probability that it is right (0.5 = no idea).  Without
    them, a labelled observation is its own sure guess and an unlabelled one
    has none."""

    t: np.ndarray
    centre: np.ndarray
    covariance: np.ndarray
    side: np.ndarray
    sensor: np.ndarray
    sensors: tuple[str, ...]
    guess: np.ndarray | None = None
    confidence: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.guess is None:
            object.__setattr__(self, "guess", np.asarray(self.side, dtype=np.int8).copy())
        if self.confidence is None:
            object.__setattr__(self, "confidence", np.where(np.asarray(self.side) == UNKNOWN, 0.5, 1.0))

    def __len__(self) -> int:
        return len(self.t)

    def select(self, mask: np.ndarray) -> "FusedObservations":
        """The observations selected by a boolean mask or an index array."""
        assert self.guess is not None and self.confidence is not None   # filled by __post_init__
        return FusedObservations(self.t[mask], self.centre[mask], self.covariance[mask], self.side[mask],
                                 self.sensor[mask], self.sensors, self.guess[mask], self.confidence[mask])

    def with_sides(self, side: np.ndarray) -> "FusedObservations":
        """New sides; the detector's guesses and confidences are kept."""
        return FusedObservations(self.t, self.centre, self.covariance, np.asarray(side), self.sensor, self.sensors,
                                 self.guess, self.confidence)

    def with_guesses(self, guess: np.ndarray, confidence: np.ndarray) -> "FusedObservations":
        """The same observations with other side guesses and confidences."""
        return FusedObservations(self.t, self.centre, self.covariance, self.side, self.sensor, self.sensors,
                                 np.asarray(guess, dtype=np.int8), np.asarray(confidence, dtype=np.float64))

    def of_side(self, side: int) -> "FusedObservations":
        """The observations labelled ``side`` (LEFT, RIGHT or UNKNOWN)."""
        return self.select(self.side == side)


def empty(sensors: tuple[str, ...] = ()) -> FusedObservations:
    """No observations (of ``sensors``)."""
    return FusedObservations(np.zeros(0), np.zeros((0, 2)), np.zeros((0, 2, 2)),
                             np.zeros(0, dtype=np.int8), np.zeros(0, dtype=np.int16), sensors)


def combine(observations: Iterable[LegObservation], poses: Mapping[str, Pose2D]) -> FusedObservations:
    """Transform (eq. 24, 25 corrected) and pool; raise ValueError for a sensor
    without extrinsics (nothing is transformed with a guessed pose)."""
    obs = list(observations)
    if not obs:
        return empty(tuple(sorted(poses)))
    sensors, index = sensor_index((o.sensor for o in obs), poses)
    sensor = np.array([index[o.sensor] for o in obs], dtype=np.int16)
    t = np.array([o.t for o in obs], dtype=np.float64)
    centre = np.array([np.asarray(o.centre, dtype=np.float64) for o in obs]).reshape(-1, 2)
    cov = np.array([np.asarray(o.covariance, dtype=np.float64) for o in obs]).reshape(-1, 2, 2)
    side = np.array([SIDE_CODES[o.side] for o in obs], dtype=np.int8)
    guess = np.array([SIDE_CODES[o.guess or o.side] for o in obs], dtype=np.int8)
    confidence = np.array([o.side_confidence for o in obs], dtype=np.float64)
    return combine_arrays(t, centre, cov, side, sensor, sensors, poses, guess, confidence)


def sensor_index(names: Iterable[str], poses: Mapping[str, Pose2D]) -> tuple[tuple[str, ...], dict[str, int]]:
    """(the sensors seen, sorted; each one's index) of the observations' sensor
    names; ValueError for a sensor without extrinsics (nothing is transformed
    with a guessed pose)."""
    sensors = tuple(sorted(set(names)))
    missing = [s for s in sensors if s not in poses]
    if missing:
        raise ValueError(f"no extrinsics for sensor(s) {missing}; known: {sorted(poses)}")
    return sensors, {s: i for i, s in enumerate(sensors)}


def combine_arrays(t: np.ndarray, centre: np.ndarray, cov: np.ndarray, side: np.ndarray,
                   sensor: np.ndarray, sensors: tuple[str, ...],
                   poses: Mapping[str, Pose2D], guess: np.ndarray | None = None,
                   confidence: np.ndarray | None = None) -> FusedObservations:
    """Array form of :func:`combine` (sensor-frame inputs, one pose per sensor)."""
    centre_ref = np.empty_like(centre)
    cov_ref = np.empty_like(cov)
    for i, name in enumerate(sensors):
        m = sensor == i
        pose = poses[name]
        centre_ref[m] = pose.apply(centre[m])
        cov_ref[m] = pose.apply_covariance(cov[m])
    order = np.argsort(t, kind="stable")
    return FusedObservations(t[order], centre_ref[order], cov_ref[order], side[order], sensor[order], sensors,
                             None if guess is None else np.asarray(guess, dtype=np.int8)[order],
                             None if confidence is None else np.asarray(confidence, dtype=np.float64)[order])
