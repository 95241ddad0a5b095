"""Joint GLS (eq. 14-23) against analytic truth: exact ray/circle points from
known poses plus the paper's noise model."""
from __future__ import annotations

import numpy as np
import pytest

from leg_detector.frames import Pose2D
from leg_detector.noise_model import NoiseModel
from multi_calib.accuracy import geometry_errors, pose_errors
from multi_calib.cylinder_synth import line_layout, synthetic_observations, triangle_layout
from multi_calib.initialisation import fit_rigid_2d, initialise
from multi_calib.joint_gls import StackedPoints, gls_step, linearise, solve_extrinsics
from multi_calib.joint_gls_dense import dense_step

RADIUS = 0.05
PAPER = NoiseModel(0.001, 0.001)
HARSH = NoiseModel(0.002, 0.1)
STEP = np.deg2rad(0.45)          # RPLIDAR A2 at 10 Hz
TAPE_ERROR = 0.001               # true radius - given radius: the paper's r_e (eq. 17)
REF = "lidar1"


def _solve(layout, noise, seed, true_radius=RADIUS + TAPE_ERROR):
    poses, centres, visible = layout()
    obs = synthetic_observations(poses, centres, true_radius, noise, np.random.default_rng(seed),
                                 visible=visible, angle_step=STEP)
    init = initialise(obs, list(poses), REF, RADIUS)
    return poses, obs, init, solve_extrinsics(obs, init, list(poses), REF, RADIUS)


def _state(poses, sensors):
    solved = [s for s in sensors if s != REF]
    return (np.array([poses[s].yaw for s in solved]),
            np.array([poses[s].translation for s in solved]))


def test_rigid_fit_recovers_exact_transform():
    truth = Pose2D(1.2, -0.7, 2.9)
    child = np.random.default_rng(0).uniform(-3, 3, size=(4, 2))
    got = fit_rigid_2d(child, truth.apply(child))
    assert np.allclose(got.as_list(), truth.as_list(), atol=1e-12)


@pytest.mark.parametrize("layout", [triangle_layout, line_layout])
def test_sparse_step_equals_dense_transcription(layout):
    poses, obs, init, _ = _solve(layout, HARSH, seed=3)
    sensors = list(poses)
    pts = StackedPoints.build(obs, init.positions, sensors, REF)
    thetas, trans = _state(init.poses, sensors)
    m, ns = len(init.positions), len(sensors) - 1
    step = gls_step(linearise(pts, init.centres, thetas, trans, RADIUS), pts, m, ns, 0.01)
    x_dense, cov_dense = dense_step(pts, init.centres, thetas, trans, RADIUS, 0.01)
    x_sparse = np.concatenate([step.x_c.ravel(), step.x_s])
    assert np.allclose(x_sparse, x_dense, rtol=1e-7, atol=1e-12)
    assert np.allclose(step.covariance, cov_dense[2 * m:, 2 * m:], rtol=1e-7, atol=1e-16)


@pytest.mark.parametrize("layout", [triangle_layout, line_layout])
def test_errors_within_cramer_rao_bound(layout):
    """The covariance bound is the dense (H^T Q^-1 H)^-1 evaluated at the TRUE
    state (an independent code path, fixed by the noise model and the number of
    points); 4.5 sigma per component keeps the false-alarm rate < 1e-4 over the
    six components."""
    poses, obs, init, res = _solve(layout, PAPER, seed=11)
    sensors = list(poses)
    true_centres = layout()[1][init.positions]
    pts = StackedPoints.build(obs, init.positions, sensors, REF)
    thetas, trans = _state(poses, sensors)
    _, cov = dense_step(pts, true_centres, thetas, trans, RADIUS + TAPE_ERROR, 0.01)
    m = len(init.positions)
    sigma = np.sqrt(np.diag(cov[2 * m:, 2 * m:])).reshape(-1, 3)
    for j, s in enumerate(sensors[1:]):
        err = pose_errors(res.poses, poses)[s]          # (x, y, yaw)
        bound = 4.5 * sigma[j][[1, 2, 0]]
        assert np.all(np.abs(err) < bound), (s, err, bound)
    assert res.iterations < 10
    assert abs(res.radius_error - TAPE_ERROR) < 3e-4   # r_e recovered (sigma ~ 5e-5 m here)


