"""Joint GLS (eq. 14-23) on simulator recordings through the full path
(scans -> detection -> capture -> solve), against the simulator's truth."""
from __future__ import annotations

import numpy as np
import pytest

from leg_detector.shared.frames import Pose2D
from leg_detector.shared.noise_model import NoiseModel
from lidar_driver.geometry import ray_circle_distances
from multi_calib.calibration import SolveSettings, calibrate
from multi_calib.initialisation import fit_rigid_2d
from multi_calib.joint_gls import NO_RANGE_MODEL, StackedPoints, gls_step, linearise, ray_mean_offsets, ray_normals
from multi_calib.testing.accuracy import geometry_errors, pose_errors
from multi_calib.testing.joint_gls_dense import dense_step
from multi_calib.testing.sim_capture import HARSH_NOISE, PAPER_NOISE, capture_preset

PAPER_MODEL = SolveSettings(range_model=NO_RANGE_MODEL)
"""The paper's state (poses and centres only): these tests check the GLS against that model's bound."""

TAPE_ERROR = 0.001               # true radius - given radius: the paper's r_e (eq. 17)


def _state(poses, solved):
    return np.array([poses[s].yaw for s in solved]), np.array([poses[s].translation for s in solved])


def test_rigid_fit_recovers_exact_transform():
    truth = Pose2D(1.2, -0.7, 2.9)
    child = np.random.default_rng(0).uniform(-3, 3, size=(4, 2))
    got = fit_rigid_2d(child, truth.apply(child))
    assert np.allclose(got.as_list(), truth.as_list(), atol=1e-12)


@pytest.mark.parametrize("layout", ["triangle", "line"])
def test_sparse_step_equals_dense_transcription(layout):
    cap = capture_preset(layout, HARSH_NOISE, seed=3)
    init, _ = calibrate(cap.positions, cap.sensors, "lidar1", cap.radius)
    obs = [o for p in cap.positions for o in p.observations]
    pts = StackedPoints.build(obs, init.positions, cap.sensors, "lidar1")
    thetas, trans = _state(init.poses, cap.sensors[1:])
    m, ns = len(init.positions), len(cap.sensors) - 1
    step = gls_step(linearise(pts, init.centres, thetas, trans, cap.radius), pts, m, ns, 0.01)
    x_dense, cov_dense = dense_step(pts, init.centres, thetas, trans, cap.radius, 0.01)
    assert np.allclose(np.concatenate([step.x_c.ravel(), step.x_s]), x_dense, rtol=1e-7, atol=1e-12)
    assert np.allclose(step.covariance, cov_dense[2 * m:, 2 * m:], rtol=1e-7, atol=1e-16)


@pytest.mark.parametrize("layout", ["triangle", "line"])
def test_errors_within_cramer_rao_bound(layout):
    """The bound is the dense (H^T Q^-1 H)^-1 at the TRUE state and radius (an
    independent code path fixed by the noise model and the points); 4.5 sigma
    per component keeps the false-alarm rate < 1e-4 over the six components."""
    cap = capture_preset(layout, PAPER_NOISE, seed=11, tape_error=TAPE_ERROR)
    init, res = calibrate(cap.positions, cap.sensors, "lidar1", cap.radius, PAPER_MODEL)
    ref = cap.scenario.sensor("lidar1")
    true_centres = Pose2D(ref.x, ref.y, ref.yaw).inverse().apply(
        np.array(cap.scenario.cylinder.positions))[init.positions]
    obs = [o for p in cap.positions for o in p.observations]
    pts = StackedPoints.build(obs, init.positions, cap.sensors, "lidar1")
    thetas, trans = _state(cap.truth, cap.sensors[1:])
    _, cov = dense_step(pts, true_centres, thetas, trans, cap.radius + TAPE_ERROR, 0.01)
    m = len(init.positions)
    sigma = np.sqrt(np.diag(cov[2 * m:, 2 * m:])).reshape(-1, 3)
    for j, s in enumerate(cap.sensors[1:]):
        err = pose_errors(res.poses, cap.truth)[s]          # (x, y, yaw)
        assert np.all(np.abs(err) < 4.5 * sigma[j][[1, 2, 0]]), (s, err, sigma[j])
    assert res.iterations < 10
    # r_e recovered: its sd here is 0.06 mm (triangle) / 0.15 mm (line) over repetitions; 4.5 sd
    assert abs(res.radius_error - TAPE_ERROR) < 4.5 * (6e-5 if layout == "triangle" else 1.5e-4)


