"""Leg observations of a walker of the family (lidar_driver.sim.gait_family) without
ray casting: each of ``sensors`` unsynchronised sensors sees both shin centres at
``rate_hz`` with isotropic Gaussian noise ``sigma`` (the reference frame is the
world; every sensor at the origin).  Fast ground truth for the gait-event tests:
it isolates the events from the detector (the scan simulator covers that)."""
from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, cast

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


def family_gait(walker, seed: int = 1, **kw: Any) -> tuple[list, list, dict]:
    """(contacts, steps, summary) of the batch chain (combine, associate, spline, gait) on
    :func:`family_observations` of ``walker`` (``kw``: its options), as gait_offline runs them."""
    from gait_fusion.core.combination import combine
    from gait_fusion.offline.pipeline import FusionConfig, fuse, gait_from_trajectories

    obs = family_observations(walker, seed=seed, **kw)
    _, _, trajectories = fuse(combine(obs, identity_poses()), FusionConfig())
    return gait_from_trajectories(trajectories, FusionConfig().steps)


def match_footfalls(steps: Sequence, footfalls: Sequence, slack: float = 0.1) -> dict[int, Any]:
    """id(footfall) -> the step of the same side whose FC is nearest it, within ``slack`` s."""
    out = {}
    for f in footfalls:
        near = [s for s in steps if s.side == f.side and abs(s.foot_contact_t - f.fc_t) <= slack]
        if near:
            out[id(f)] = min(near, key=lambda s: abs(s.foot_contact_t - f.fc_t))
    return out
