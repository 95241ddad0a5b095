"""Leg observations of a walker of the family (lidar_driver.sim.gait_family) without
ray casting: each of ``sensors`` unsynchronised sensors sees both shin centres at
``rate_hz`` with isotropic Gaussian noise ``sigma`` (the reference frame is the
world; every sensor at the origin).  Fast ground truth for the gait-event tests:
it isolates the events from the detector (the scan simulator covers that)."""
from __future__ import annotations

from collections.abc import Callable
from typing import cast

import numpy as np

from leg_detector.shared.frames import Pose2D
from leg_detector.shared.observation import LegObservation, Side

SIDES = ("left", "right")


def family_observations(walker, sensors: int = 3, rate_hz: float = 10.0, sigma: float = 0.002,
                        seed: int = 0, side_of: Callable[[str, float], str] | None = None) -> list[LegObservation]:
    """Time-ordered observations of ``walker`` (anything with t0, t_end, positions(t));
    sensor k scans at phase k / (sensors x rate_hz), the left shin 4 ms and the right
    12 ms into each scan; ``side_of(side, t)`` relabels a leg (a side swap)."""
    rng = np.random.default_rng(seed)
    out = []
    cov = np.eye(2) * sigma**2
    for k in range(sensors):
        scans = np.arange(walker.t0 + k / (sensors * rate_hz), walker.t_end, 1.0 / rate_hz)
        for side, delay in zip(SIDES, (0.004, 0.012)):
            t = scans + delay
            p = walker.positions(t)[side] + sigma * rng.standard_normal((len(t), 2))
            for ti, pi in zip(t, p):
                label = side_of(side, float(ti)) if side_of is not None else side
                out.append(LegObservation(f"lidar{k + 1}", cast(Side, label), 1.0, float(ti), pi, cov, 8, "gls"))
    return sorted(out, key=lambda o: o.t)


def identity_poses(sensors: int = 3) -> dict[str, Pose2D]:
    """Every sensor at the reference frame's origin (the observations are in world coordinates)."""
    return {f"lidar{k + 1}": Pose2D(0.0, 0.0, 0.0) for k in range(sensors)}
