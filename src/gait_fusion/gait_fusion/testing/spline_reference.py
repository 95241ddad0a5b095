"""A literal, dense transcription of the paper's spline (eq. 27-39 and the
appendix): one knot per observation, normalised-time states, M1 and M2 built
block by block, ``M1 X = -M2`` solved densely.  It is the test oracle and the
benchmark baseline for :mod:`gait_fusion.core.spline`; never used in the
pipeline (O(N^3), and ill-conditioned for close observation times).

Two typos of the printed text are corrected: Q is 8x8 blocks (printed with a
ninth column), and ``M2[k] = -2 c_{k-1}^T P_{k-1}^-1 E`` (printed with c_k).
"""
from __future__ import annotations

import numpy as np

from gait_fusion.core.spline import A_MAT, D1, PAPER_ALPHAS, Q_MAT, STATE, SplineTrajectory


def paper_matrices() -> dict[str, np.ndarray]:
    """The 2-D matrices of eq. 28, 29, 32 and 36 (each scalar one kron I_2)."""
    i2 = np.eye(2)
    a = np.kron(A_MAT, i2)
    d1 = np.kron(D1, i2)
    q = np.kron(Q_MAT, i2)
    b = d1.T @ q @ d1
    c = (d1 @ d1).T @ q @ (d1 @ d1)
    d = np.linalg.matrix_power(d1, 3).T @ q @ np.linalg.matrix_power(d1, 3)
    a_inv = np.linalg.inv(a)
    return {"A": a, "U": a_inv.T @ b @ a_inv, "V": a_inv.T @ c @ a_inv, "W": a_inv.T @ d @ a_inv,
            "E": np.hstack([i2, np.zeros((2, 6))])}


def paper_dense_solve(t: np.ndarray, centres: np.ndarray, covs: np.ndarray,
                      alphas: tuple[float, float, float] = PAPER_ALPHAS) -> SplineTrajectory:
    """Solve eq. 39 densely with knots at the (sorted, distinct) observation
    times.  The paper's states are normalised-time derivatives, so they are
    mapped to physical ones with the local spacing; that is the paper's
    meaning only for uniform spacing (see spline_smoother)."""
    order = np.argsort(t)
    t, centres, covs = np.asarray(t)[order], np.asarray(centres)[order], np.asarray(covs)[order]
    m = paper_matrices()
    u, v, w, e = m["U"], m["V"], m["W"], m["E"]
    a1, a2, a3 = alphas
    n = len(t) - 1
    h = np.diff(t)
    size = 8 * (n + 1)
    m1 = np.zeros((size, size))
    m2 = np.zeros(size)
    info = np.linalg.inv(covs)

    def blk(i: int, j: int) -> tuple[slice, slice]:
        return slice(8 * i, 8 * i + 8), slice(8 * j, 8 * j + 8)

    for k in range(n + 1):  # 0-based knot k is the paper's block k+1
        m1[blk(k, k)] += 2 * e.T @ info[k] @ e
        m2[8 * k:8 * k + 8] = -2 * centres[k] @ info[k] @ e
    for k in range(n):  # piece k+1 joins knots k and k+1
        pen = a1 / h[k] * u + a2 / h[k] ** 3 * v + a3 / h[k] ** 5 * w
        m1[blk(k, k)] += 2 * pen[:8, :8]
        m1[blk(k + 1, k + 1)] += 2 * pen[8:, 8:]
        m1[blk(k, k + 1)] += 2 * pen[:8, 8:]
        m1[blk(k + 1, k)] += 2 * pen[8:, :8]
    x = np.linalg.solve(m1, -m2).reshape(n + 1, STATE, 2)
    spacing = np.concatenate([h[:1], h])  # any neighbouring h: equal for uniform knots
    physical = x / spacing[:, None, None] ** np.arange(STATE)[None, :, None]
    return SplineTrajectory(t, physical)
