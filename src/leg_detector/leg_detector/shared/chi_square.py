"""The chi-square distribution of integer degrees of freedom, in numpy alone.

The gates and residual scales of the detector and the noise estimator compare
chi-square statistics with quantiles of chi-square(k), k = 2n - 3 and the like:
always an integer.  For integer k the upper tail has a closed form (the Poisson
sum; Abramowitz & Stegun 26.4.4-26.4.5), with a = k / 2 and y = x / 2,

    Q(k, x) = [k odd] erfc(sqrt(y)) + sum_{e = a - floor(a)}^{a - 1} y^e exp(-y) / Gamma(e + 1),

and a quantile is the root of Q(k, x) = 1 - p, found by Newton's method from the
Wilson-Hilferty approximation.  Agrees with scipy.special (2 P^-1(k / 2, p)) to
1e-12 relative for k <= 400 and p >= 0.01 (the gates use p >= 0.5); far into the
lower tail, 1 - Q cancels and the quantile loses digits (4.6e-9 at p = 1e-6,
k = 381).  Importing scipy.special and scipy.optimize cost a detector
node 0.6 s of its start-up, more than the rest of its modules together.
"""
from __future__ import annotations

import math

import numpy as np

_NEWTON_STEPS = 60
_STEP_TOLERANCE = 1e-12


def _integer_dof(dof: int | np.ndarray) -> np.ndarray:
    k = np.asarray(dof, dtype=np.float64)
    if np.any((k > 0) & (k != np.round(k))):
        raise ValueError(f"chi-square degrees of freedom must be integers, got {k[k != np.round(k)][:3]}")
    return k


def chi2_upper_tail(k: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Q(k, x) = P(chi-square(k) > x) for integer k >= 1, elementwise (broadcast)."""
    k, x = np.broadcast_arrays(np.asarray(k, dtype=np.float64), np.asarray(x, dtype=np.float64))
    y = np.maximum(x, 0.0) / 2.0
    a = k / 2.0
    odd = (np.round(k).astype(np.int64) % 2) == 1
    n_terms = np.floor(a).astype(np.int64)
    e0 = np.where(odd, 0.5, 0.0)
    out = np.where(odd, _erfc(np.sqrt(y)), 0.0)
    most = int(n_terms.max()) if n_terms.size else 0
    if most == 0:
        return out
    e = e0[..., None] + np.arange(most)                                   # the exponents e_j = e0 + j
    log_e = np.log(np.maximum(e, 0.5))
    log_e[..., 0] = 0.0
    log_gamma = np.cumsum(log_e, axis=-1)                     # log Gamma(e_j + 1) - log Gamma(e0 + 1)
    log_gamma += np.where(odd, math.lgamma(1.5), 0.0)[..., None]
    with np.errstate(divide="ignore", invalid="ignore"):   # y = 0: log y = -inf, and 0 * -inf where e = 0
        log_y = np.log(y)[..., None]
        log_terms = np.where(e > 0, e * log_y, 0.0) - y[..., None] - log_gamma
    terms = np.where(np.arange(most) < n_terms[..., None], np.exp(log_terms), 0.0)
    return out + terms.sum(axis=-1)


def _erfc(z: np.ndarray) -> np.ndarray:
    return np.asarray(np.vectorize(math.erfc, otypes=[np.float64])(z), dtype=np.float64)


def _log_pdf(k: np.ndarray, x: np.ndarray, log_gamma_a: np.ndarray) -> np.ndarray:
    a = k / 2.0
    return (a - 1.0) * np.log(x / 2.0) - x / 2.0 - math.log(2.0) - log_gamma_a


def chi2_quantile(p: float | np.ndarray, dof: int | np.ndarray) -> np.ndarray:
    """The ``p`` quantile of chi-square(``dof``) for integer ``dof``; NaN for dof <= 0."""
    k = _integer_dof(dof)
    k, p = np.broadcast_arrays(k, np.asarray(p, dtype=np.float64))
    out = np.full(k.shape, np.nan)
    out[(k > 0) & (p == 0.0)] = 0.0
    out[(k > 0) & (p == 1.0)] = np.inf
    ok = (k > 0) & (p > 0.0) & (p < 1.0)
    if not ok.any():
        return out
    kk, pp = k[ok], p[ok]
    tail = 1.0 - pp
    z = _normal_quantile(pp)
    h = 2.0 / (9.0 * kk)
    x = np.maximum(kk * (1.0 - h + z * np.sqrt(h)) ** 3, 1e-3)            # Wilson-Hilferty
    log_gamma_a = np.array([math.lgamma(v / 2.0) for v in kk.tolist()])
    for _ in range(_NEWTON_STEPS):
        step = (chi2_upper_tail(kk, x) - tail) / np.exp(_log_pdf(kk, x, log_gamma_a))
        x = np.where(x + step > 0.0, x + step, x / 4.0)
        if np.all(np.abs(step) <= _STEP_TOLERANCE * x):     # quadratic convergence: the error is now far below it
            break
    out[ok] = x
    return out


def _normal_quantile(p: np.ndarray) -> np.ndarray:
    """The standard normal quantile (Acklam's rational approximation, relative
    error < 1.2e-9: only the start of the Newton iteration)."""
    a = (-3.969683028665376e+01, 2.209460984245205e+02, -2.759285104469687e+02,
         1.383577518672690e+02, -3.066479806614716e+01, 2.506628277459239e+00)
    b = (-5.447609879822406e+01, 1.615858368580409e+02, -1.556989798598866e+02,
         6.680131188771972e+01, -1.328068155288572e+01)
    c = (-7.784894002430293e-03, -3.223964580411365e-01, -2.400758277161838e+00,
         -2.549732539343734e+00, 4.374664141464968e+00, 2.938163982698783e+00)
    d = (7.784695709041462e-03, 3.224671290700398e-01, 2.445134137142996e+00, 3.754408661907416e+00)
    p = np.asarray(p, dtype=np.float64)
    q = np.minimum(p, 1.0 - p)
    t = np.sqrt(-2.0 * np.log(q))
    tail = (((((c[0] * t + c[1]) * t + c[2]) * t + c[3]) * t + c[4]) * t + c[5]) / \
        ((((d[0] * t + d[1]) * t + d[2]) * t + d[3]) * t + 1.0)
    r = (p - 0.5) ** 2
    central = (p - 0.5) * (((((a[0] * r + a[1]) * r + a[2]) * r + a[3]) * r + a[4]) * r + a[5]) / \
        (((((b[0] * r + b[1]) * r + b[2]) * r + b[3]) * r + b[4]) * r + 1.0)
    return np.where(q < 0.02425, np.where(p < 0.5, tail, -tail), central)
