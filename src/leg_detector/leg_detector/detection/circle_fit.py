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

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

# Row gathers use the arrays' take / compress / repeat methods: the same copies as
# fancy / boolean indexing, several times faster for multi-column rows, and without
# the module functions' Python dispatch (~1-2 us a call, most of a small batch's cost).

DEFAULT_GAMMA = 1e-4
"""Stop threshold on the centre update ||c_e|| (Table 3), metres."""
DEFAULT_MAX_ITERATIONS = 30
HUBER_ITERATIONS = 3
"""Iterations of a robust fit with Huber's weights before Tukey's take over."""
Q_FLOOR = 1e-14
"""Lower bound on a point's radial variance (m^2), so a zero bearing noise with
a tangent ray cannot make ``Q`` singular."""


@dataclass(frozen=True)
class CircleFit:
    """One known-radius circle fit: centre, its error covariance (eq. 10 for GLS), iterations, convergence, residuals."""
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
    c00, c11 = point_covs[:, 0, 0], point_covs[:, 1, 1]
    if point_covs.flags.c_contiguous and len(point_covs) > 1:
        # einsum("ni,nij,nj->n") over row-major matrices: its products and sums in its
        # order, bit for bit (checked on every n up to 69 and larger batches; its order
        # follows the memory layout, and for a single point it differs), without its iterator
        q = _along_normal(normals[:, 0], normals[:, 1], c00, point_covs[:, 0, 1], point_covs[:, 1, 0], c11)
    else:
        q = np.einsum("ni,nij,nj->n", normals, point_covs, normals)
    return _with_across(q, c00 + c11, dist)


def _along_normal(n0: np.ndarray, n1: np.ndarray, c00: np.ndarray, c01: np.ndarray, c10: np.ndarray,
                  c11: np.ndarray) -> np.ndarray:
    """n_i^T C_i n_i from the normals' and covariances' components (radial_variances' first order)."""
    q = n0 * c00 * n0
    q += n0 * c01 * n1
    q += n1 * c10 * n0
    q += n1 * c11 * n1
    return q


