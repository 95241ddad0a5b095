"""Exact scans of circular legs for tests and benchmarks (analytic ground truth).

Each ray is intersected exactly with every circle at the ray's own sample time
(so moving legs and occlusion are right), then the noise model's range and
bearing noise (eq. 1-3) is applied: the reported bearing is the grid angle and
the true ray was at grid - dphi, the reported range is the true one + dd.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

from leg_detector.shared.noise_model import NoiseModel
from lidar_driver.scan import Scan

N_SAMPLES = 720
PERIOD = 0.1


def ray_circle_ranges(angles: np.ndarray, centres: np.ndarray, radii: np.ndarray | float) -> np.ndarray:
    """(n,) distance to the nearest circle along each ray, inf when none is hit.

    ``centres`` is (k, 2) for still circles or (n, k, 2) for one set per ray.
    """
    u = np.column_stack((np.cos(angles), np.sin(angles)))
    c = np.broadcast_to(centres, (len(angles),) + np.shape(centres)[-2:])
    radii = np.broadcast_to(np.asarray(radii, dtype=np.float64), c.shape[1:2])
    uc = np.einsum("ni,nki->nk", u, c)
    disc = uc * uc - np.einsum("nki,nki->nk", c, c) + radii * radii
    with np.errstate(invalid="ignore"):
        t = uc - np.sqrt(disc)
    t = np.where((disc >= 0.0) & (t > 0.0), t, np.inf)
    return t.min(axis=1) if t.shape[1] else np.full(len(angles), np.inf)


def legs_scan(centres_at: Callable[[np.ndarray], np.ndarray], radius: float | np.ndarray,
              noise: NoiseModel, rng: np.random.Generator, stamp: float = 0.0,
              frame_id: str = "lidar1", n_samples: int = N_SAMPLES, period: float = PERIOD,
              clockwise: bool = True, range_max: float = 12.0) -> Scan:
    """One turn; ``centres_at(times (n,)) -> (n, k, 2)`` gives the circles at each sample time."""
    inc = (-1.0 if clockwise else 1.0) * 2.0 * np.pi / n_samples
    angle_min = np.pi if clockwise else -np.pi
    grid = angle_min + inc * np.arange(n_samples)
    dt = period / n_samples
    times = stamp + dt * np.arange(n_samples)
    true_angles = grid - rng.normal(0.0, noise.angle_std, n_samples)
    d = ray_circle_ranges(true_angles, centres_at(times), radius)
    hit = np.isfinite(d)
    d[hit] += rng.normal(0.0, 1.0, hit.sum()) * noise.range_std(d[hit])
    d[d > range_max] = np.inf
    return Scan(frame_id, stamp, float(angle_min), float(inc), dt, period, 0.05, range_max, d)


def still_legs_scan(centres: np.ndarray, radius: float | np.ndarray, noise: NoiseModel,
                    rng: np.random.Generator, **kw) -> Scan:
    """A scan of legs standing still at ``centres`` (k, 2)."""
    c = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
    return legs_scan(lambda t: np.broadcast_to(c, (len(t),) + c.shape), radius, noise, rng, **kw)


def smoothstep(x: np.ndarray) -> np.ndarray:
    """3x^2 - 2x^3 on x clipped to [0, 1]."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def gait_legs(t: np.ndarray, start: np.ndarray, heading: float, speed: float, cadence_hz: float = 0.9,
              step_width: float = 0.10, stance: float = 0.6, t_start: float = 0.0,
              turn_at: float | None = None, turn_duration: float = 1.0) -> np.ndarray:
    """(n, 2, 2) true shin centres [left, right] of a person walking a straight line.

    Each leg's fore-aft offset from the body alternates stance (fixed in the
    world) and swing (smoothstep forward); the right leg lags half a stride.
    The left leg is ``step_width/2`` to the left of the heading.  With
    ``turn_at``, the person stops there, turns 180 deg in place over
    ``turn_duration`` (the gait phase frozen, each foot keeping its fore-aft
    offset while the body turns, so every position is continuous) and walks back.
    """
    t = np.asarray(t, dtype=np.float64) - t_start
    period = 1.0 / cadence_hz
    stride = speed * period
    walk_t = t if turn_at is None else np.where(t < turn_at, t, turn_at - (t - turn_at - turn_duration))
    yaw = np.full_like(t, heading)
    if turn_at is not None:
        yaw = heading + np.pi * smoothstep((t - turn_at) / turn_duration)
        walk_t = np.where(t < turn_at, t, np.where(t > turn_at + turn_duration,
                                                   t - turn_duration, turn_at))
    u0 = np.array([np.cos(heading), np.sin(heading)])
    if turn_at is None:
        body = start + np.outer(speed * t, u0)
    else:
        s = np.where(walk_t <= turn_at, walk_t, 2 * turn_at - walk_t)
        body = start + np.outer(speed * s, u0)
    out = np.empty(t.shape + (2, 2))
    fwd = np.column_stack((np.cos(yaw), np.sin(yaw)))
    left = np.column_stack((-np.sin(yaw), np.cos(yaw)))
    for leg, (lag, side) in enumerate(((0.0, 1.0), (0.5, -1.0))):
        phase = (walk_t / period + lag) % 1.0
        in_stance = phase < stance
        rel = np.where(in_stance, 0.5 * stance * stride - speed * phase * period,
                       -0.5 * stance * stride + stance * stride * smoothstep((phase - stance) / (1 - stance)))
        out[:, leg] = body + rel[:, None] * fwd + side * 0.5 * step_width * left
    return out