def test_reported_covariance_matches_spread_over_repetitions():
    """NEES: e^T P^-1 e over K noisy recordings of the same layout has mean 6
    (chi-square, 6 dof) with standard error sqrt(2*6/K); accept 4 standard errors."""
    k = 60
    nees = []
    for seed in range(k):
        poses, _, _, res = _solve(triangle_layout, HARSH, seed=100 + seed)
        e = np.concatenate([pose_errors(res.poses, poses)[s][[2, 0, 1]] for s in res.solved_sensors])
        nees.append(e @ np.linalg.solve(res.covariance, e))
    dof = 6
    assert abs(np.mean(nees) - dof) < 4 * np.sqrt(2 * dof / k), np.mean(nees)


def _paired_not_worse(gls: np.ndarray, conv: np.ndarray, factor: float = 1.0) -> None:
    """mean(gls^2) * factor <= mean(conv^2), up to 3 standard errors of the paired difference."""
    d = factor * gls ** 2 - conv ** 2
    assert d.mean() <= 3 * d.std(ddof=1) / np.sqrt(len(d)), (np.sqrt((gls ** 2).mean()),
                                                              np.sqrt((conv ** 2).mean()))


@pytest.mark.parametrize("noise", [PAPER, HARSH], ids=["paper", "harsh"])
@pytest.mark.parametrize("layout,factor", [(triangle_layout, 1.0), (line_layout, 4.0)], ids=["triangle", "line"])
def test_gls_never_worse_than_conventional(layout, factor, noise):
    """Over 12 seeds: each of d12, d13, alpha and every sensor's position error
    and yaw error; in the line layout the GLS RMS is at least 2x smaller
    (factor 4 on squared errors)."""
    g_gls, g_conv, p_gls, p_conv = [], [], [], []
    for seed in range(12):
        poses, _, init, res = _solve(layout, noise, seed=200 + seed)
        g_gls.append(list(geometry_errors(res.poses, poses, REF).values()))
        g_conv.append(list(geometry_errors(init.poses, poses, REF).values()))
        p_gls.append(np.concatenate([pose_errors(res.poses, poses)[s] for s in res.solved_sensors]))
        p_conv.append(np.concatenate([pose_errors(init.poses, poses)[s] for s in res.solved_sensors]))
    g_gls, g_conv = np.array(g_gls), np.array(g_conv)
    for j in range(2):                       # the two distances d12, d13
        _paired_not_worse(g_gls[:, j], g_conv[:, j], factor)
    _paired_not_worse(g_gls[:, 2], g_conv[:, 2])
    p_gls, p_conv = np.array(p_gls).reshape(12, -1, 3), np.array(p_conv).reshape(12, -1, 3)
    for j in range(p_gls.shape[1]):
        _paired_not_worse(np.hypot(p_gls[:, j, 0], p_gls[:, j, 1]), np.hypot(p_conv[:, j, 0], p_conv[:, j, 1]))
        _paired_not_worse(p_gls[:, j, 2], p_conv[:, j, 2])


def test_paper_goal_triangle():
    """GLS RMS over 12 seeds with the paper's noise model: <= 0.5 mm on d12, d13
    and <= 0.01 deg on alpha (the issue's goal)."""
    errs = np.array([list(geometry_errors(_solve(triangle_layout, PAPER, 300 + s)[3].poses,
                                          triangle_layout()[0], REF).values()) for s in range(12)])
    rms = np.sqrt((errs ** 2).mean(axis=0))
    assert rms[0] <= 5e-4 and rms[1] <= 5e-4 and np.rad2deg(rms[2]) <= 0.01, rms
