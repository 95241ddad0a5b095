"""Centre of a circle of known radius from one sensor's points on its near arc.

One estimator serves the legs (radius = taped shin radius) and the calibration
cylinder (radius = cylinder radius):

* :func:`fit_circle_gls` -- the paper's iterative generalised least squares
  (Duong & Suh 2021, eq. 5-11), weighting each point by the noise model and
  accounting for the error of the given radius.  Its measurement covariance
  ``Q = diag(q_i) + R_r 1 1^T`` (eq. 8) is diagonal plus rank one, so ``Q^-1``
  is applied by Sherman-Morrison in O(n) and never formed.
* :func:`fit_circle_ls` -- the conventional least-squares circle fit with known
  radius (eq. 12), the paper's baseline and calibration initialiser.
* :func:`fit_centroid` -- the plain centroid that open-source leg trackers use.

Points are (n, 2) in the sensor frame, the sensor at ``origin``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DEFAULT_GAMMA = 1e-4
"""Stop threshold on the centre update ||c_e|| (Table 3), metres."""
DEFAULT_MAX_ITERATIONS = 30
Q_FLOOR = 1e-14
"""Lower bound on a point's radial variance (m^2), so a zero bearing noise with
a tangent ray cannot make ``Q`` singular."""


@dataclass(frozen=True)
class CircleFit:
    centre: np.ndarray
    """(2,) estimated centre."""
    covariance: np.ndarray
    """(2, 2) error covariance of the centre, P = (H^T Q^-1 H)^-1 for GLS."""
    iterations: int
    converged: bool
    residual_rms: float
    """RMS of r - ||s_i - c|| over the points (m)."""
    chi2: float
    """z^T Q^-1 z at the solution; ~ chi-square with n - 2 dof if the model holds."""
    n_points: int


def initial_centre(points: np.ndarray, radius: float,
                   origin: np.ndarray | None = None) -> np.ndarray:
    """Eq. 11: the centroid pushed one radius further from the sensor."""
    o = np.zeros(2) if origin is None else np.asarray(origin, dtype=np.float64)
    mean = points.mean(axis=0)
    away = mean - o
    norm = np.hypot(away[0], away[1])
    if norm == 0.0:
        return mean
    return mean + away / norm * radius


def _usable(points: np.ndarray, radius: float) -> bool:
    return (points.ndim == 2 and points.shape[0] >= 2 and points.shape[1] == 2
            and bool(np.all(np.isfinite(points))) and np.isfinite(radius) and radius > 0.0)


def radial_variances(normals: np.ndarray, point_covs: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """Variance of each point's distance from the circle centre (the q_i of eq. 8).

    First order n_i^T C_i n_i along the unit normal n_i; plus the second
    order: noise across n_i moves the point along the circle and changes its
    distance by e^2 / (2 d), variance (e_var)^2 / (2 d^2); that term dominates
    for grazing rays, where the first order vanishes.  Shared by every GLS on
    circle points (legs, calibration cylinder)."""
    q = np.einsum("ni,nij,nj->n", normals, point_covs, normals)
    across = np.maximum(np.trace(point_covs, axis1=1, axis2=2) - q, 0.0)
    return q + 0.5 * (across / dist) ** 2


def _gls_normal_equations(points: np.ndarray, point_covs: np.ndarray, centre: np.ndarray,
                          radius: float, radius_var: float
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float] | None:
    """H^T Q^-1 H, H^T Q^-1 z, z and z^T Q^-1 z at ``centre`` (eq. 6-9), in O(n).

    Row i of H is h_i = -(s_i - c)^T / ||s_i - c||; its noise is h_i v_i - r_e,
    so Q = diag(h_i C_i h_i^T) + R_r 1 1^T and, with D = diag(q),
    Q^-1 = D^-1 - beta D^-1 1 1^T D^-1,  beta = R_r / (1 + R_r 1^T D^-1 1).
    """
    diff = points - centre
    dist = np.hypot(diff[:, 0], diff[:, 1])
    if np.any(dist == 0.0):
        return None
    h = -diff / dist[:, None]
    z = radius - dist
    w = 1.0 / np.maximum(radial_variances(h, point_covs, dist), Q_FLOOR)
    beta = radius_var / (1.0 + radius_var * w.sum())
    g = h.T @ w                       # H^T D^-1 1
    wz = w * z
    hz = h.T @ wz                     # H^T D^-1 z
    sz = wz.sum()                     # 1^T D^-1 z
    info = (h.T * w) @ h - beta * np.outer(g, g)
    rhs = hz - beta * g * sz
    chi2 = float(z @ wz - beta * sz * sz)
    return info, rhs, z, chi2


def fit_circle_gls(points: np.ndarray, point_covs: np.ndarray, radius: float, radius_var: float,
                   origin: np.ndarray | None = None, gamma: float = DEFAULT_GAMMA,
                   max_iterations: int = DEFAULT_MAX_ITERATIONS,
                   initial: np.ndarray | None = None) -> CircleFit | None:
    """Iterative GLS centre of a circle of known radius (eq. 5-11).

    ``radius_var`` is the variance of the given radius' error, R_{r,e} (m^2).
    Iterates c_k = c_{k-1} + c_e with c_e = P H^T Q^-1 z (eq. 9-10) until
    ||c_e|| < gamma or ``max_iterations``.  Returns None when the points cannot
    determine a centre (fewer than two, non-finite, or a singular geometry).
    """
    points = np.asarray(points, dtype=np.float64)
    if not _usable(points, radius) or point_covs.shape != (points.shape[0], 2, 2):
        return None
    centre = initial_centre(points, radius, origin) if initial is None else np.array(initial, float)
    converged = False
    iterations = 0
    cov = np.full((2, 2), np.nan)
    chi2 = np.nan
    for iterations in range(1, max_iterations + 1):
        eq = _gls_normal_equations(points, point_covs, centre, radius, radius_var)
        if eq is None:
            return None
        info, rhs, _, chi2 = eq
        try:
            cov = np.linalg.inv(info)
        except np.linalg.LinAlgError:
            return None
        step = cov @ rhs
        if not np.all(np.isfinite(step)):
            return None
        centre = centre + step
        if np.hypot(step[0], step[1]) < gamma:
            converged = True
            break
    eq = _gls_normal_equations(points, point_covs, centre, radius, radius_var)
    if eq is not None:
        info, _, z, chi2 = eq
        cov = np.linalg.inv(info)
        resid = float(np.sqrt(np.mean(z * z)))
    else:
        resid = np.nan
    return CircleFit(centre, cov, iterations, converged, resid, float(chi2), points.shape[0])


def fit_circle_ls(points: np.ndarray, radius: float, origin: np.ndarray | None = None,
                  gamma: float = DEFAULT_GAMMA,
                  max_iterations: int = DEFAULT_MAX_ITERATIONS) -> CircleFit | None:
    """Conventional fit with known radius, eq. 12: min sum((||s_i - c||^2 - r^2)^2).

    Solved by Gauss-Newton from eq. 11.  The covariance is the unweighted
    Gauss-Newton one scaled by the residual variance (no noise model).
    """
    points = np.asarray(points, dtype=np.float64)
    if not _usable(points, radius):
        return None
    centre = initial_centre(points, radius, origin)
    converged = False
    iterations = 0
    jtj = np.eye(2)
    for iterations in range(1, max_iterations + 1):
        diff = points - centre
        f = np.einsum("ni,ni->n", diff, diff) - radius * radius
        jac = -2.0 * diff
        jtj = jac.T @ jac
        try:
            step = -np.linalg.solve(jtj, jac.T @ f)
        except np.linalg.LinAlgError:
            return None
        centre = centre + step
        if np.hypot(step[0], step[1]) < gamma:
            converged = True
            break
    dist = np.hypot(*(points - centre).T)
    z = radius - dist
    n = points.shape[0]
    f = dist * dist - radius * radius
    dof = max(n - 2, 1)
    cov = np.linalg.pinv(jtj) * float(f @ f) / dof
    return CircleFit(centre, cov, iterations, converged, float(np.sqrt(np.mean(z * z))),
                     np.nan, n)


def fit_centroid(points: np.ndarray, point_covs: np.ndarray | None = None) -> CircleFit | None:
    """Plain centroid of the cluster (the open-source trackers' leg centre)."""
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[0] < 1 or not np.all(np.isfinite(points)):
        return None
    n = points.shape[0]
    if point_covs is not None:
        cov = point_covs.sum(axis=0) / (n * n)
    else:
        cov = np.cov(points.T) / n if n > 1 else np.zeros((2, 2))
    return CircleFit(points.mean(axis=0), cov, 0, True, np.nan, np.nan, n)
