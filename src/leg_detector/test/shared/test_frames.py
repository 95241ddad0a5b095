"""Rigid transforms: point mapping, inverse, and the covariance map R P R^T
(paper eq. 25 writes R^T P R) checked by Monte Carlo."""
import numpy as np
import pytest

from leg_detector.shared.frames import Pose2D, rotation, wrap_angle


def test_apply_and_inverse_round_trip():
    pose = Pose2D(1.5, -2.0, 2.3)
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [0.3, -4.0]])
    ref = pose.apply(pts)
    assert ref[0] == pytest.approx([1.5, -2.0])
    assert ref[1] == pytest.approx([1.5 + np.cos(2.3), -2.0 + np.sin(2.3)])
    assert pose.inverse().apply(ref) == pytest.approx(pts)
    assert pose.compose(pose.inverse()).as_list() == pytest.approx([0, 0, 0], abs=1e-12)


def test_covariance_maps_as_r_p_rt_not_rt_p_r():
    rng = np.random.default_rng(7)
    pose = Pose2D(0.4, 0.1, np.deg2rad(70.0))
    p_sensor = np.array([[4e-4, 1.5e-4], [1.5e-4, 1e-4]])
    n = 200_000
    samples = rng.multivariate_normal([2.0, 1.0], p_sensor, size=n)
    sample_cov = np.cov(pose.apply(samples).T)
    right = pose.apply_covariance(p_sensor)
    r = rotation(pose.yaw)
    paper = r.T @ p_sensor @ r
    # Each entry of a sample covariance has std ~ sqrt((s_ii s_jj + s_ij^2) / n).
    tol = 5 * np.sqrt((np.outer(np.diag(right), np.diag(right)) + right**2) / n)
    assert np.all(np.abs(sample_cov - right) < tol)
    assert np.any(np.abs(sample_cov - paper) > 10 * tol)


def test_wrap_angle():
    assert wrap_angle(3 * np.pi) == pytest.approx(-np.pi)
    assert wrap_angle(np.array([0.1, 2 * np.pi + 0.1])) == pytest.approx([0.1, 0.1])
    with pytest.raises(ValueError, match="three finite"):
        Pose2D.from_sequence([1.0, 2.0])
