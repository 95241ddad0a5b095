"""An analytic two-leg walk with exact contacts, and covariance-consistent
observations of it by several sensors: ground truth for the unit tests and
benchmarks (independent of the scan simulator).

Leg s moves along +x as x_s(t) = v t - beta v T/(2 pi) sin(2 pi (t - phi_s)/T),
y_s = y0 +- w/2, so its speed v (1 - beta cos(...)) has its minimum v (1 - beta) > 0
at t = phi_s + k T (the contacts; the shin never stops) and peaks at 2v-ish
between them.  Step length v T / 2, stride v T, step time T / 2, width w.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gait_fusion.core.combination import LEFT, RIGHT, FusedObservations, combine_arrays
from leg_detector.shared.frames import Pose2D


@dataclass(frozen=True)
class AnalyticWalk:
    """The analytic two-leg walk above: speed, stride time, beta, width, duration and start."""
    speed: float = 1.2
    stride_time: float = 1.1
    beta: float = 0.85
    width: float = 0.12
    duration: float = 6.0
    x0: float = 0.0
    y0: float = 1.0

    def phase(self, side: int) -> float:
        """Contact phase of ``side`` (s): 0 for the right leg, half a stride for the left."""
        return 0.0 if side == RIGHT else 0.5 * self.stride_time

    def position(self, side: int, t: np.ndarray) -> np.ndarray:
        """Shin centres (n, 2) of ``side`` at times ``t``."""
        t = np.asarray(t, dtype=float)
        w = 2 * np.pi / self.stride_time
        x = self.x0 + self.speed * t - self.beta * self.speed / w * np.sin(w * (t - self.phase(side)))
        y = np.full_like(t, self.y0 + (self.width / 2 if side == LEFT else -self.width / 2))
        return np.stack([x, y], axis=-1)

    def velocity(self, side: int, t: np.ndarray) -> np.ndarray:
        """Shin velocities (n, 2) of ``side`` at times ``t``."""
        t = np.asarray(t, dtype=float)
        w = 2 * np.pi / self.stride_time
        vx = self.speed * (1 - self.beta * np.cos(w * (t - self.phase(side))))
        return np.stack([vx, np.zeros_like(t)], axis=-1)

    def contact_times(self, side: int, t_from: float, t_to: float) -> np.ndarray:
        """Contact times of ``side`` in [t_from, t_to] (the speed minima)."""
        k = np.arange(np.ceil((t_from - self.phase(side)) / self.stride_time),
                      np.floor((t_to - self.phase(side)) / self.stride_time) + 1)
        return self.phase(side) + k * self.stride_time


@dataclass(frozen=True)
class SensorModel:
    """Isotropic-ish leg-centre noise growing with range: std (sigma0 + k d)
    radially and ``tangential_ratio`` times that tangentially."""

    pose: Pose2D
    rate_hz: float = 10.0
    offset: float = 0.0
    sigma0: float = 0.002
    k: float = 0.002
    tangential_ratio: float = 1.6


def observe(walk: AnalyticWalk, sensors: dict[str, SensorModel], rng: np.random.Generator
            ) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """Per sensor: (t, side, centre in the sensor frame, covariance in the sensor
    frame) of both legs at every scan, the right leg a few ms after the left as
    a spinning sensor would sweep them; noise drawn from the stated covariance."""
    out = {}
    for name, m in sensors.items():
        scans = np.arange(m.offset, walk.duration, 1.0 / m.rate_hz)
        t = np.concatenate([scans + 0.004, scans + 0.012])
        side = np.concatenate([np.full(len(scans), LEFT), np.full(len(scans), RIGHT)]).astype(np.int8)
        truth_ref = np.concatenate([walk.position(LEFT, scans + 0.004), walk.position(RIGHT, scans + 0.012)])
        truth_s = m.pose.inverse().apply(truth_ref)
        d = np.linalg.norm(truth_s, axis=1)
        u = truth_s / d[:, None]
        radial = m.sigma0 + m.k * d
        cov = (radial**2)[:, None, None] * np.einsum("ni,nj->nij", u, u) \
            + ((m.tangential_ratio * radial) ** 2)[:, None, None] * np.einsum("ni,nj->nij", u @ np.array([[0, -1], [1, 0]]).T,
                                                                          u @ np.array([[0, -1], [1, 0]]).T)
        noise = np.einsum("nij,nj->ni", np.linalg.cholesky(cov), rng.standard_normal((len(t), 2)))
        order = np.argsort(t)
        out[name] = (t[order], side[order], (truth_s + noise)[order], cov[order])
    return out


def triangle_sensors(rate_hz: float = 10.0) -> dict[str, SensorModel]:
    """Three sensors around a 6 m walk along x (reference sensor at the origin)."""
    return {"lidar1": SensorModel(Pose2D(0.0, 0.0, 0.0), rate_hz, 0.0),
            "lidar2": SensorModel(Pose2D(7.5, 0.0, 2.0), rate_hz, 0.037),
            "lidar3": SensorModel(Pose2D(3.5, 2.4, -1.2), rate_hz, 0.071)}


def fused_observations(walk: AnalyticWalk, sensors: dict[str, SensorModel],
                       rng: np.random.Generator) -> FusedObservations:
    """:func:`observe` of every sensor, combined into the reference frame."""
    per = observe(walk, sensors, rng)
    names = tuple(per)
    t = np.concatenate([per[n][0] for n in names])
    side = np.concatenate([per[n][1] for n in names])
    centre = np.concatenate([per[n][2] for n in names])
    cov = np.concatenate([per[n][3] for n in names])
    sensor = np.concatenate([np.full(len(per[n][0]), i, dtype=np.int16) for i, n in enumerate(names)])
    return combine_arrays(t, centre, cov, side, sensor, names, {n: m.pose for n, m in sensors.items()})
