"""Analytic cylinder observations for tests and benchmarks: exact ray/circle
intersections from known sensor poses, perturbed by the paper's noise model
(eq. 1-3: range noise N(0, (k d)^2), bearing noise N(0, R_phi^2)).

This is ground truth by construction, independent of the simulator; the
calibration cores never import it.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from leg_detector.frames import Pose2D
from lidar_driver.scan import Scan
from leg_detector.noise_model import NoiseModel
from multi_calib.observation import CylinderObservation


def ray_circle_ranges(angles: np.ndarray, centre: np.ndarray, radius: float) -> np.ndarray:
    """Range of the first intersection of rays from the origin with the circle (inf = miss)."""
    d = np.column_stack((np.cos(angles), np.sin(angles)))
    b = d @ centre
    disc = b * b - (centre @ centre - radius * radius)
    with np.errstate(invalid="ignore"):
        r = b - np.sqrt(disc)
    return np.where((disc > 0.0) & (r > 0.0), r, np.inf)


def observe_cylinder(sensor_pose: Pose2D, centre_ref: np.ndarray, radius: float, noise: NoiseModel,
                     rng: np.random.Generator, angle_step: float = np.deg2rad(0.5),
                     n_scans: int = 10) -> np.ndarray:
    """(n, 2) noisy points (sensor frame) of the cylinder over ``n_scans`` turns,
    each turn with a random bearing phase."""
    c = sensor_pose.inverse().apply(np.asarray(centre_ref, dtype=np.float64))
    dist = float(np.hypot(*c))
    half = np.arcsin(min(radius / dist, 1.0))
    bearing = np.arctan2(c[1], c[0])
    out = []
    for _ in range(n_scans):
        phase = rng.uniform(0.0, angle_step)
        a = np.arange(bearing - half + phase, bearing + half, angle_step)
        r = ray_circle_ranges(a, c, radius)
        ok = np.isfinite(r)
        a, r = a[ok], r[ok]
        r_meas = r + rng.normal(size=r.shape) * noise.range_std(r)
        a_meas = a + rng.normal(size=a.shape) * noise.angle_std
        out.append(np.column_stack((r_meas * np.cos(a_meas), r_meas * np.sin(a_meas))))
    return np.concatenate(out) if out else np.zeros((0, 2))


def synthetic_observations(poses: Mapping[str, Pose2D], centres: np.ndarray, radius: float,
                           noise: NoiseModel, rng: np.random.Generator,
                           visible: Sequence[Sequence[str]] | None = None,
                           angle_step: float = np.deg2rad(0.5), n_scans: int = 10,
                           model_noise: NoiseModel | None = None) -> list[CylinderObservation]:
    """Observations of every position by the sensors in ``visible[k]`` (default all).

    ``model_noise`` is the model the covariances are computed with (default ``noise``).
    """
    model = model_noise or noise
    obs = []
    for k, centre in enumerate(np.asarray(centres, dtype=np.float64)):
        for s in (visible[k] if visible is not None else list(poses)):
            pts = observe_cylinder(poses[s], centre, radius, noise, rng, angle_step, n_scans)
            if pts.shape[0] >= 2:
                obs.append(CylinderObservation.from_points(s, k, pts, model, n_scans=n_scans))
    return obs


Layout = tuple[dict[str, Pose2D], np.ndarray, list[list[str]]]
"""Sensor poses in the reference frame, cylinder centres (m, 2), who sees each position."""


def triangle_layout() -> Layout:
    """The paper's Fig. 6 shape: three sensors around a walkway, every sensor sees
    all m = 5 positions."""
    poses = {"lidar1": Pose2D(), "lidar2": Pose2D(3.0, 0.2, 2.6), "lidar3": Pose2D(1.4, 2.7, -1.9)}
    centres = np.array([[1.5, 1.0], [0.9, 0.6], [2.2, 1.5], [1.1, 1.7], [2.0, 0.5]])
    return poses, centres, [list(poses)] * len(centres)


def line_layout() -> Layout:
    """The paper's Fig. 12 shape: three sensors 4 m apart along one side of the
    walkway; positions only between neighbours (1-2 and 2-3), so lidar3 is
    reached through lidar2."""
    poses = {"lidar1": Pose2D(), "lidar2": Pose2D(4.0, 0.1, 0.05), "lidar3": Pose2D(8.0, -0.1, -0.04)}
    pair12 = [[1.0, 0.8], [2.0, 1.4], [3.0, 0.7], [2.2, 0.4]]
    pair23 = [[5.0, 0.9], [6.0, 1.5], [7.0, 0.6], [6.2, 0.3]]
    centres = np.array(pair12 + pair23)
    visible = [["lidar1", "lidar2"]] * len(pair12) + [["lidar2", "lidar3"]] * len(pair23)
    return poses, centres, visible


def ray_segment_ranges(angles: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Range to the segment a-b along rays from the origin (inf = miss)."""
    d = np.column_stack((np.cos(angles), np.sin(angles)))
    e = b - a
    den = d[:, 0] * (-e[1]) - d[:, 1] * (-e[0])
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (a[0] * (-e[1]) - a[1] * (-e[0])) / den
        u = (d[:, 0] * a[1] - d[:, 1] * a[0]) / den
    return np.where((np.abs(den) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1), t, np.inf)


def render_scan(frame_id: str, stamp: float, sensor_pose: Pose2D,
                circles: Sequence[tuple[np.ndarray, float]],
                segments: Sequence[tuple[np.ndarray, np.ndarray]], noise: NoiseModel,
                rng: np.random.Generator, n_samples: int = 800, scan_time: float = 0.1,
                range_max: float = 12.0) -> Scan:
    """One clockwise full turn (angle_increment < 0, as an upright RPLIDAR) of a
    scene of circles and wall segments given in the reference frame."""
    inc = -2.0 * np.pi / n_samples
    a = np.pi + inc * np.arange(n_samples)
    inv = sensor_pose.inverse()
    ray = a + rng.normal(size=n_samples) * noise.angle_std     # bearing noise: the ray taken is off a
    r = np.full(n_samples, np.inf)
    for centre, radius in circles:
        r = np.minimum(r, ray_circle_ranges(ray, inv.apply(np.asarray(centre, float)), radius))
    for p, q in segments:
        r = np.minimum(r, ray_segment_ranges(ray, inv.apply(np.asarray(p, float)), inv.apply(np.asarray(q, float))))
    hit = np.isfinite(r) & (r <= range_max)
    meas = np.where(hit, r + rng.normal(size=n_samples) * noise.range_std(np.where(hit, r, 0.0)), np.inf)
    return Scan(frame_id, stamp, float(np.pi), inc, scan_time / n_samples, scan_time,
                0.15, range_max, meas)
