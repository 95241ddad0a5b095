"""The reported covariance agrees with the spread of the estimate over repeated
simulator recordings (full path), in both layouts."""
from __future__ import annotations

import numpy as np
import pytest

from multi_calib.accuracy import pose_errors
from multi_calib.calibration import calibrate
from multi_calib.sim_capture import PAPER_NOISE, capture_preset

K = 20


@pytest.mark.parametrize("layout", ["triangle", "line"])
def test_nees_matches_chi_square(layout):
    """NEES e^T P^-1 e of (theta, Tx, Ty) of the two solved sensors is chi-square
    with 6 dof: over K recordings its mean is 6 with standard error
    sqrt(2 * 6 / K) = 0.77; accept 3.5 standard errors (two-sided, false alarm
    < 5e-4).  Before the bias correction the line layout gave 13."""
    nees = []
    for seed in range(K):
        cap = capture_preset(layout, PAPER_NOISE, seed=100 + seed)
        _, res = calibrate(cap.positions, cap.sensors, "lidar1", cap.radius)
        e = np.concatenate([pose_errors(res.poses, cap.truth)[s][[2, 0, 1]] for s in res.solved_sensors])
        nees.append(e @ np.linalg.solve(res.covariance, e))
    dof = 6
    assert abs(np.mean(nees) - dof) < 3.5 * np.sqrt(2 * dof / K), np.mean(nees)
