"""Exact scans of circular legs for tests and benchmarks (analytic ground truth).

Each ray is intersected exactly with every circle at the ray's own sample time
(so moving legs and occlusion are right), then the noise model's range and
bearing noise (eq. 1-3) is applied: the reported bearing is the grid angle and
the true ray was at grid - dphi, the reported range is the true one + dd.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

from leg_detector.noise_model import NoiseModel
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
    c = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
    return legs_scan(lambda t: np.broadcast_to(c, (len(t),) + c.shape), radius, noise, rng, **kw)
