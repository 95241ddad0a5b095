"""Combination into the reference frame (eq. 24, 25 corrected to R P R^T) and
side association against simulated label confusion."""
import numpy as np
import pytest

from gait_fusion.association import AssociationConfig, associate
from gait_fusion.combination import LEFT, RIGHT, combine
from gait_fusion.synthetic import AnalyticWalk, fused_observations, triangle_sensors
from leg_detector.frames import Pose2D
from leg_detector.observation import LegObservation


def test_combination_covariance_monte_carlo():
    """Transform noisy sensor-frame samples through the combination path and
    compare the sample covariance with the combined covariance."""
    rng = np.random.default_rng(4)
    pose = Pose2D(2.0, -1.0, np.deg2rad(115.0))
    p_s = np.array([[9e-5, -3e-5], [-3e-5, 2.5e-5]])
    centre = np.array([1.5, 0.7])
    n = 20_000
    samples = rng.multivariate_normal(centre, p_s, n)
    obs = [LegObservation("b", "left", 1.0, 0.01 * i, s, p_s, 8, "gls") for i, s in enumerate(samples)]
    fused = combine(obs, {"b": pose})
    sample_cov = np.cov(fused.centre.T)
    cov = fused.covariance[0]
    # std of a sample covariance entry: sqrt((s_ii s_jj + s_ij^2) / n)
    tol = 5 * np.sqrt((np.outer(np.diag(cov), np.diag(cov)) + cov**2) / n)
    assert np.all(np.abs(sample_cov - cov) < tol)
    r = pose.matrix
    paper_eq25 = r.T @ p_s @ r
    assert np.any(np.abs(sample_cov - paper_eq25) > 10 * tol)
    assert np.mean(fused.centre, axis=0) == pytest.approx(pose.apply(centre), abs=5 * np.sqrt(np.max(cov) / n))


def test_combination_sorts_by_time_and_requires_extrinsics():
    p = np.eye(2) * 1e-4
    obs = [LegObservation("a", "left", 1.0, 0.2, np.array([1.0, 0.0]), p, 5, "gls"),
           LegObservation("b", "right", 1.0, 0.1, np.array([1.0, 0.0]), p, 5, "gls")]
    fused = combine(obs, {"a": Pose2D(), "b": Pose2D(0.0, 0.0, np.pi / 2)})
    assert fused.t.tolist() == [0.1, 0.2]
    assert fused.centre[0] == pytest.approx([0.0, 1.0])
    assert fused.side.tolist() == [RIGHT, LEFT]
    with pytest.raises(ValueError, match=r"no extrinsics for sensor\(s\) \['b'\]"):
        combine(obs, {"a": Pose2D()})


def _truth_sides(fused, walk):
    """True side of each observation: the nearer true leg at its time."""
    d_l = np.linalg.norm(fused.centre - walk.position(LEFT, fused.t), axis=1)
    d_r = np.linalg.norm(fused.centre - walk.position(RIGHT, fused.t), axis=1)
    return np.where(d_l < d_r, LEFT, RIGHT)


def test_association_repairs_one_sensors_swapped_labels():
    walk = AnalyticWalk(duration=6.0)
    fused = fused_observations(walk, triangle_sensors(), np.random.default_rng(8))
    truth = _truth_sides(fused, walk)
    assert np.all(truth == fused.side)  # the synthetic labels are right to start with
    swapped = fused.side.copy()
    burst = (fused.sensor == 1) & (fused.t > 2.0) & (fused.t < 3.5)  # lidar2 confuses the legs for 1.5 s
    swapped[burst] = 1 - swapped[burst]
    repaired, report = associate(fused.with_sides(swapped))
    kept = np.isin(fused.t, repaired.t)
    # noise (<= 25 mm) is far below the 0.12 m leg separation: every swapped
    # label must be repaired and at most a handful of observations dropped
    assert report.relabelled >= 0.95 * burst.sum()
    assert report.dropped <= 0.02 * len(fused)
    assert np.all(repaired.side == truth[kept])


def test_association_drops_an_outlier_that_fits_no_leg():
    walk = AnalyticWalk(duration=3.0)
    fused = fused_observations(walk, triangle_sensors(), np.random.default_rng(9))
    centre = fused.centre.copy()
    i = len(fused) // 2
    centre[i] += [0.0, 1.5]  # a chair leg 1.5 m to the side
    bad = type(fused)(fused.t, centre, fused.covariance, fused.side, fused.sensor, fused.sensors)
    _, report = associate(bad)
    assert i in report.dropped_index


def test_association_config_rejects_bad_values():
    with pytest.raises(ValueError, match="gate"):
        AssociationConfig(gate=-1.0)