def _with_across(q: np.ndarray, trace: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """``q`` (the first order, overwritten) plus radial_variances' second order, from each
    covariance's trace."""
    across = np.maximum(trace - q, 0.0)
    across /= dist
    across *= across
    across *= 0.5
    q += across
    return q


# --------------------------------------------------------------------------- batches

@dataclass(frozen=True)
class Segments:
    """Ragged clusters laid end to end: cluster j is rows starts[j]:starts[j] + counts[j]."""

    starts: np.ndarray
    counts: np.ndarray

    @classmethod
    def of_counts(cls, counts: np.ndarray) -> "Segments":
        """Segments of consecutive rows from the row count of each cluster."""
        counts = np.asarray(counts, dtype=np.intp)
        starts = np.zeros(len(counts), dtype=np.intp)
        counts[:-1].cumsum(out=starts[1:])
        return cls(starts, counts)

    @property
    def size(self) -> int:
        """Number of clusters."""
        return int(self.counts.shape[0])

    def owner(self) -> np.ndarray:
        """(n,) cluster index of every row."""
        return np.arange(self.size).repeat(self.counts)

    def sums(self, values: np.ndarray) -> np.ndarray:
        """Per-cluster sums of ``values`` (n, ...) -> (m, ...); every count must be >= 1."""
        return np.add.reduceat(values, self.starts, axis=0)

    def any(self, flags: np.ndarray) -> np.ndarray:
        """Per cluster: whether any of its rows' ``flags`` is set."""
        return np.logical_or.reduceat(flags, self.starts)


class _WorkingSet:
    """The clusters still iterating, with their rows gathered: converged or
    failed clusters leave it, so each iteration costs only what is left."""

    def __init__(self, seg: Segments, *rows: np.ndarray) -> None:
        self.clusters = np.arange(seg.size)
        self.seg, self.rows, self.owner = seg, list(rows), seg.owner()

    def keep(self, still: np.ndarray) -> bool:
        """Drop the clusters where ``still`` (over the working set) is False; False when none is left."""
        if still.all():
            return True
        if not still.any():
            return False
        mask = still.repeat(self.seg.counts)
        self.rows = [r.compress(mask, axis=0) for r in self.rows]
        self.clusters = self.clusters[still]
        self.seg = Segments.of_counts(self.seg.counts[still])
        self.owner = self.seg.owner()
        return True


class _GaussNewton:
    """A batch fit's iteration state: centres, iterations, convergence, the clusters still
    fine, and per cluster the last evaluated terms (``last``: the information matrix (a, b, d)
    and what else a fit keeps), over the working set ``work``."""

    def __init__(self, work: _WorkingSet, centres: np.ndarray, ok: np.ndarray, n_last: int, gamma: float) -> None:
        m = len(ok)
        self.work, self.ok, self.gamma, self.m = work, ok, gamma, m
        self.cx, self.cy = centres[:, 0].copy(), centres[:, 1].copy()
        self.iterations = np.zeros(m, dtype=int)
        self.converged = np.zeros(m, dtype=bool)
        self.last = [np.full(m, np.nan) for _ in range(n_last)]

    def step(self, it: int, alive: np.ndarray, s0: np.ndarray, s1: np.ndarray, values: list[np.ndarray]) -> bool:
        """Iteration ``it`` over the working set: the ``alive`` clusters move by (s0, s1) and
        keep ``values``, the others fail; converged and failed clusters leave the set.
        False when none is left."""
        j, work = self.work.clusters, self.work
        take: slice | np.ndarray
        if alive.all():
            if len(j) == self.m:                 # the usual first iterations: every cluster, no gathers
                self.iterations[:] = it
                self.last = values
                self.cx += s0
                self.cy += s1
                done = np.hypot(s0, s1) < self.gamma
                if done.all():
                    self.converged[:] = True
                    return False
                self.converged[done] = True
                work.keep(~done)
                return True
            take = slice(None)                   # views, no boolean gathers
        else:
            self.ok[j[~alive]] = False
            take = alive
        jj = j[take]
        self.iterations[jj] = it
        for kept, v in zip(self.last, values):
            kept[jj] = v[take]
        self.cx[jj] += s0[take]
        self.cy[jj] += s1[take]
        done = alive & (np.hypot(s0, s1) < self.gamma)
        self.converged[j[done]] = True
        return work.keep(alive & ~done)


@dataclass(frozen=True)
class CircleFits:
    """Fits of a batch of clusters, arrays over clusters; ``ok`` False where the
    scalar fit returns None."""

    ok: np.ndarray
    centres: np.ndarray
    covariances: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray
    residual_rms: np.ndarray
    chi2: np.ndarray
    n_points: np.ndarray
    capped_chi2: np.ndarray | None = None
    """Robust fits only: sum of min(u_i^2, 9) over the points (:func:`_capped_chi2`),
    for how far the noise model is from the residuals (the gate uses ``chi2``)."""

    def fit(self, j: int) -> CircleFit | None:
        """Cluster ``j``'s fit as a CircleFit, or None when it failed."""
        if not self.ok[j]:
            return None
        return CircleFit(self.centres[j].copy(), self.covariances[j].copy(), int(self.iterations[j]),
                         bool(self.converged[j]), float(self.residual_rms[j]), float(self.chi2[j]),
                         int(self.n_points[j]))


def _finite_rows(points: np.ndarray) -> np.ndarray:
    """(n,) both coordinates finite (np.all(np.isfinite(points), axis=1))."""
    fin = np.isfinite(points)
    return fin[:, 0] & fin[:, 1]


def _usable_batch(points: np.ndarray, seg: Segments, radius: float) -> np.ndarray:
    finite = ~seg.any(~_finite_rows(points)) if len(points) else np.zeros(seg.size, bool)
    return (seg.counts >= 2) & finite & bool(np.isfinite(radius) and radius > 0.0)


def initial_centres(points: np.ndarray, seg: Segments, radius: float,
                    origin: np.ndarray | None = None) -> np.ndarray:
    """Eq. 11 for every cluster: the centroid pushed one radius further from the sensor."""
    o = np.zeros(2) if origin is None else np.asarray(origin, dtype=np.float64)
    mean = seg.sums(points) / seg.counts[:, None]
    away = mean - o
    norm = np.hypot(away[:, 0], away[:, 1])
    pushed = mean + away / norm[:, None] * radius        # callers ignore 0/0 where norm == 0
    return np.where((norm == 0.0)[:, None], mean, pushed)


def _inverse_2x2(a: np.ndarray, b: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverses of symmetric [[a, b], [b, d]] as (m, 2, 2) and a mask of the invertible ones."""
    det = a * d - b * b
    good = np.isfinite(det) & (det != 0.0)
    det = np.where(good, det, 1.0)
    inv = np.empty(a.shape + (2, 2))
    inv[:, 0, 0], inv[:, 1, 1] = d / det, a / det
    inv[:, 0, 1] = inv[:, 1, 0] = -b / det
    return inv, good


def _solve_2x2(a: np.ndarray, b: np.ndarray, d: np.ndarray, r0: np.ndarray, r1: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Solutions of [[a, b], [b, d]] x = r in closed form, and a mask of the
    systems that are regular with a finite solution."""
    det = a * d - b * b                                  # callers ignore floating-point warnings
    x0 = (d * r0 - b * r1) / det
    x1 = (a * r1 - b * r0) / det
    return x0, x1, np.isfinite(x0) & np.isfinite(x1)    # det = 0 gives inf or nan


def edge_rows(seg: Segments) -> np.ndarray:
    """(n,) True on the first and last row of every cluster: the returns most
    likely to be mixed pixels, copied samples of an angle-compensating driver,
    or grazing rays."""
    edge = np.zeros(int(seg.counts.sum()), dtype=bool)
    if seg.size:
        edge[seg.starts] = True
        edge[seg.starts + seg.counts - 1] = True
    return edge


def huber_weights(u: np.ndarray, k: float) -> np.ndarray:
    """Huber's M-estimator weights psi(u) / u = min(1, k / |u|) of normalised residuals u."""
    return np.fmin(1.0, k / np.maximum(np.abs(u), 1e-300))    # fmin: 1 where u is NaN


def tukey_weights(u: np.ndarray, c: float) -> np.ndarray:
    """Tukey's biweight (1 - (u / c)^2)^2 for |u| < c, else 0: gross outliers get no weight."""
    x = np.minimum((u / c) ** 2, 1.0)
    return (1.0 - x) ** 2


def _gls_rows(points: np.ndarray, point_covs: np.ndarray) -> tuple[np.ndarray, ...]:
    """Per-row constants of the GLS (:func:`_gls_system`): x, y, C_00, C_01, C_10, C_11
    and the trace of each point's covariance, as contiguous columns."""
    c00, c11 = point_covs[:, 0, 0].copy(), point_covs[:, 1, 1].copy()
    return (points[:, 0].copy(), points[:, 1].copy(), c00, point_covs[:, 0, 1].copy(), point_covs[:, 1, 0].copy(),
            c11, c00 + c11)


GlsSystem = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                  np.ndarray | None, tuple[np.ndarray, np.ndarray] | None]
"""(a, b, d) of H^T Q^-1 H, H^T Q^-1 z as (r0, r1), chi2 = z^T Q^-1 z, z, the clusters where
no point sits on the centre (None: all) and, of a robust fit, the first pass's residuals
about the weighted mean residual and their weights before the robust ones (else None)."""


def _gls_system(rows: Sequence[np.ndarray], owner: np.ndarray, seg: Segments, cx: np.ndarray, cy: np.ndarray,
                radius: float, radius_var: float, huber: float = 0.0, edge_factor: float = 1.0,
                tukey: float = 0.0) -> GlsSystem:
    """H^T Q^-1 H, H^T Q^-1 z and chi2 = z^T Q^-1 z of every cluster at centres (cx, cy) --
    eq. 6-9 for every cluster at once (``rows``: :func:`_gls_rows`).

    Row i of H is h_i = -(s_i - c)^T / ||s_i - c||; its noise is h_i v_i - r_e,
    so Q = diag(h_i C_i h_i^T) + R_r 1 1^T and, with D = diag(q) (Sherman-Morrison),
    Q^-1 = D^-1 - beta D^-1 1 1^T D^-1,  beta = R_r / (1 + R_r 1^T D^-1 1):
    O(n) per cluster, by per-cluster sums of per-point terms.  q_i is
    :func:`radial_variances` (first order along h_i plus the second order across it).

    Robust (``huber`` > 0): each weight 1 / q_i is multiplied by Huber's
    min(1, k / |u_i|), u_i = (z_i - zbar) / sqrt(q_i) the residual about the
    cluster's weighted mean residual (the common radius error) normalised by
    the noise model -- iteratively reweighted least squares; the first and last
    point of each cluster count with ``edge_factor`` x their variance.
    """
    x, y, c00, c01, c10, c11, trace = rows
    dx = x - cx.take(owner)
    dy = y - cy.take(owner)
    dist = np.hypot(dx, dy)
    fine = None
    if not dist.all():
        on_centre = dist == 0.0
        fine = ~seg.any(on_centre)
        dist[on_centre] = 1.0
    h0 = np.negative(dx)
    h0 /= dist
    h1 = np.negative(dy)
    h1 /= dist
    z = radius - dist
    w = 1.0 / np.maximum(_with_across(_along_normal(h0, h1, c00, c01, c10, c11), trace, dist), Q_FLOOR)
    if edge_factor != 1.0:
        w[edge_rows(seg)] /= edge_factor
    wz = w * z
    first = None
    if huber > 0.0:
        sw = np.sqrt(w)
        e = z - (seg.sums(wz) / seg.sums(w)).take(owner)
        first = (e, w)
        u = e * sw
        rw = huber_weights(u, huber)
        rww = rw * w                                     # the mean residual of the down-weighted points
        u = (z - (seg.sums(rww * z) / seg.sums(rww)).take(owner)) * sw
        rw = huber_weights(u, huber)
        if tukey > 0.0:
            rw = np.minimum(rw, tukey_weights(u, tukey))
        w = w * rw
        wz = w * z
    # per-point terms w, h w, h w z, w z, w z^2, w h0 h0, w h0 h1, w h1 h1, written in place
    terms = np.empty((len(w), 10))
    terms[:, 0] = w
    np.multiply(h0, w, out=terms[:, 1])
    np.multiply(h1, w, out=terms[:, 2])
    np.multiply(h0, wz, out=terms[:, 3])
    np.multiply(h1, wz, out=terms[:, 4])
    terms[:, 5] = wz
    np.multiply(z, wz, out=terms[:, 6])
    np.multiply(terms[:, 1], h0, out=terms[:, 7])
    np.multiply(terms[:, 1], h1, out=terms[:, 8])
    np.multiply(terms[:, 2], h1, out=terms[:, 9])
    s = seg.sums(terms).T
    beta = radius_var / (1.0 + radius_var * s[0])
    g0, g1 = s[1], s[2]
    bg0, bg1, bsz = beta * g0, beta * g1, beta * s[5]
    return (s[7] - bg0 * g0, s[8] - bg0 * g1, s[9] - bg1 * g1, s[3] - bsz * g0, s[4] - bsz * g1,
            s[6] - bsz * s[5], z, fine, first)


def fit_circles_gls(points: np.ndarray, point_covs: np.ndarray, counts: np.ndarray, radius: float,
                    radius_var: float, origin: np.ndarray | None = None, gamma: float = DEFAULT_GAMMA,
                    max_iterations: int = DEFAULT_MAX_ITERATIONS,
                    initial: np.ndarray | None = None, huber: float = 0.0,
                    edge_factor: float = 1.0, tukey: float = 0.0) -> CircleFits:
    """Iterative GLS centre of a circle of known radius (eq. 5-11) for a batch
    of clusters laid end to end (cluster j has ``counts[j]`` consecutive rows).

    ``huber`` > 0 makes it an M-estimator (Huber, residuals normalised by the
    noise model; ``chi2`` is then the down-weighted sum, ``capped_chi2`` set), ``tukey`` > 0 (with
    ``huber``) switches to Tukey's redescending biweight after
    ``HUBER_ITERATIONS`` (so gross outliers -- mixed pixels, copied samples --
    end with no weight), and ``edge_factor`` inflates the variance of each
    cluster's end points; the defaults (0, 1, 0) are the paper's plain GLS.

    ``radius_var`` is the variance of the given radius' error, R_{r,e} (m^2).
    Every cluster iterates c_k = c_{k-1} + c_e with c_e = P H^T Q^-1 z (eq. 9-10),
    P = (H^T Q^-1 H)^-1, until ||c_e|| < gamma or ``max_iterations``; converged
    clusters are frozen while the others go on.  A cluster fails (``ok`` False)
    when its points cannot determine a centre (fewer than two, non-finite, a
    point on the centre, a singular geometry).
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    seg = Segments.of_counts(counts)
    m = seg.size
    ok = _usable_batch(points, seg, radius) if m else np.zeros(0, bool)
    if point_covs.shape != (points.shape[0], 2, 2):
        ok[:] = False
    empty = _failed(ok, seg) if not ok.all() else None
    if not ok.any():
        return _failed(ok, seg)
    if not ok.all():  # fit the usable clusters only, on their own rows
        keep = ok.repeat(seg.counts)
        sub = fit_circles_gls(points.compress(keep, axis=0), point_covs.compress(keep, axis=0),
                              seg.counts[ok], radius, radius_var, origin,
                              gamma, max_iterations, None if initial is None else np.asarray(initial)[ok],
                              huber, edge_factor, tukey)
        assert empty is not None   # some cluster is unusable
        return _scatter(sub, ok, empty)
    owner = seg.owner()
    rows = _gls_rows(points, point_covs)
    work = _WorkingSet(seg, *rows)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        gn = _GaussNewton(work, initial_centres(points, seg, radius, origin) if initial is None
                          else np.array(initial, dtype=np.float64).reshape(m, 2), ok, 4, gamma)
        for it in range(1, max_iterations + 1):
            j = work.clusters
            whole = len(j) == m
            a, b, d, r0, r1, c2, _, fine, _ = _gls_system(work.rows, work.owner, work.seg,
                                                          gn.cx if whole else gn.cx.take(j),
                                                          gn.cy if whole else gn.cy.take(j),
                                                          radius, radius_var, huber, edge_factor,
                                                          tukey if it > HUBER_ITERATIONS else 0.0)
            s0, s1, alive = _solve_2x2(a, b, d, r0, r1)
            if fine is not None:
                alive &= fine
            if not gn.step(it, alive, s0, s1, [a, b, d, c2]):
                break
        cx, cy, iterations, converged = gn.cx, gn.cy, gn.iterations, gn.converged
        info, chi2 = gn.last[:3], gn.last[3]
        a, b, d, _, _, c2, z, fine, first = _gls_system(rows, owner, seg, cx, cy, radius, radius_var, huber,
                                                        edge_factor, tukey)
        final = ok if fine is None else ok & fine
        capped = None
        if huber > 0.0:     # the first robust pass's residuals are those of _capped_chi2 without an edge factor
            capped = (_capped_sum(seg, *first) if edge_factor == 1.0 and first is not None
                      else _capped_chi2(points, point_covs, owner, seg, np.column_stack((cx, cy)), radius))
        for k, v in enumerate((a, b, d)):
            info[k][final] = v[final]
        chi2[final] = c2[final]
        cov, good = _inverse_2x2(*info)
        cov[~good] = np.nan
        resid = np.where(final, np.sqrt(seg.sums(z * z) / seg.counts), np.nan)
    centres = np.column_stack((cx, cy))
    centres[~ok] = np.nan
    if capped is not None:
        capped = np.where(final, capped, np.nan)
    return CircleFits(ok, centres, cov, iterations, converged, resid, chi2, seg.counts.copy(), capped)


CHI2_CAP = 3.0
"""Sigmas at which one point's share of a robust fit's chi-square is capped."""


def _capped_chi2(points: np.ndarray, point_covs: np.ndarray, owner: np.ndarray, seg: Segments,
                 centres: np.ndarray, radius: float) -> np.ndarray:
    """The chi-square of a robust fit for the gate: sum of min(u_i^2, CHI2_CAP^2),
    u_i the residual about the cluster's mean residual in noise-model sigmas.
    An edge outlier or two add at most 9 each (the fit gave them no weight),
    while a noise model k times too small still shows: every point adds
    ~min(k^2, 9) where the down-weighted chi2 hides it."""
    diff = points - centres.take(owner, axis=0)
    dist = np.maximum(np.hypot(diff[:, 0], diff[:, 1]), 1e-12)
    z = radius - dist
    w = 1.0 / np.maximum(radial_variances(-diff / dist[:, None], point_covs, dist), Q_FLOOR)
    zbar = seg.sums(w * z) / seg.sums(w)
    return _capped_sum(seg, z - zbar.take(owner), w)


def _capped_sum(seg: Segments, e: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Per cluster sum of min(e_i^2 w_i, CHI2_CAP^2): residuals ``e`` about the mean, weights ``w``."""
    return seg.sums(np.minimum(e ** 2 * w, CHI2_CAP * CHI2_CAP))


def _failed(ok: np.ndarray, seg: Segments) -> CircleFits:
    """A result with no fit yet (NaN), ``ok`` as given."""
    m = seg.size
    return CircleFits(ok, np.full((m, 2), np.nan), np.full((m, 2, 2), np.nan), np.zeros(m, int),
                      np.zeros(m, bool), np.full(m, np.nan), np.full(m, np.nan), seg.counts.copy())


def _scatter(sub: CircleFits, ok: np.ndarray, into: CircleFits) -> CircleFits:
    """The fits of the ``ok`` clusters placed into a full-size result."""
    fields = {}
    for name in ("centres", "covariances", "iterations", "converged", "residual_rms", "chi2"):
        full = getattr(into, name).copy()
        full[ok] = getattr(sub, name)
        fields[name] = full
    if sub.capped_chi2 is not None:
        capped = np.full(len(ok), np.nan)
        capped[ok] = sub.capped_chi2
        fields["capped_chi2"] = capped
    okf = into.ok.copy()
    okf[ok] = sub.ok
    return CircleFits(okf, n_points=into.n_points, **fields)


def fit_circle_gls(points: np.ndarray, point_covs: np.ndarray, radius: float, radius_var: float,
                   origin: np.ndarray | None = None, gamma: float = DEFAULT_GAMMA,
                   max_iterations: int = DEFAULT_MAX_ITERATIONS,
                   initial: np.ndarray | None = None, huber: float = 0.0,
                   edge_factor: float = 1.0, tukey: float = 0.0) -> CircleFit | None:
    """Iterative GLS centre of one cluster (eq. 5-11): :func:`fit_circles_gls`
    on a batch of one (``huber``, ``edge_factor``: its robust form).  Returns
    None when the points cannot determine a centre."""
    points = np.asarray(points, dtype=np.float64)
    if not _usable(points, radius) or point_covs.shape != (points.shape[0], 2, 2):
        return None
    return fit_circles_gls(points, point_covs, np.array([len(points)]), radius, radius_var, origin, gamma,
                           max_iterations, None if initial is None else np.reshape(initial, (1, 2)),
                           huber, edge_factor, tukey).fit(0)


def _ls_terms(dx: np.ndarray, dy: np.ndarray, r2: float, out: np.ndarray) -> np.ndarray:
    """Eq. 12's Gauss-Newton terms per point, in place in ``out`` (n, 5): dx dx, dx dy, dy dy,
    dx f, dy f with f = dx^2 + dy^2 - r^2 (their per-cluster sums give J^T J and J^T f)."""
    np.multiply(dx, dx, out=out[:, 0])
    np.multiply(dx, dy, out=out[:, 1])
    np.multiply(dy, dy, out=out[:, 2])
    f = out[:, 0] + out[:, 2] - r2
    np.multiply(dx, f, out=out[:, 3])
    np.multiply(dy, f, out=out[:, 4])
    return out


def fit_circles_ls(points: np.ndarray, counts: np.ndarray, radius: float, origin: np.ndarray | None = None,
                   gamma: float = DEFAULT_GAMMA, max_iterations: int = DEFAULT_MAX_ITERATIONS) -> CircleFits:
    """Conventional fit with known radius, eq. 12: min sum((||s_i - c||^2 - r^2)^2),
    for a batch of clusters laid end to end.

    Gauss-Newton from eq. 11, clusters frozen as they converge.  The covariance
    is the unweighted Gauss-Newton one scaled by the residual variance (no noise
    model).  ``chi2`` is NaN (no noise model).
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    seg = Segments.of_counts(counts)
    m = seg.size
    ok = _usable_batch(points, seg, radius) if m else np.zeros(0, bool)
    empty = _failed(ok, seg) if not ok.all() else None
    if not ok.any():
        return _failed(ok, seg)
    if not ok.all():
        assert empty is not None   # some cluster is unusable
        keep = ok.repeat(seg.counts)
        return _scatter(fit_circles_ls(points.compress(keep, axis=0), seg.counts[ok], radius, origin, gamma,
                                       max_iterations),
                        ok, empty)
    owner = seg.owner()
    work = _WorkingSet(seg, np.ascontiguousarray(points[:, 0]), np.ascontiguousarray(points[:, 1]))
    r2 = radius * radius
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        gn = _GaussNewton(work, initial_centres(points, seg, radius, origin), ok, 3, gamma)
        cx, cy = gn.cx, gn.cy
        for it in range(1, max_iterations + 1):
            j = work.clusters
            at = work.owner if len(j) == m else j.take(work.owner)
            dx, dy = work.rows[0] - cx.take(at), work.rows[1] - cy.take(at)
            s = work.seg.sums(_ls_terms(dx, dy, r2, np.empty((len(dx), 5)))).T
            a, b, d = 4.0 * s[0], 4.0 * s[1], 4.0 * s[2]     # J^T J with J = -2 diff
            s0, s1, alive = _solve_2x2(a, b, d, 2.0 * s[3], 2.0 * s[4])   # -(J^T J)^-1 J^T f
            if not gn.step(it, alive, s0, s1, [a, b, d]):
                break
        iterations, converged, jtj = gn.iterations, gn.converged, gn.last
        centres = np.column_stack((cx, cy))
        dist = np.hypot(points[:, 0] - cx.take(owner), points[:, 1] - cy.take(owner))
        z = radius - dist
        f = dist * dist - radius * radius
        dof = np.maximum(seg.counts - 2, 1)
        inv, _ = _inverse_2x2(*jtj)
        cov = inv * (seg.sums(f * f) / dof)[:, None, None]
        resid = np.sqrt(seg.sums(z * z) / seg.counts)
    centres[~ok] = np.nan
    return CircleFits(ok, centres, np.where(ok[:, None, None], cov, np.nan), iterations, converged,
                      np.where(ok, resid, np.nan), np.full(m, np.nan), seg.counts.copy())


def fit_circle_ls(points: np.ndarray, radius: float, origin: np.ndarray | None = None,
                  gamma: float = DEFAULT_GAMMA,
                  max_iterations: int = DEFAULT_MAX_ITERATIONS) -> CircleFit | None:
    """Eq. 12 on one cluster: :func:`fit_circles_ls` on a batch of one."""
    points = np.asarray(points, dtype=np.float64)
    if not _usable(points, radius):
        return None
    n = len(points)
    x, y = np.ascontiguousarray(points[:, 0]), np.ascontiguousarray(points[:, 1])
    seg = Segments.of_counts(np.array([n]))
    at = seg.starts
    with np.errstate(invalid="ignore", divide="ignore"):
        cx, cy = initial_centres(points, seg, radius, origin)[0].tolist()
    r2 = radius * radius
    terms = np.empty((n, 5))
    converged, iterations = False, 0
    a = b = d = 0.0
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        for it in range(1, max_iterations + 1):   # fit_circles_ls's Gauss-Newton on one cluster, as scalars
            s = np.add.reduceat(_ls_terms(x - cx, y - cy, r2, terms), at, axis=0)[0].tolist()
            a, b, d = 4.0 * s[0], 4.0 * s[1], 4.0 * s[2]
            det = a * d - b * b
            if det == 0.0:
                return None
            r0, r1 = 2.0 * s[3], 2.0 * s[4]
            s0 = (d * r0 - b * r1) / det
            s1 = (a * r1 - b * r0) / det
            if not (math.isfinite(s0) and math.isfinite(s1)):
                return None
            iterations = it
            cx += s0
            cy += s1
            if math.hypot(s0, s1) < gamma:
                converged = True
                break
        dist = np.hypot(x - cx, y - cy)
        z = radius - dist
        f = dist * dist - r2
        inverse, _ = _inverse_2x2(np.array([a]), np.array([b]), np.array([d]))
        cov = inverse[0] * (float(np.add.reduceat(f * f, at)[0]) / max(n - 2, 1))
        resid = math.sqrt(float(np.add.reduceat(z * z, at)[0]) / n)
    return CircleFit(np.array([cx, cy]), cov, iterations, converged, resid, float("nan"), n)


def fit_centroids(points: np.ndarray, point_covs: np.ndarray | None, counts: np.ndarray) -> CircleFits:
    """Plain centroid of every cluster of a batch (the open-source trackers' leg
    centre), covariance sum(C_i) / n^2 (sample covariance / n without ``point_covs``)."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    seg = Segments.of_counts(counts)
    m = seg.size
    ok = seg.counts >= 1
    if len(points):
        ok &= ~seg.any(~_finite_rows(points))
    centres = np.full((m, 2), np.nan)
    cov = np.full((m, 2, 2), np.nan)
    if ok.any():
        sub = Segments.of_counts(seg.counts[ok])
        rows = ok.repeat(seg.counts)
        pts = points.compress(rows, axis=0)
        n = sub.counts.astype(np.float64)
        mean = sub.sums(pts) / n[:, None]
        centres[ok] = mean
        if point_covs is not None:
            cov[ok] = sub.sums(point_covs.compress(rows, axis=0)) / (n * n)[:, None, None]
        else:
            d = pts - mean.take(sub.owner(), axis=0)
            outer = sub.sums(d[:, :, None] * d[:, None, :])
            cov[ok] = np.where((n > 1)[:, None, None], outer / (np.maximum(n - 1, 1) * n)[:, None, None], 0.0)
    return CircleFits(ok, centres, cov, np.zeros(m, int), ok.copy(), np.full(m, np.nan), np.full(m, np.nan),
                      seg.counts.copy())


def fit_centroid(points: np.ndarray, point_covs: np.ndarray | None = None) -> CircleFit | None:
    """Plain centroid of one cluster: :func:`fit_centroids` on a batch of one."""
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[0] < 1:
        return None
    return fit_centroids(points, point_covs, np.array([len(points)])).fit(0)
