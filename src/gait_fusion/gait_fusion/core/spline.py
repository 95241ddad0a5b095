"""Eighth-order (degree-7) smoothing spline of a leg's centre trajectory
(Duong & Suh 2021, section III-E, eq. 26-39 and the appendix, after Simon 2004).

The spline is a chain of degree-7 pieces ``zeta_k(s) = sum_j a_kj s^j`` on
normalised time ``s in [0, 1]`` (eq. 26 with T = 1); value and the first three
derivatives are continuous at every knot (eq. 27).  It minimises (eq. 30-31)

    J = sum_i (zeta(t_i) - c_i)^T P_i^-1 (zeta(t_i) - c_i)
        + sum_k  a1/h_k int|zeta_s|^2 + a2/h_k^3 int|zeta_ss|^2 + a3/h_k^5 int|zeta_sss|^2 ds

which equals ``a1 int|v|^2 dt + a2 int|a|^2 dt + a3 int|j|^2 dt`` in physical time.

Two deliberate departures from the paper's text, both exact where the paper's
formulation is well conditioned (uniform knots at the observation times):

* The unknown per knot is the *physical* state ``z_k = [p, dp/dt, d2p/dt2,
  d3p/dt3]`` (8 values: 4 derivatives x 2 coordinates, the paper's ordering
  ``[zeta; zeta'; zeta''; zeta''']``).  The paper shares normalised-time
  derivatives between neighbouring pieces, which is physical continuity only
  when neighbouring ``h_k`` are equal.  A piece maps the states to its
  normalised end derivatives with ``S(h) = diag(1, h, h^2, h^3)``.
* Knots need not sit at the observations.  Unsynchronised sensors produce
  observations microseconds apart, and then ``a/h^5`` explodes (cond(M1) grows
  like h^-5).  ``knots="grid"`` (default) puts knots on a regular grid with the
  observations anywhere between them; an observation at ``s`` inside piece k
  contributes ``zeta(s) = u(s) A^-1 G_k [z_{k-1}; z_k]`` to the data term.
  ``knots="data"`` is the paper's choice (one knot per observation) after merging
  observations closer than ``merge_window`` by their covariances.

The normal equations ``M1 X = -M2`` (eq. 39) are block tridiagonal in 8x8
blocks: banded with half-bandwidth 15.  They are assembled directly in banded
storage and solved with a banded Cholesky factorisation, O(N).

x and y decouple only when every P_i is diagonal; with full P_i they are solved
together, as in the paper.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from math import factorial
from typing import Literal

import numpy as np
from scipy.linalg import LinAlgError, cho_solve_banded, cholesky_banded

DEFAULT_ALPHAS = (1e-2, 1e-2, 1e-2)
PAPER_ALPHAS = (1e-4, 1e-4, 1e-4)  # Table 3, relative to the paper's larger P (see docs/gait_fusion.md)
DEFAULT_KNOT_SPACING = 0.04
"""s.  The smoothed trajectory no longer depends on it below ~0.05 s: on one leg
of the shipped walk x 4 (688 observations, 35 s), the 0.02 / 0.04 / 0.05 s grids
are within 0.044 mm (max) and 0.1 mm/s of a 0.01 s grid, with the same contacts
(< 5 us), and the contact matrix is unchanged from 0.02 (447/450, the same RMSEs);
each halving of the spacing doubles the unknowns (fit 5.8 ms at 0.04, 10.1 ms at 0.02)."""
DEFAULT_MERGE_WINDOW = 1e-3  # s
STATE = 4  # value + 3 derivatives per coordinate
DIM = 2
KNOT = STATE * DIM  # 8 unknowns per knot
BAND = 2 * KNOT - 1  # half-bandwidth of M1


def _endpoint_matrix() -> np.ndarray:
    """Scalar A of eq. 28 (T = 1): end derivatives [p, p', p'', p'''](0, 1) = A a."""
    a = np.zeros((8, 8))
    for d in range(STATE):
        a[d, d] = factorial(d)
        for j in range(d, 8):
            a[STATE + d, j] = factorial(j) / factorial(j - d)
    return a


def _derivative_matrix() -> np.ndarray:
    """Scalar D1 of eq. 29: coefficients of p' from those of p."""
    d1 = np.zeros((8, 8))
    for j in range(1, 8):
        d1[j - 1, j] = j
    return d1


