"""The reported covariance agrees with the spread of the estimate over repeated
simulator recordings (full path), both layouts pooled.  The long version (20
recordings per layout and noise model) is `python bench/bench_calibration.py --nees 20`."""
from __future__ import annotations

import numpy as np

from multi_calib.accuracy import pose_errors
from multi_calib.calibration import calibrate
from multi_calib.sim_capture import PAPER_NOISE, capture_preset

K = 6
"""Recordings per layout."""
DOF = 6
"""(theta, Tx, Ty) of the two solved sensors."""


def nees(layout: str, seed: int) -> float:
    cap = capture_preset(layout, PAPER_NOISE, seed=seed)
    _, res = calibrate(cap.positions, cap.sensors, "lidar1", cap.radius)
    e = np.concatenate([pose_errors(res.poses, cap.truth)[s][[2, 0, 1]] for s in res.solved_sensors])
    return float(e @ np.linalg.solve(res.covariance, e))


def test_nees_matches_chi_square():
    """NEES e^T P^-1 e is chi-square with 6 dof: over n = 2K recordings its mean
    is 6 with standard error sqrt(2 * 6 / n) = 1.0; accept 3.5 standard errors
    (two-sided, false alarm < 5e-4).  Without the bias correction the line
    layout alone gives 13-17, outside."""
    values = [nees(layout, 100 + seed) for layout in ("triangle", "line") for seed in range(K)]
    n = len(values)
    assert abs(np.mean(values) - DOF) < 3.5 * np.sqrt(2 * DOF / n), (np.mean(values[:K]), np.mean(values[K:]))
