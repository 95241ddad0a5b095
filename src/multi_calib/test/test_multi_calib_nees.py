"""The reported covariance agrees with the spread of the estimate over repeated
noisy recordings.

Two experiments, both against the simulator's truth:

* solver alone: the exact (noise-free) capture of each layout, redrawn N times
  with fresh noise by the simulator's own measurement model
  (``sim_capture.redraw_noise``), known radius; this is the controlled test
  that isolated the O(sigma^2) bias of normals taken from the noisy points
  (triangle NEES 8.8, lidar2 yaw/x biased by -0.8/+0.7 sd; see docs/multi_calib.md);
* full path (scans -> detection -> capture -> solve), default settings,
  both layouts pooled.

The long version is `python bench/bench_calibration.py --seeds 0 --nees 20`.
"""
from __future__ import annotations

import numpy as np
import pytest

from multi_calib.calibration import SolveSettings, calibrate
from multi_calib.joint_gls import NO_RANGE_MODEL
from multi_calib.testing.accuracy import pose_errors
from multi_calib.testing.sim_capture import PAPER_NOISE, capture_preset, exact_capture, redraw_noise

pytestmark = pytest.mark.slow

DOF = 6
"""(theta, Tx, Ty) of the two solved sensors."""
REDRAWS = 120
"""Solver-alone repetitions per layout (0.03 s each)."""
K = 6
"""Full-path recordings per layout."""
KNOWN_RADIUS_VAR = 1e-10
SOLVER_MODEL = NO_RANGE_MODEL
"""The redraws have no range bias or scale error, so the solver is given the paper's pose-only
state.  The default range model's covariance carries the priors of what the positions do not
determine (the scale common to all sensors, sigma_kappa^2 / N t t^T; the line's biases), which
these data never realise (b = kappa = 0): its spread is below its covariance by design."""


def _error(res, truth) -> np.ndarray:
    """Estimate - truth in the covariance's order (theta, Tx, Ty) per solved sensor."""
    return np.concatenate([pose_errors(res.poses, truth)[s][[2, 0, 1]] for s in res.solved_sensors])


@pytest.mark.parametrize("layout", ["triangle", "line"])
def test_solver_covariance_matches_spread(layout):
    """Over n redraws: the mean NEES is 6 with standard error sqrt(2 * 6 / n)
    (chi-square, 6 dof); per component, e_j / sd_j has mean 0 with standard
    error 1 / sqrt(n) and e_j^2 / P_jj mean 1 with standard error sqrt(2 / n).
    Bounds at 3.5 standard errors for the NEES and 4 per component (12
    component checks; false alarm < 1e-3 in all).  Eq. 19's normals from the
    noisy points fail the triangle: NEES 8.8 and lidar2 yaw bias -0.8 sd."""
    cap = exact_capture(layout, PAPER_NOISE)
    rng = np.random.default_rng(7)
    errors, covs = [], []
    for _ in range(REDRAWS):
        _, res = calibrate(redraw_noise(cap, PAPER_NOISE, rng), cap.sensors, "lidar1", cap.radius,
                           SolveSettings(radius_var=KNOWN_RADIUS_VAR, range_model=SOLVER_MODEL))
        errors.append(_error(res, cap.truth))
        covs.append(res.covariance)
    e, p = np.array(errors), np.array(covs)
    n = len(e)
    nees = np.einsum("ki,kij,kj->k", e, np.linalg.inv(p), e)
    sd = np.sqrt(np.einsum("kii->ki", p))
    bias, spread = (e / sd).mean(axis=0), ((e / sd) ** 2).mean(axis=0)
    assert abs(nees.mean() - DOF) < 3.5 * np.sqrt(2 * DOF / n), (nees.mean(), bias, spread)
    assert np.all(np.abs(bias) < 4.0 / np.sqrt(n)), bias
    assert np.all(np.abs(spread - 1.0) < 4.0 * np.sqrt(2.0 / n)), spread


def nees(layout: str, seed: int) -> float:
    cap = capture_preset(layout, PAPER_NOISE, seed=seed)
    _, res = calibrate(cap.positions, cap.sensors, "lidar1", cap.radius)
    e = _error(res, cap.truth)
    return float(e @ np.linalg.solve(res.covariance, e))


def test_full_path_nees_matches_chi_square():
    """NEES e^T P^-1 e is chi-square with 6 dof: over n = 2K recordings its mean
    is 6 with standard error sqrt(2 * 6 / n) = 1.0; accept 3.5 standard errors
    (two-sided, false alarm < 5e-4).  Without the bias correction the line
    layout alone gives 13-17, outside."""
    values = [nees(layout, 100 + seed) for layout in ("triangle", "line") for seed in range(K)]
    n = len(values)
    assert abs(np.mean(values) - DOF) < 3.5 * np.sqrt(2 * DOF / n), (np.mean(values[:K]), np.mean(values[K:]))
