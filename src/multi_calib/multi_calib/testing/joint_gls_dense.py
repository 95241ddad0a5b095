"""A literal dense transcription of one step of eq. 20-22, for verification and
the benchmark only: H_c (N_a x (2m + 3(N-1))) and Q_c = B_c E{w w^T} B_c^T
(N_a x N_a) formed explicitly and inverted.  O(N_a^3); never use it to calibrate.
"""
from __future__ import annotations

import numpy as np

from multi_calib.joint_gls import StackedPoints, linearise


def dense_step(pts: StackedPoints, centres: np.ndarray, thetas: np.ndarray, translations: np.ndarray,
               radius: float, radius_var: float) -> tuple[np.ndarray, np.ndarray]:
    """x_e = (H^T Q^-1 H)^-1 H^T Q^-1 z and P = (H^T Q^-1 H)^-1, state order
    (c_1, ..., c_m, theta_2, T_2, ..., theta_N, T_N)."""
    m, ns = centres.shape[0], thetas.shape[0]
    lin = linearise(pts, centres, thetas, translations, radius)
    n = lin.z.size
    h = np.zeros((n, 2 * m + 3 * ns))
    rows = np.arange(n)
    for j in range(2):
        h[rows, 2 * pts.position_row + j] = lin.a[:, j]
    on = pts.sensor_col >= 0
    for j in range(3):
        h[rows[on], 2 * m + 3 * pts.sensor_col[on] + j] = lin.b[on, j]
    q = np.full((n, n), radius_var)                   # the -1 column of B_c times R_r
    q[rows, rows] += 1.0 / lin.w                      # o_i C_i o_i^T on the diagonal
    q_inv = np.linalg.inv(q)
    info = h.T @ q_inv @ h
    cov = np.linalg.inv(info)
    return cov @ (h.T @ (q_inv @ lin.z)), cov
