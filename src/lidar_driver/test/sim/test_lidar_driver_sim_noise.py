"""The sensor noise model (paper §IV-A, eq. 1-3) by chi-square tests over many samples.

For N independent standardised residuals z, sum(z^2) ~ chi2(N): mean N, std
sqrt(2N); we accept within 5 std (false alarm ~6e-7) and check that a wrong
model (constant std) is rejected by the same test, so the test can fail.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from lidar_driver.sim.raycast import simulate
from lidar_driver.sim.scene import Scenario, SensorSpec, Wall

T0 = 50.0


def chi2_ok(z: np.ndarray) -> bool:
    n = z.size
    return abs(float(np.sum(z * z)) - n) < 5.0 * math.sqrt(2.0 * n)


def wall_scans(distance: float, n_scans: int, **kw: object) -> list:
    spec = dict(range_noise_per_m=0.001, angle_noise_deg=0.001, dropout_prob=0.0, stamp_jitter_std=0.0,
                range_max=12.0)
    spec.update(kw)
    sensor = SensorSpec("s", 0.0, 0.0, 0.0, **spec)  # type: ignore[arg-type]
    scen = Scenario([sensor], "s", walls=[Wall(distance, -50.0, distance, 50.0)], t0=T0,
                    duration=n_scans * 0.1 + 0.05, seed=3)
    return list(simulate(scen))


def residuals(scans: list, distance: float, max_angle_deg: float = 30.0) -> tuple[np.ndarray, np.ndarray]:
    a = scans[0].angles()
    sel = np.abs(np.cos(a)) > math.cos(math.radians(max_angle_deg))
    sel &= np.cos(a) > 0
    true = distance / np.cos(a[sel])
    r = np.stack([s.ranges[sel] for s in scans])
    return r - true, np.broadcast_to(true, r.shape)


@pytest.mark.parametrize("distance", [1.0, 5.0])
def test_range_noise_std_is_proportional_to_distance(distance: float) -> None:
    # bearing noise 0.001° moves the range by d tan(a) dphi <= 1e-5 d: 1 % of R_d, negligible
    err, true = residuals(wall_scans(distance, 150), distance)
    z = err / (0.001 * true)
    assert z.size > 10_000
    assert chi2_ok(z)
    assert abs(z.mean()) < 5.0 / math.sqrt(z.size)
    constant = err / (0.001 * 3.0)       # a 3 mm constant-std model: wrong at both distances
    assert not chi2_ok(constant)


def test_bearing_noise_matches_r_phi() -> None:
    # wall at 2 m, no range noise, 0.3° bearing noise: r = D / cos(a + dphi) -> dphi recovered exactly
    scans = wall_scans(2.0, 60, range_noise_per_m=0.0, angle_noise_deg=0.3)
    a = scans[0].angles()
    sel = (np.cos(a) > 0) & (np.abs(np.sin(a)) > math.sin(math.radians(20))) & \
          (np.abs(np.sin(a)) < math.sin(math.radians(50)))
    r = np.stack([s.ranges[sel] for s in scans])
    dphi = np.sign(np.sin(a[sel])) * np.arccos(2.0 / r) - a[sel]
    z = dphi / math.radians(0.3)
    assert chi2_ok(z)
    assert not chi2_ok(dphi / math.radians(0.2))


def test_dropouts_and_range_limits() -> None:
    p = 0.05
    scans = wall_scans(3.0, 40, dropout_prob=p)
    front = np.cos(scans[0].angles()) > math.cos(math.radians(60))
    lost = sum(int(np.isinf(s.ranges[front]).sum()) for s in scans)
    n = len(scans) * int(front.sum())
    assert abs(lost - n * p) < 5.0 * math.sqrt(n * p * (1 - p))     # binomial count
    far = wall_scans(13.0, 3)                                         # beyond range_max = 12 m
    assert all(np.all(np.isinf(s.ranges)) for s in far)
    near = wall_scans(0.1, 3)                                         # inside range_min = 0.15 m
    assert all(np.all(np.isinf(s.ranges[np.abs(s.angles()) < 0.5])) for s in near)


def test_stamp_jitter_statistics() -> None:
    sigma = 0.0005
    sensor = SensorSpec("s", 0, 0, 0, stamp_jitter_std=sigma, phase=0.02)
    scen = Scenario([sensor], "s", walls=[Wall(2, -5, 2, 5)], t0=T0, duration=60.0)
    stamps = np.array([s.stamp for s in simulate(scen)])
    nominal = T0 + 0.02 + 0.1 * np.arange(stamps.size)
    z = (stamps - nominal) / sigma
    assert stamps.size == 599
    assert chi2_ok(z)