A_MAT = _endpoint_matrix()
A_INV = np.linalg.inv(A_MAT)
D1 = _derivative_matrix()
Q_MAT = 1.0 / (np.arange(8)[:, None] + np.arange(8)[None, :] + 1.0)  # int_0^1 s^i s^j ds
_PENALTY_FORMS = []
for _d in (1, 2, 3):  # U, V, W of eq. 36: (A^-1)^T (D1^d)^T Q D1^d A^-1
    _dd = np.linalg.matrix_power(D1, _d)
    _PENALTY_FORMS.append(A_INV.T @ _dd.T @ Q_MAT @ _dd @ A_INV)
U_MAT, V_MAT, W_MAT = _PENALTY_FORMS


def _scaling(h: np.ndarray) -> np.ndarray:
    """(n, 8) diagonal of G(h) = diag(S(h), S(h)), S = diag(1, h, h^2, h^3)."""
    s = np.asarray(h)[:, None] ** np.arange(STATE)[None, :]
    return np.concatenate([s, s], axis=1)


def _derivative_factors(derivative: int) -> np.ndarray:
    """(8,) j! / (j - d)! (0 for j < d): the d-th s-derivative's factor of s^(j-d)."""
    return np.array([factorial(j) / factorial(j - derivative) if j >= derivative else 0.0 for j in range(8)])


_FACTORS = [_derivative_factors(d) for d in range(STATE)]


def _monomials(s: np.ndarray, derivative: int = 0) -> np.ndarray:
    """(n, 8) row u(s) D1^derivative: the d-th s-derivative of each monomial
    (powers by repeated multiplication: a float power per element costs ~10x)."""
    s = np.asarray(s, dtype=np.float64)
    out = np.zeros((len(s), 8))
    out[:, derivative] = 1.0
    for j in range(derivative + 1, 8):
        np.multiply(out[:, j - 1], s, out=out[:, j])
    return out * (_FACTORS[derivative] if derivative < STATE else _derivative_factors(derivative))