def test_paper_goal_triangle():
    """GLS RMS over 8 recordings with the paper's noise model: <= 0.5 mm on d12,
    d13 and <= 0.01 deg on alpha (the issue's goal; measured ~0.3 mm, 0.004 deg)."""
    errs = []
    for seed in range(8):
        cap = capture_preset("triangle", PAPER_NOISE, seed=300 + seed)
        _, res = calibrate(cap.positions, cap.sensors, "lidar1", cap.radius, PAPER_MODEL)
        errs.append(list(geometry_errors(res.poses, cap.truth, "lidar1").values()))
    rms = np.sqrt((np.array(errs) ** 2).mean(axis=0))
    assert rms[0] <= 5e-4 and rms[1] <= 5e-4 and np.rad2deg(rms[2]) <= 0.01, rms


def test_ray_normal_ignores_the_points_own_range_noise():
    """The normal where the ray meets the circle is the same for every range
    along that ray (analytic: on the circle it is (p - c) / r)."""
    centre, r = np.array([3.0, 0.4]), 0.1
    bearing = np.arctan2(0.4, 3.0) + 0.02
    ray = np.array([np.cos(bearing), np.sin(bearing)])
    t_hit = ray_circle_distances(np.zeros((1, 2)), ray[None], centre[None], np.array([r]))[0, 0]
    ranges = t_hit + np.array([-0.01, 0.0, 0.004, 0.02])
    rays = ranges[:, None] * ray
    normals = ray_normals(rays, rays - centre, r)
    assert np.allclose(normals, (t_hit * ray - centre) / r, atol=1e-12)


@pytest.mark.parametrize("psi_deg", [0.0, 30.0])
@pytest.mark.parametrize("noise", [NoiseModel(1e-9, 0.1), HARSH_NOISE])
def test_ray_mean_offset_matches_the_simulators_measurement(psi_deg, noise):
    """E[||p - c||] - r of points made as the simulator makes them (beam at
    bearing + dphi, range + dd, reported along the bearing), Monte Carlo over
    N = 1e5 draws: within 4 standard errors (sd / sqrt(N)) plus 5 % for the
    third-order terms (measured 2 % at 30 deg).  Eq. 4's tangential offset has
    the wrong sign here (+1.3e-4 m against -1.3e-4 m head on)."""
    rng = np.random.default_rng(int(psi_deg) + 1)
    centre, r, n = np.array([3.0, 0.0]), 0.1, 100_000
    phi = np.arcsin(r * np.sin(np.deg2rad(psi_deg)) / 3.0)
    dphi = noise.angle_std * rng.standard_normal(n)
    beams = np.column_stack((np.cos(phi + dphi), np.sin(phi + dphi)))
    t = ray_circle_distances(np.zeros((n, 2)), beams, centre[None], np.array([r]))[:, 0]
    t = t + noise.range_std(t) * rng.standard_normal(n)
    nominal = np.array([np.cos(phi), np.sin(phi)])
    excess = np.hypot(*(t[:, None] * nominal - centre).T) - r
    t0 = ray_circle_distances(np.zeros((1, 2)), nominal[None], centre[None], np.array([r]))[0, 0]
    cov = noise.point_covariances(np.array([t0]), np.array([phi]))
    pred = ray_mean_offsets(t0 * nominal[None], cov, np.array([np.cos(np.deg2rad(psi_deg))]), r)[0]
    assert abs(excess.mean() - pred) < 4 * excess.std() / np.sqrt(n) + 0.05 * abs(pred), (excess.mean(), pred)