@dataclass(frozen=True)
class SplineTrajectory:
    """The smoothed trajectory: knots (K+1,) and physical states (K+1, 4, 2)."""

    knots: np.ndarray
    states: np.ndarray
    data_t: np.ndarray | None = None
    """Times of the observations it was fitted to (sorted), if known: where the
    data leave a gap, the spline interpolates (see :meth:`data_gap`)."""

    def data_gap(self, t: np.ndarray) -> np.ndarray:
        """(n,) length of the gap between observations that contains each t
        (0 without data times); a contact in a long gap is interpolated."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        if self.data_t is None or len(self.data_t) == 0:
            return np.zeros(len(t))
        i = np.clip(np.searchsorted(self.data_t, t), 1, len(self.data_t) - 1)
        return np.where((t >= self.data_t[0]) & (t <= self.data_t[-1]), self.data_t[i] - self.data_t[i - 1], np.inf)

    def longest_gap(self, a: float, b: float) -> float:
        """Longest stretch of [a, b] without an observation (s): [a, b] cut at every
        observation time inside it.  Only the data inside [a, b] count, so a live
        window that holds [a, b] measures what the batch does.  0 without data times."""
        if self.data_t is None or len(self.data_t) == 0:
            return 0.0
        return float(np.max(np.diff(np.concatenate(([a], self.observed_between(a, b), [b])))))

    def observed_between(self, a: float, b: float) -> np.ndarray:
        """The observation times within [a, b] (sorted; empty without data times)."""
        d = self.data_t
        if d is None:
            return np.zeros(0)
        return d[int(np.searchsorted(d, a, side="left")):int(np.searchsorted(d, b, side="right"))]

    @property
    def t_start(self) -> float:
        """Time of the first knot (s)."""
        return float(self.knots[0])

    @property
    def t_end(self) -> float:
        """Time of the last knot (s)."""
        return float(self.knots[-1])

    def coefficients(self) -> np.ndarray:
        """(K, 8, 2) normalised-time coefficients a_k of every piece (eq. 34)."""
        return self._coefficients.copy()

    @cached_property
    def _coefficients(self) -> np.ndarray:
        """:meth:`coefficients`, computed once per trajectory (every evaluation needs them)."""
        h = np.diff(self.knots)
        g = _scaling(h)
        ends = np.concatenate([self.states[:-1], self.states[1:]], axis=1)  # (K, 8, 2)
        return np.einsum("ij,kjc->kic", A_INV, g[:, :, None] * ends)

    def evaluate(self, t: np.ndarray, derivative: int = 0) -> np.ndarray:
        """(n, 2) d-th time derivative at times t (eq. 26, 29); vectorised."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        if len(self.knots) == 1:
            out = np.zeros((len(t), DIM))
            return out + self.states[0, derivative] if derivative < STATE else out
        k = np.clip(np.searchsorted(self.knots, t, side="right") - 1, 0, len(self.knots) - 2)
        h = self.knots[k + 1] - self.knots[k]
        s = (t - self.knots[k]) / h
        coef = np.take(self._coefficients, k, axis=0)  # (n, 8, 2); np.take: ~4x a fancy index here
        return np.einsum("nj,njc->nc", _monomials(s, derivative), coef) / h[:, None] ** derivative

    def on_grid(self, t: np.ndarray, rate_hz: float, derivative: int = 0) -> np.ndarray:
        """:meth:`evaluate` at ``t``, consecutive instants k / rate_hz of the global grid
        (events.speed_grid), as a read-only slice of one evaluation over the union of the
        grid stretches asked for so far: the same values (each instant's arithmetic is
        its own), each instant evaluated once per derivative however often it is asked for."""
        n = len(t)
        if n == 0:
            return self.evaluate(t, derivative)
        first = int(round(float(t[0]) * rate_hz))
        if float(t[0]) != first / rate_hz or float(t[-1]) != (first + n - 1) / rate_hz:
            return self.evaluate(t, derivative)           # not a run of the grid
        key = (rate_hz, derivative)
        held = self._grid.get(key)
        if held is None or first < held[0] or first + n > held[0] + len(held[1]):
            lo = first if held is None else min(first, held[0])
            hi = first + n if held is None else max(first + n, held[0] + len(held[1]))
            values = self.evaluate(np.arange(lo, hi, dtype=np.float64) / rate_hz, derivative)
            values.flags.writeable = False
            held = self._grid[key] = (lo, values)
        return held[1][first - held[0]:first - held[0] + n]

    @cached_property
    def _grid(self) -> dict[tuple[float, int], tuple[int, np.ndarray]]:
        """(rate, derivative) -> (first grid index, values) of :meth:`on_grid`."""
        return {}

    def position(self, t: np.ndarray) -> np.ndarray:
        """Positions (n, 2) at times ``t``."""
        return self.evaluate(t, 0)

    def velocity(self, t: np.ndarray) -> np.ndarray:
        """Velocities (n, 2) at times ``t``."""
        return self.evaluate(t, 1)

    def sample(self, rate_hz: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Regular grid: (t, position, velocity)."""
        t = np.arange(self.t_start, self.t_end + 0.5 / rate_hz, 1.0 / rate_hz)
        t = t[t <= self.t_end]
        return t, self.position(t), self.velocity(t)


def check_observations(t: np.ndarray, centres: np.ndarray, covs: np.ndarray) -> None:
    """Raise ValueError naming the first bad observation."""
    if t.ndim != 1 or centres.shape != (len(t), 2) or covs.shape != (len(t), 2, 2):
        raise ValueError(f"shapes must be t (n,), centres (n, 2), covariances (n, 2, 2); got "
                         f"{t.shape}, {centres.shape}, {covs.shape}")
    if len(t) == 0:
        raise ValueError("no observations to smooth")
    bad = ~(np.isfinite(t) & np.all(np.isfinite(centres), axis=1) & np.all(np.isfinite(covs), axis=(1, 2)))
    det = covs[:, 0, 0] * covs[:, 1, 1] - covs[:, 0, 1] * covs[:, 1, 0]
    bad |= ~((covs[:, 0, 0] > 0) & (det > 0) & np.isclose(covs[:, 0, 1], covs[:, 1, 0], rtol=1e-9, atol=1e-15))
    if np.any(bad):
        i = int(np.argmax(bad))
        raise ValueError(f"observation {i} (t={t[i]!r}) has a non-finite value or a covariance that is not "
                         f"symmetric positive definite: centre={centres[i].tolist()}, cov={covs[i].tolist()}")


def check_alphas(alphas: Sequence[float]) -> None:
    """ValueError unless the penalty weights (a1, a2, a3) of eq. 30-31 are finite, >= 0, with a3 > 0."""
    if len(alphas) != 3 or not all(np.isfinite(a) and a >= 0 for a in alphas) or alphas[2] <= 0:
        raise ValueError(f"alphas must be three finite values >= 0 with alpha3 > 0 (jerk), got {alphas}")


def merge_close(t: np.ndarray, centres: np.ndarray, covs: np.ndarray,
                window: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fuse time-sorted observations closer than ``window`` s into one, by
    information weighting (P = (sum P_i^-1)^-1, c = P sum P_i^-1 c_i); the time is
    the information-weighted mean, so the motion over the group cancels to first order."""
    if len(t) < 2:
        return t, centres, covs
    group = np.concatenate([[0], np.cumsum(np.diff(t) >= window)])
    if group[-1] == len(t) - 1:
        return t, centres, covs
    info = np.linalg.inv(covs)
    n = group[-1] + 1
    info_sum = np.zeros((n, 2, 2))
    np.add.at(info_sum, group, info)
    vec = np.zeros((n, 2))
    np.add.at(vec, group, np.einsum("nij,nj->ni", info, centres))
    weight = np.trace(info, axis1=1, axis2=2)
    t_merged = np.bincount(group, weight * t, n) / np.bincount(group, weight, n)
    cov = np.linalg.inv(info_sum)
    return t_merged, np.einsum("nij,nj->ni", cov, vec), cov


def grid_knots(t_first: float, t_last: float, spacing: float) -> np.ndarray:
    """Knots on the global grid k*spacing covering [t_first, t_last] (shared
    between sliding windows so that their pieces coincide)."""
    k0 = np.floor(t_first / spacing)
    k1 = max(np.ceil(t_last / spacing), k0 + 1)
    return np.arange(k0, k1 + 1) * spacing


class SplineSmoother:
    """Builds and solves the normal equations (eq. 36-39) for one leg."""

    def __init__(self, alphas: Sequence[float] = DEFAULT_ALPHAS,
                 knots: Literal["grid", "data"] = "grid",
                 knot_spacing: float = DEFAULT_KNOT_SPACING,
                 merge_window: float = DEFAULT_MERGE_WINDOW) -> None:
        check_alphas(tuple(alphas))
        if knots not in ("grid", "data"):
            raise ValueError(f"knots must be 'grid' or 'data', got {knots!r}")
        if not (np.isfinite(knot_spacing) and 1e-3 <= knot_spacing <= 1.0):
            raise ValueError(f"knot_spacing must be in [0.001, 1] s, got {knot_spacing}")
        if not (np.isfinite(merge_window) and 0.0 <= merge_window < 0.1):
            raise ValueError(f"merge_window must be in [0, 0.1) s, got {merge_window}")
        self.alphas = tuple(float(a) for a in alphas)
        self.knot_mode = knots
        self.knot_spacing = float(knot_spacing)
        self.merge_window = float(merge_window)

    def knots_for(self, t: np.ndarray) -> np.ndarray:
        """The knots for observation times ``t``: a regular grid (knots='grid') or the times themselves."""
        if self.knot_mode == "grid":
            return grid_knots(float(t[0]), float(t[-1]), self.knot_spacing)
        return t

    def normal_equations(self, t: np.ndarray, centres: np.ndarray, covs: np.ndarray,
                         knots: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(knots, banded M1 in upper form (16, 8(K+1)), rhs = -M2^T (8(K+1),)).

        Factor 2 of the paper's M1, M2 dropped (it cancels in eq. 39)."""
        t, centres, covs = self._prepare(t, centres, covs)
        if knots is None:
            knots = self.knots_for(t)
        if len(knots) < 2:
            raise ValueError("need observations at two distinct times (after merging) to fit a spline")
        n_seg = len(knots) - 1
        h = np.diff(knots)
        g = _scaling(h)
        pieces = _penalty_bands(h, self.alphas)  # (K, 16, 16), band layout of each piece's block

        k = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, n_seg - 1)
        s = (t - knots[k]) / h[k]
        phi = (_monomials(s) @ A_INV) * g[k]  # (n, 8): zeta(s) = phi . [z_{k-1}; z_k]
        info = np.linalg.inv(covs)
        np.add.at(pieces, k, _data_bands(phi, info))     # sequential per piece: the sums in time order
        rhs_obs = np.einsum("na,nc->nac", phi, np.einsum("nij,nj->ni", info, centres)).reshape(len(t), 16)

        # piece k's 16 columns are knot k's 8 then knot k+1's 8: the first halves
        # of all pieces cover distinct columns, and so do the second halves (written
        # through (BAND + 1, n_seg, KNOT) views of the band: no transposed copies)
        banded = np.empty((BAND + 1, KNOT * (n_seg + 1)))
        banded[:, KNOT * n_seg:] = 0.0
        banded[:, :KNOT * n_seg].reshape(BAND + 1, n_seg, KNOT)[...] = pieces[:, :, :KNOT].transpose(1, 0, 2)
        ends = banded[:, KNOT:].reshape(BAND + 1, n_seg, KNOT)
        ends += pieces[:, :, KNOT:].transpose(1, 0, 2)
        rhs = np.zeros((n_seg + 1, KNOT))
        # knot j gets piece j-1's end terms, then piece j's start terms (time order)
        np.add.at(rhs, k + 1, rhs_obs[:, KNOT:])
        np.add.at(rhs, k, rhs_obs[:, :KNOT])
        return knots, banded, rhs.ravel()

    def fit(self, t: np.ndarray, centres: np.ndarray, covs: np.ndarray,
            knots: np.ndarray | None = None) -> SplineTrajectory:
        """Smooth one leg's observations; O(N) banded Cholesky."""
        knots, banded, rhs = self.normal_equations(t, centres, covs, knots)
        scaled, d = equilibrate(banded)
        try:
            factor = cholesky_banded(scaled, lower=False)
        except LinAlgError as exc:
            raise ValueError(f"spline normal equations not positive definite ({exc}); "
                             "check the covariances and alphas") from exc
        x = d * cho_solve_banded((factor, False), d * rhs)
        return SplineTrajectory(knots, x.reshape(-1, STATE, DIM), np.sort(np.asarray(t, dtype=np.float64)))

    def fit_dense(self, t: np.ndarray, centres: np.ndarray, covs: np.ndarray,
                  knots: np.ndarray | None = None) -> SplineTrajectory:
        """The same system solved densely (O(N^3)); for tests and the benchmark."""
        knots, banded, rhs = self.normal_equations(t, centres, covs, knots)
        scaled, d = equilibrate(banded)
        x = d * np.linalg.solve(banded_to_dense(scaled), d * rhs)
        return SplineTrajectory(knots, x.reshape(-1, STATE, DIM))

    def _prepare(self, t: np.ndarray, centres: np.ndarray,
                 covs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=np.float64)
        centres = np.asarray(centres, dtype=np.float64)
        covs = np.asarray(covs, dtype=np.float64)
        check_observations(t, centres, covs)
        order = np.argsort(t, kind="stable")
        t, centres, covs = t[order], centres[order], covs[order]
        if self.knot_mode == "data":
            t, centres, covs = merge_close(t, centres, covs, self.merge_window)
        return t, centres, covs


def _band_layout() -> tuple[np.ndarray, np.ndarray]:
    """Where a symmetric 16x16 block's upper triangle goes in upper banded storage
    of its own 16 columns: band[r, j] = block[j + r - BAND, j] (flat index into the
    block) where that row exists (mask)."""
    r, j = np.meshgrid(np.arange(BAND + 1), np.arange(2 * KNOT), indexing="ij")
    i = j + r - BAND
    return (16 * np.maximum(i, 0) + j).astype(np.intp), (i >= 0).astype(np.float64)


_BAND_OF_BLOCK, _BAND_VALID = _band_layout()
_PARITY = np.arange(2 * KNOT) % 2


def _data_bands(phi: np.ndarray, info: np.ndarray) -> np.ndarray:
    """(n, 16, 16) each observation's data term phi_a phi_b P^-1_cd (eq. 36, the
    coordinates interleaved: block index 2a + c) in band layout, diagonal by
    diagonal: on the d-th superdiagonal the coordinate pair is (c_j, c_j) for even
    d and (1 - c_j, c_j) for odd d."""
    phi2 = np.repeat(phi, DIM, axis=1)
    weight = (info[:, _PARITY, _PARITY], info[:, 1 - _PARITY, _PARITY])
    out = np.zeros((len(phi), BAND + 1, 2 * KNOT))
    for d in range(BAND + 1):
        out[:, BAND - d, d:] = (phi2[:, :2 * KNOT - d] * phi2[:, d:]) * weight[d % 2][:, d:]
    return out


def _penalty_bands(h: np.ndarray, alphas: Sequence[float]) -> np.ndarray:
    """(K, 16, 16) each piece's penalty block (eq. 36: G^T (a1/h U + a2/h^3 V + a3/h^5 W) G,
    (x) I_2 with the coordinates interleaved) in band layout.  Pieces of equal
    length share one block: grid knots give a handful of distinct h (rounding), so
    the blocks are computed once per distinct length and copied."""
    lengths, piece_of = np.unique(h, return_inverse=True)
    gu = _scaling(lengths)
    a1, a2, a3 = alphas
    penalty = (a1 / lengths)[:, None, None] * U_MAT
    penalty += (a2 / lengths**3)[:, None, None] * V_MAT
    penalty += (a3 / lengths**5)[:, None, None] * W_MAT
    penalty *= gu[:, :, None]
    penalty *= gu[:, None, :]
    blocks = np.zeros((len(lengths), KNOT, DIM, KNOT, DIM))
    for c in range(DIM):
        blocks[:, :, c, :, c] = penalty
    bands = blocks.reshape(len(lengths), 256)[:, _BAND_OF_BLOCK] * _BAND_VALID
    return bands[piece_of]


def equilibrate(banded: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Symmetric Jacobi scaling D M D with D = diag(M)^-1/2 (upper banded form).

    The state mixes positions and jerks (scales 1 and ~1e3), so M1's diagonal
    spans ~10 decades; scaling first keeps the Cholesky factor accurate."""
    u = banded.shape[0] - 1
    d = 1.0 / np.sqrt(banded[u])
    scaled = banded.copy()
    for r in range(u):
        off = u - r
        scaled[r, off:] *= d[:-off] * d[off:]
    scaled[u] = 1.0
    return scaled, d


def banded_to_dense(banded: np.ndarray) -> np.ndarray:
    """Upper banded storage -> full symmetric matrix."""
    u, n = banded.shape[0] - 1, banded.shape[1]
    dense = np.zeros((n, n))
    for d in range(u + 1):
        idx = np.arange(u - d, n)
        dense[idx - (u - d), idx] = banded[d, u - d:]
    return dense + np.triu(dense, 1).T
