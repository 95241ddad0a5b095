"""Joint GLS calibration of N LiDARs with a cylinder of known radius
(paper section III-C-2, eq. 14-23, generalised from three sensors to N and to
positions seen by any subset of at least two sensors).

State x_c: every cylinder centre c_k in the reference frame and (theta_s, T_s)
of every non-reference sensor s.  Point i of sensor s at position k gives
(eq. 14-19, written with u_i the unit vector from c_k to R(theta_s) s_i + T_s):

    z_i = r - ||R s_i + T - c_k||
        = -u_i^T c_e + u_i^T G(theta) s_i theta_e + u_i^T T_e  -  u_i^T R v_i - r_e

(the paper's eq. 19 carries the sign of the T_e term as +p; the derivative of
its g with respect to T_e is -p).  The noise covariance (eq. 21) is

    Q_c = diag(q_i) + R_r 1 1^T,   q_i = u_i^T R C_i R^T u_i,

diagonal plus the rank one of the common radius error; u_i is taken where
the point's ray meets the circle (``ray_normals``) and the residual's
second-order mean from the ray model (``ray_mean_offsets``), so that neither
depends on the point's own noise (docs/multi_calib.md, "Reported covariance").
Each step solves
eq. 22 without forming Q_c: with D = diag(q), H^T Q_c^-1 H = A - beta g g^T
(A = H^T D^-1 H, g = H^T D^-1 1, beta = R_r / (1 + R_r 1^T D^-1 1), Sherman-
Morrison), A is block-arrow (2x2 per centre, 3x3 per sensor, 2x3 couplings),
and A^-1 is applied by eliminating the centres per position (Schur
complement): O(N_a) to accumulate, O(m N) + O(N^3) to solve.

Range model (beyond the paper).  Real sensors read ranges with a per-sensor
bias and scale error (r_meas = (1 + kappa_s) r + b_s; RPLIDAR/YDLidar units
differ by up to +-10 mm and +-0.2 %).  A biased sensor sees every cylinder
centre shifted along its line of sight by ~b_s, which no rigid pose absorbs
once the positions lie at different bearings from it, so b_s (and kappa_s
where the positions spread in range) are observable.  With a ``RangeModel``
they join the state: the point is corrected to s' = s (r_meas - b) / ((1 + kappa) r_meas)
and its rows of H (minus the residual's derivatives, as for the poses) are
-u^T R v / (1 + kappa) for b and -r' u^T R v / (1 + kappa) for kappa (v the
ray's unit vector, r' the corrected range), with a zero-mean Gaussian prior (sigma_b, sigma_kappa) per sensor that
also holds the parameters where the geometry does not.  The sensor block of A
then holds the poses and these columns together (dense, size 3(N-1) + K).
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from leg_detector.detection.circle_fit import radial_variances
from leg_detector.shared.frames import Pose2D, wrap_angle
from lidar_driver.geometry import ray_circle_distances
from multi_calib.initialisation import Initialisation
from multi_calib.known_length import KnownDistance, LengthEvidence, length_update
from multi_calib.observation import CalibrationError, CylinderObservation

DEFAULT_GAMMA = 1e-4
"""Stop threshold gamma_c on ||x_e|| (Table 3)."""
DEFAULT_RADIUS_VAR = 1e-6
"""R_{r_c,e} (eq. 21): the variance of the error of the given radius, here a
tape measurement, (1 mm)^2.  It is part of the noise model: set it to what the
radius is really known to.  The paper's Table 3 value 0.01 m^2 (10 cm) leaves
r_e free; the free-radius estimate then carries an O(sigma^2) bias of -0.3 to
-0.8 mm (small arcs at 3-4 m), which in the line layout (every position seen
from one side) trades into d12 (-1.3 mm mean over 12 recordings, paper noise)
and made the GLS worse than eq. 12-13.  With a known radius
(R_r = (0.01 mm)^2) the GLS beats eq. 12-13 on every component, both layouts,
both noise models, without the bootstrap."""
RADIUS_PRIOR_SIGMAS = 3.0
"""|r_e| beyond this many sqrt(R_r) is reported as a warning."""
DEFAULT_MAX_ITERATIONS = 50
DEFAULT_RADIUS_TOLERANCE = 0.01
"""Largest accepted |estimated radius error| (m) before the solve is refused."""
DEFAULT_BIAS_RESAMPLES = 16
"""Synthetic re-solves for the bootstrap removal of that r_e bias (0 = none);
needed while R_r leaves r_e to the data (without it, paper noise, line layout,
R_r = (1 mm)^2: NEES 17, d12 biased -1.3 mm).  Skipped when R_r < BOOTSTRAP_MIN_RADIUS_VAR."""
BOOTSTRAP_MIN_RADIUS_VAR = 1e-8
"""Below (0.1 mm)^2 the radius is held by its prior, the bias is gone and the
bootstrap would only add its own scatter."""
Q_FLOOR = 1e-14


@dataclass(frozen=True)
class RangeModel:
    """Which per-sensor range errors the joint GLS estimates, by their prior 1-sigma
    (0 = not estimated): ``bias_sigma`` in m, ``scale_sigma`` dimensionless."""

    bias_sigma: float = 0.0
    scale_sigma: float = 0.0

    def n_columns(self, n_sensors: int) -> int:
        """Model parameters in the state: one per sensor for each estimated term."""
        return n_sensors * (int(self.bias_sigma > 0) + int(self.scale_sigma > 0))

    def prior_precision(self, n_sensors: int, reference: int | None = None) -> np.ndarray:
        """Diagonal prior information of the model parameters (bias block, then scale); the
        ``reference`` sensor's scale is pinned at 0 (:data:`SCALE_PIN`)."""
        out = []
        if self.bias_sigma > 0:
            out.append(np.full(n_sensors, self.bias_sigma ** -2))
        if self.scale_sigma > 0:
            scale = np.full(n_sensors, self.scale_sigma ** -2)
            if reference is not None:
                scale[reference] *= SCALE_PIN
            out.append(scale)
        return np.concatenate(out) if out else np.zeros(0)


SCALE_PIN = 1e6
"""Factor on the reference sensor's scale prior information, which holds it at 0 (sd 1e-3 of
its prior).  A scale error common to every sensor scales the whole scene, cylinder positions
and sensor translations alike: only the cylinder radius (kappa r, 0.2 mm at 0.2 %) would show
it, and that is far below the radius' own bias, so left free it is pulled by that bias
(translation errors of 8 mm with a 0.2 % prior on the triangle).  The scales are therefore
estimated relative to the reference and the common part is set afterwards from the prior
(:func:`common_scale`)."""


NO_RANGE_MODEL = RangeModel()
DEFAULT_RANGE_MODEL = RangeModel(bias_sigma=0.006, scale_sigma=0.00115)
"""Range bias and scale error estimated per sensor, prior sd 6 mm and 0.115 % (units
of one model spread over +-10 mm and +-0.2 %: a uniform spread's sd).  The scales are
relative to the reference; their common part is unobservable and comes from the prior
(:func:`common_scale`), which the reported covariance includes."""


def default_range_model(bias_sigma: float) -> RangeModel:
    """The default range model with the bias prior sd ``bias_sigma`` (m); 0 = the paper's
    pose-only state (no bias, no scale)."""
    return dataclasses.replace(DEFAULT_RANGE_MODEL, bias_sigma=bias_sigma) if bias_sigma > 0 else NO_RANGE_MODEL


@dataclass(frozen=True)
class CalibrationResult:
    """The joint GLS solution: poses, their covariance, the range model, fit statistics."""

    reference: str
    poses: dict[str, Pose2D]
    """Every sensor's (x, y, yaw) in the reference frame."""
    covariance: np.ndarray
    """(3(N-1), 3(N-1)) covariance of (theta_s, T_x, T_y) for ``solved_sensors`` in order."""
    solved_sensors: list[str]
    centres: np.ndarray
    """(m, 2) cylinder centres in the reference frame."""
    positions: list[int]
    iterations: int
    residual_rms: dict[str, float]
    """Per sensor, RMS of r - ||R s_i + T - c_k|| at the solution (m)."""
    chi2: float
    dof: int
    radius_error: float
    """Estimate of the common radius error r_e (true radius - given radius), m."""
    n_points: int
    warnings: list[str] = field(default_factory=list)
    range_bias: dict[str, float] = field(default_factory=dict)
    """Per sensor, the estimated range bias b_s (m; empty when not estimated)."""
    range_bias_sd: dict[str, float] = field(default_factory=dict)
    range_scale: dict[str, float] = field(default_factory=dict)
    """Per sensor, the estimated range scale error kappa_s (empty when not estimated)."""
    range_scale_sd: dict[str, float] = field(default_factory=dict)
    length_report: list[str] = field(default_factory=list)
    """With known distances: the common range scale they give and each distance's residual."""

    def pose_covariance(self, sensor: str) -> np.ndarray:
        """(3, 3) covariance of (x, y, yaw) of ``sensor``; zeros for the reference."""
        if sensor == self.reference:
            return np.zeros((3, 3))
        j = self.solved_sensors.index(sensor)
        block = self.covariance[3 * j:3 * j + 3, 3 * j:3 * j + 3]
        order = [1, 2, 0]  # (theta, Tx, Ty) -> (x, y, yaw)
        return block[np.ix_(order, order)]


@dataclass(frozen=True)
class StackedPoints:
    """All N_a points with their position row and sensor column (-1 = reference)."""

    points: np.ndarray
    covariances: np.ndarray
    position_row: np.ndarray
    sensor_col: np.ndarray
    sensor_of_point: np.ndarray
    """Index into the full sensor list, for residual statistics."""

    @classmethod
    def build(cls, observations: Sequence[CylinderObservation], positions: Sequence[int],
              sensors: Sequence[str], reference: str) -> "StackedPoints":
        """Stack the observations' points in order, with their position row and sensor column."""
        row_of = {k: r for r, k in enumerate(positions)}
        solved = [s for s in sensors if s != reference]
        col_of = {s: j for j, s in enumerate(solved)} | {reference: -1}
        sensor_index = {s: i for i, s in enumerate(sensors)}
        n = [ob.n_points for ob in observations]
        return cls(
            np.concatenate([ob.points for ob in observations]),
            np.concatenate([ob.covariances for ob in observations]),
            np.repeat([row_of[ob.position] for ob in observations], n),
            np.repeat([col_of[ob.sensor] for ob in observations], n),
            np.repeat([sensor_index[ob.sensor] for ob in observations], n))


@dataclass(frozen=True)
class Linearisation:
    """eq. 19-21 at the current state, per point: residual z (with the
    second-order mean of ||p - c|| removed, :func:`radial_mean_offsets`),
    centre row a = -u^T, sensor row b = (u^T G s, u^T), weight 1/q."""

    z: np.ndarray
    a: np.ndarray
    b: np.ndarray
    w: np.ndarray
    model: np.ndarray | None = None
    """(n, K) derivatives by the range-model parameters (bias block, then scale), or None."""


def corrected_points(pts: StackedPoints, biases: np.ndarray, scales: np.ndarray) -> np.ndarray:
    """Points with each sensor's range bias and scale error removed:
    s' = s (r - b) / ((1 + kappa) r)."""
    if not (biases.any() or scales.any()):
        return pts.points
    i = pts.sensor_of_point
    r = np.hypot(pts.points[:, 0], pts.points[:, 1])
    return pts.points * ((r - biases[i]) / ((1.0 + scales[i]) * r))[:, None]


def model_rows(pts: StackedPoints, rp: np.ndarray, u: np.ndarray, scales: np.ndarray, model: RangeModel,
               n_sensors: int) -> np.ndarray | None:
    """(n, K) derivatives of the residuals by the range-model parameters."""
    k = model.n_columns(n_sensors)
    if k == 0:
        return None
    r = np.hypot(rp[:, 0], rp[:, 1])
    i = pts.sensor_of_point
    # H is minus the residual's derivative (z = H x_e at x + x_e): -dz/db = -u^T R v / (1 + kappa)
    u_rv = -np.einsum("ni,ni->n", u, rp) / (r * (1.0 + scales[i]))
    rows = np.zeros((pts.points.shape[0], k))
    at, n = np.arange(rows.shape[0]), 0
    if model.bias_sigma > 0:
        rows[at, i] = u_rv
        n = n_sensors
    if model.scale_sigma > 0:
        rows[at, n + i] = u_rv * r
    return rows


def linearise(pts: StackedPoints, centres: np.ndarray, thetas: np.ndarray, translations: np.ndarray,
              radius: float, ray_normal: bool = True, model: RangeModel = NO_RANGE_MODEL,
              biases: np.ndarray | None = None, scales: np.ndarray | None = None,
              n_sensors: int = 0) -> Linearisation:
    """eq. 19-21 at the state.  The unit vector u_i (the row of H_c and the
    projection of C_i into q_i) is taken where the point's RAY meets the circle
    (:func:`ray_normals`), not from the noisy point itself (``ray_normal=False``,
    eq. 19 as written): the latter rotates with the point's own range noise
    (by e sin(psi) / r), so the weight 1/q_i and the row u_i correlate with the
    residual and the converged GLS carries an O(sigma^2) bias, ~1 sd of the
    yaw and x of the triangle's lidar2 under the paper's noise (NEES 8.8)."""
    col = pts.sensor_col
    theta = np.where(col >= 0, thetas[col], 0.0)
    trans = np.where((col >= 0)[:, None], translations[col], 0.0)
    cos, sin = np.cos(theta), np.sin(theta)
    n_all = max(n_sensors, int(pts.sensor_of_point.max(initial=-1)) + 1)
    biases = np.zeros(n_all) if biases is None else biases
    scales = np.zeros(n_all) if scales is None else scales
    p = corrected_points(pts, biases, scales)
    rp = np.column_stack((cos * p[:, 0] - sin * p[:, 1], sin * p[:, 0] + cos * p[:, 1]))
    diff = rp + trans - centres[pts.position_row]
    dist = np.hypot(diff[:, 0], diff[:, 1])
    if np.any(dist == 0.0):
        raise CalibrationError("a cylinder point coincides with its centre estimate; the data are not "
                               "the arc of a cylinder")
    u = ray_normals(rp, diff, radius) if ray_normal else diff / dist[:, None]
    rtu = np.column_stack((cos * u[:, 0] + sin * u[:, 1], -sin * u[:, 0] + cos * u[:, 1]))  # R^T u
    q = radial_variances(rtu, pts.covariances, dist)
    g_theta = u[:, 1] * rp[:, 0] - u[:, 0] * rp[:, 1]   # u^T J R s
    b = np.column_stack((g_theta, u))
    b[col < 0] = 0.0
    if ray_normal:
        cos_psi = -np.einsum("ni,ni->n", rp, u) / np.hypot(rp[:, 0], rp[:, 1])
        offsets = ray_mean_offsets(p, pts.covariances, cos_psi, radius)
    else:
        offsets = radial_mean_offsets(rtu, pts.covariances, dist)
    z = radius - (dist - offsets)
    return Linearisation(z, -u, b, 1.0 / np.maximum(q, Q_FLOOR), model_rows(pts, rp, u, scales, model, n_all))


def ray_normals(rays: np.ndarray, diff: np.ndarray, radius: float) -> np.ndarray:
    """Unit normal of the circle (centre c, ``radius``) where each point's ray
    meets it: a function of the bearing and the state only, not of the point's
    own range noise.  ``rays`` = R s (sensor origin to point, reference frame),
    ``diff`` = R s + T - c.  A ray that misses the circle gets the normal at its
    closest approach (grazing, continuous with the hits)."""
    v = rays / np.hypot(rays[:, 0], rays[:, 1])[:, None]
    oc = diff - rays                                   # sensor origin - centre
    half_b = np.einsum("ni,ni->n", v, oc)
    disc = half_b * half_b - (np.einsum("ni,ni->n", oc, oc) - radius * radius)
    foot = oc + (-half_b - np.sqrt(np.maximum(disc, 0.0)))[:, None] * v
    return foot / np.hypot(foot[:, 0], foot[:, 1])[:, None]


def radial_mean_offsets(normals: np.ndarray, point_covs: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """E[||p_i - c||] - r to second order: noise across the normal n_i moves a
    point along the circle and lengthens its distance by e^2 / (2 d), mean
    (across variance) / (2 d), the mean of the term whose variance
    ``radial_variances`` adds.  Under harsh angle noise (7 mm across at 4 m) it
    is 0.25 mm on a 0.1 m cylinder, the size of the calibration error itself;
    left in, it biases r_e and the translations along the lines of sight."""
    across = np.trace(point_covs, axis1=1, axis2=2) - np.einsum("ni,nij,nj->n", normals, point_covs, normals)
    return 0.5 * np.maximum(across, 0.0) / dist


def ray_mean_offsets(points: np.ndarray, point_covs: np.ndarray, cos_psi: np.ndarray, radius: float
                     ) -> np.ndarray:
    """E[||p_i - c||] - r to second order for the measurement as the sensor makes
    it: the beam leaves at bearing + dphi, hits the circle at range t(phi + dphi)
    and the range plus dd is reported along the nominal bearing (eq. 1-3), so
    the error delta = t' dphi + t'' dphi^2 / 2 + dd lies along the ray, and
    ||p - c|| = r - cos(psi) delta + sin^2(psi) delta^2 / (2 r) (psi: incidence
    angle).  For a circle t' = t tan(psi) and
    t'' = t (t + s) / s + p^2 t / s^2 + p^2 t (t + s) / s^3 (s = r cos psi,
    p = r sin psi): the tilted beam meets the curved surface further away.
    Per point, R_d^2 and R_phi^2 are read back from the eq. 4 covariance along
    and across the ray.  Beyond the incidence where 3 sd of the beam's tilt
    (3 t R_phi) reaches the remaining chord half-width s the expansion fails;
    cos(psi) is held at that limit there."""
    t = np.hypot(points[:, 0], points[:, 1])
    v = points / t[:, None]
    w = np.column_stack((-v[:, 1], v[:, 0]))
    var_d = np.einsum("ni,nij,nj->n", v, point_covs, v)
    var_a = np.einsum("ni,nij,nj->n", w, point_covs, w) / (t * t)
    cos_min = np.minimum(1.0, 3.0 * t * np.sqrt(np.maximum(var_a, 0.0)) / radius)
    c = np.clip(cos_psi, np.maximum(cos_min, 1e-6), 1.0)
    sin2 = 1.0 - c * c
    chord, p2 = radius * c, radius * radius * sin2
    t1_sq = t * t * sin2 / (c * c)
    t2 = t * (t + chord) / chord + p2 * t / chord ** 2 + p2 * t * (t + chord) / chord ** 3
    return sin2 * (var_d + t1_sq * var_a) / (2.0 * radius) - 0.5 * c * t2 * var_a


def _sum_by(index: np.ndarray, values: np.ndarray, size: int) -> np.ndarray:
    """Row sums of ``values`` (n, ...) grouped by ``index``: (size, ...)."""
    flat = values.reshape(values.shape[0], -1)
    out = np.stack([np.bincount(index, weights=flat[:, j], minlength=size) for j in range(flat.shape[1])],
                   axis=1)
    return out.reshape((size,) + values.shape[1:])


@dataclass(frozen=True)
class BlockArrow:
    """A = H^T D^-1 H in blocks: U (m, 2, 2) centres, V (P, P) sensor parameters
    (the poses' 3x3 blocks on the diagonal, then the range model), W (m, 2, P)
    couplings; P = 3(N-1) + K."""

    u: np.ndarray
    v: np.ndarray
    w: np.ndarray

    @classmethod
    def accumulate(cls, lin: Linearisation, pts: StackedPoints, m: int, ns: int,
                   prior_precision: np.ndarray | None = None) -> "BlockArrow":
        """Sum the per-point outer products by position and sensor (O(N_a))."""
        wa = lin.a * lin.w[:, None]
        u = _sum_by(pts.position_row, wa[:, :, None] * lin.a[:, None, :], m)
        on = pts.sensor_col >= 0
        col = pts.sensor_col[on]
        wb = lin.b[on] * lin.w[on, None]
        v_blocks = _sum_by(col, wb[:, :, None] * lin.b[on][:, None, :], ns)
        pair = pts.position_row[on] * ns + col
        w_blocks = _sum_by(pair, wa[on][:, :, None] * lin.b[on][:, None, :], m * ns).reshape(m, ns, 2, 3)
        k = 0 if lin.model is None else lin.model.shape[1]
        v = np.zeros((3 * ns + k, 3 * ns + k))
        for j in range(ns):
            v[3 * j:3 * j + 3, 3 * j:3 * j + 3] = v_blocks[j]
        w = np.zeros((m, 2, 3 * ns + k))
        w[:, :, :3 * ns] = w_blocks.transpose(0, 2, 1, 3).reshape(m, 2, 3 * ns)
        if lin.model is not None:
            g = lin.model
            wg = g * lin.w[:, None]
            v[3 * ns:, 3 * ns:] = wg.T @ g
            cross = _sum_by(col, wb[:, :, None] * g[on][:, None, :], ns)          # (ns, 3, K)
            v[:3 * ns, 3 * ns:] = cross.reshape(3 * ns, k)
            v[3 * ns:, :3 * ns] = v[:3 * ns, 3 * ns:].T
            w[:, :, 3 * ns:] = _sum_by(pts.position_row, wa[:, :, None] * g[:, None, :], m)
            if prior_precision is not None:
                v[3 * ns:, 3 * ns:] += np.diag(prior_precision)
        return cls(u, v, w)

    def factor(self) -> "SchurFactor":
        """Eliminate the centres: the Schur complement on the sensor parameters."""
        try:
            u_inv = np.linalg.inv(self.u)
        except np.linalg.LinAlgError as exc:
            raise CalibrationError("a cylinder position does not determine its centre (its points are "
                                   "degenerate)") from exc
        schur = self.v - np.einsum("kia,kij,kjb->ab", self.w, u_inv, self.w)
        return SchurFactor(u_inv, self.w, schur)


@dataclass(frozen=True)
class SchurFactor:
    """A factored by eliminating the centres per position."""

    u_inv: np.ndarray
    wf: np.ndarray
    schur: np.ndarray

    def solve(self, rhs_c: np.ndarray, rhs_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A^-1 applied to (rhs_c (m, 2), rhs_s (P,)) by eliminating the centres."""
        uc = np.einsum("kij,kj->ki", self.u_inv, rhs_c)
        reduced = rhs_s - np.einsum("kia,ki->a", self.wf, uc)
        x_s = np.linalg.solve(self.schur, reduced) if reduced.size else reduced
        x_c = uc - np.einsum("kij,kja,a->ki", self.u_inv, self.wf, x_s)
        return x_c, x_s

    def sensor_block_inverse(self) -> np.ndarray:
        """The sensor parameters' block of A^-1."""
        return np.linalg.inv(self.schur) if self.schur.size else self.schur


@dataclass(frozen=True)
class GlsStep:
    """One eq. 22 step: centre and sensor-parameter updates, covariance, chi^2, r_e."""

    x_c: np.ndarray
    x_s: np.ndarray
    covariance: np.ndarray
    chi2: float
    radius_error: float
    apply_inverse: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]] | None = None
    """(h_c (m, 2), h_s (P,)) -> (H^T Q_c^-1 H)^-1 h, centres and sensor parameters: the
    covariance of the state with any linear function h^T x of it (known_length)."""


def gls_step(lin: Linearisation, pts: StackedPoints, m: int, ns: int, radius_var: float,
             prior_precision: np.ndarray | None = None, model_state: np.ndarray | None = None) -> GlsStep:
    """eq. 22 with Q_c^-1 = D^-1 - beta D^-1 1 1^T D^-1 (Sherman-Morrison), in O(N_a).

    With a range model, its parameters' zero-mean prior (information
    ``prior_precision`` at the current values ``model_state``) is a
    pseudo-observation independent of the radius error."""
    factor = BlockArrow.accumulate(lin, pts, m, ns, prior_precision).factor()
    on = pts.sensor_col >= 0
    wz = lin.w * lin.z
    g_c = _sum_by(pts.position_row, lin.a * lin.w[:, None], m)
    g_s = _sum_by(pts.sensor_col[on], lin.b[on] * lin.w[on, None], ns).ravel()
    b_c = _sum_by(pts.position_row, lin.a * wz[:, None], m)
    b_s = _sum_by(pts.sensor_col[on], lin.b[on] * wz[on, None], ns).ravel()
    prior_b = np.zeros(0)
    if lin.model is not None:
        g_s = np.concatenate([g_s, lin.w @ lin.model])
        prior_b = np.zeros(lin.model.shape[1]) if prior_precision is None or model_state is None else \
            -prior_precision * model_state
        b_s = np.concatenate([b_s, wz @ lin.model])
    sum_w, sum_wz = float(lin.w.sum()), float(wz.sum())
    beta = radius_var / (1.0 + radius_var * sum_w)
    # (A - beta g g^T) x = b - beta g sum_wz (+ the prior's pull on the range model)
    rhs_s = b_s - beta * g_s * sum_wz
    if prior_b.size:
        rhs_s[3 * ns:] += prior_b
    y_c, y_s = factor.solve(b_c - beta * g_c * sum_wz, rhs_s)
    k_c, k_s = factor.solve(g_c, g_s)
    g_dot_k = float(np.sum(g_c * k_c) + g_s @ k_s)
    g_dot_y = float(np.sum(g_c * y_c) + g_s @ y_s)
    scale = beta / (1.0 - beta * g_dot_k)
    x_c = y_c + scale * g_dot_y * k_c
    x_s = y_s + scale * g_dot_y * k_s
    covariance = factor.sensor_block_inverse() + scale * np.outer(k_s, k_s)

    def apply_inverse(h_c: np.ndarray, h_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        u_c, u_s = factor.solve(h_c, h_s)
        g_dot_u = float(np.sum(g_c * u_c) + g_s @ u_s)
        return u_c + scale * g_dot_u * k_c, u_s + scale * g_dot_u * k_s
    # residual after the step, its chi^2 and the BLUE of r_e = -R_r 1^T Q^-1 eps
    col = pts.sensor_col
    eps = lin.z - np.einsum("ni,ni->n", lin.a, x_c[pts.position_row])
    eps[on] -= np.einsum("ni,ni->n", lin.b[on], x_s[:3 * ns].reshape(ns, 3)[col[on]])
    if lin.model is not None:
        eps -= lin.model @ x_s[3 * ns:]
    we = lin.w * eps
    s_we = float(we.sum())
    chi2 = float(eps @ we - beta * s_we * s_we)
    if prior_b.size and prior_precision is not None and model_state is not None:
        after = model_state + x_s[3 * ns:]
        chi2 += float(np.sum(prior_precision * after * after))
    q_inv_1_dot_eps = s_we - beta * sum_w * s_we
    return GlsStep(x_c, x_s, covariance, chi2, -radius_var * q_inv_1_dot_eps, apply_inverse)


@dataclass(frozen=True)
class Extrinsics:
    """The iterated part of the state: centres (m, 2), theta (N-1,), T (N-1, 2),
    and every sensor's range bias (N,) and scale error (N,) (zeros when not estimated)."""

    centres: np.ndarray
    thetas: np.ndarray
    translations: np.ndarray
    biases: np.ndarray = field(default_factory=lambda: np.zeros(0))
    scales: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def model_vector(self, model: RangeModel) -> np.ndarray:
        """The estimated range-model parameters in state order (bias block, then scale)."""
        parts = ([self.biases] if model.bias_sigma > 0 else []) + ([self.scales] if model.scale_sigma > 0 else [])
        return np.concatenate(parts) if parts else np.zeros(0)

    def moved(self, step: GlsStep, model: RangeModel = NO_RANGE_MODEL) -> "Extrinsics":
        """The state plus ``step``."""
        ns = self.thetas.shape[0]
        xs = step.x_s[:3 * ns].reshape(-1, 3)
        rest, biases, scales = step.x_s[3 * ns:], self.biases, self.scales
        if model.bias_sigma > 0:
            biases, rest = biases + rest[:biases.size], rest[biases.size:]
        if model.scale_sigma > 0:
            scales = scales + rest[:scales.size]
        return Extrinsics(self.centres + step.x_c, self.thetas + xs[:, 0], self.translations + xs[:, 1:],
                          biases, scales)

    def minus(self, other: "Extrinsics") -> "Extrinsics":
        """Component-wise difference."""
        return Extrinsics(self.centres - other.centres, self.thetas - other.thetas,
                          self.translations - other.translations, self.biases - other.biases,
                          self.scales - other.scales)

    @staticmethod
    def mean(states: Sequence["Extrinsics"]) -> "Extrinsics":
        """Component-wise mean."""
        return Extrinsics(*(np.mean([getattr(x, f) for x in states], axis=0)
                            for f in ("centres", "thetas", "translations", "biases", "scales")))


def _step_norm(step: GlsStep) -> float:
    return float(np.sqrt(np.sum(step.x_c ** 2) + np.sum(step.x_s ** 2)))


DEFAULT_HUBER = 2.0
"""Huber k of the joint GLS's robust weights, in sigmas of each point's own noise
(q_i): real scans carry edge artefacts (mixed pixels, samples copied past the
silhouette by angle-compensating drivers) a few mm off the circle, far beyond
the paper's noise, and the GLS weights them as precise.  0 = the paper's GLS."""
MISS_SIGMAS = 3.0
"""A point whose ray passes farther than this many bearing sigmas (plus 1 mm) outside the
current circle cannot be a return from it (a copied or mixed sample): weight 0."""


def robust_weights(lin: Linearisation, huber: float) -> Linearisation:
    """IRLS weights of the Huber M-estimator on the residuals normalised by their
    noise (z_i / sqrt(q_i)): 1 inside +-k, k / |r| beyond."""
    if huber <= 0:
        return lin
    r = np.abs(lin.z) * np.sqrt(lin.w)
    return dataclasses.replace(lin, w=lin.w * np.minimum(1.0, huber / np.maximum(r, 1e-300)))


def centres_in_sensor_frames(pts: StackedPoints, state: Extrinsics) -> np.ndarray:
    """(n, 2) the centre of each point's position in its own sensor's frame: R^T (c_k - T)."""
    col = pts.sensor_col
    theta = np.where(col >= 0, state.thetas[col], 0.0)
    trans = np.where((col >= 0)[:, None], state.translations[col], 0.0)
    rel = state.centres[pts.position_row] - trans
    cos, sin = np.cos(theta), np.sin(theta)
    return np.column_stack((cos * rel[:, 0] + sin * rel[:, 1], -sin * rel[:, 0] + cos * rel[:, 1]))


def missed_rays(pts: StackedPoints, state: Extrinsics, radius: float) -> np.ndarray:
    """(n,) bool: the point's ray misses the state's circle by more than MISS_SIGMAS bearing sigmas."""
    local = centres_in_sensor_frames(pts, state)
    p = pts.points
    rng = np.hypot(p[:, 0], p[:, 1])
    v = p / rng[:, None]
    across = np.abs(v[:, 0] * local[:, 1] - v[:, 1] * local[:, 0])        # ray to centre distance
    w = np.column_stack((-v[:, 1], v[:, 0]))
    sd_across = np.sqrt(np.maximum(np.einsum("ni,nij,nj->n", w, pts.covariances, w), 0.0))  # r * sigma_phi
    return across - radius > MISS_SIGMAS * sd_across + 1e-3


def _linearise_state(pts: StackedPoints, state: Extrinsics, radius: float, ray_normal: bool,
                     model: RangeModel, huber: float = 0.0) -> Linearisation:
    lin = linearise(pts, state.centres, state.thetas, state.translations, radius, ray_normal, model,
                    state.biases, state.scales, state.biases.size)
    if huber > 0:
        lin = robust_weights(lin, huber)
        miss = missed_rays(pts, state, radius)
        if miss.any():
            lin = dataclasses.replace(lin, w=np.where(miss, 0.0, lin.w))
    return lin


def reference_index(pts: StackedPoints) -> int | None:
    """Index (into the full sensor list) of the reference sensor, None if it has no points."""
    ref = pts.sensor_of_point[pts.sensor_col < 0]
    return int(ref[0]) if ref.size else None


def _state_step(pts: StackedPoints, state: Extrinsics, radius: float, radius_var: float, ray_normal: bool,
                model: RangeModel, huber: float = 0.0) -> tuple[Linearisation, GlsStep]:
    lin = _linearise_state(pts, state, radius, ray_normal, model, huber)
    m, ns = state.centres.shape[0], state.thetas.shape[0]
    step = gls_step(lin, pts, m, ns, radius_var, model.prior_precision(state.biases.size, reference_index(pts)),
                    state.model_vector(model))
    return lin, step


def iterate_gls(pts: StackedPoints, start: Extrinsics, radius: float, radius_var: float, gamma: float,
                max_iterations: int, ray_normal: bool = True, model: RangeModel = NO_RANGE_MODEL,
                huber: float = 0.0) -> tuple[Extrinsics, int]:
    """eq. 22-23 from ``start`` until ||x_e|| < gamma_c.

    With ray normals the normal depends on the state, which eq. 20's H leaves out;
    where many rays graze the cylinder (a position seen from 2 m, a tape error that
    moves the edge rays off the fitted circle) the full step can overshoot and
    oscillate with a growing amplitude.  A step that reverses the previous one
    without halving it is then damped (halved again each time, down to 1/16); the
    fixed point, where the full step is zero, is unchanged."""
    state, step, previous, damping = start, None, None, 1.0
    for iteration in range(1, max_iterations + 1):
        _, step = _state_step(pts, state, radius, radius_var, ray_normal, model, huber)
        if not (np.all(np.isfinite(step.x_c)) and np.all(np.isfinite(step.x_s))):
            raise CalibrationError("the joint GLS step is not finite: the geometry does not determine "
                                   "the extrinsics (add positions seen by several sensors)")
        flat = np.concatenate([step.x_c.ravel(), step.x_s])
        if previous is not None and flat @ previous < 0 and np.linalg.norm(flat) > 0.5 * np.linalg.norm(previous):
            damping = max(0.5 * damping, 1.0 / 16)
        previous = flat * damping
        state = state.moved(GlsStep(step.x_c * damping, step.x_s * damping, step.covariance, step.chi2,
                                    step.radius_error), model)
        if _step_norm(step) < gamma:
            return state, iteration
    assert step is not None
    raise CalibrationError(f"the joint GLS did not converge in {max_iterations} iterations "
                           f"(last ||x_e|| = {_step_norm(step):.3g} > gamma_c = {gamma}); "
                           "check that every detection is the cylinder")


def resample_points(pts: StackedPoints, state: Extrinsics, radius: float, rng: np.random.Generator
                    ) -> StackedPoints:
    """A synthetic capture at ``state`` with the cylinder ``radius``: every point's
    ray (its bearing) cast onto the fitted circle (the simulator's ray caster),
    read through the state's range model, plus noise drawn from the point's own
    covariance (eq. 4); rays that miss the fitted circle are dropped."""
    col = pts.sensor_col
    local = centres_in_sensor_frames(pts, state)
    bearing = np.arctan2(pts.points[:, 1], pts.points[:, 0])
    rays = np.column_stack((np.cos(bearing), np.sin(bearing)))
    ranges = ray_circle_distances(np.zeros_like(rays), rays, local[:, None, :], np.array([radius]))[:, 0]
    if state.biases.size and (state.biases.any() or state.scales.any()):
        i = pts.sensor_of_point
        ranges = (1.0 + state.scales[i]) * ranges + state.biases[i]
    hit = np.isfinite(ranges)
    vals, vecs = np.linalg.eigh(pts.covariances[hit])
    noise = np.einsum("nij,nj->ni", vecs, np.sqrt(np.maximum(vals, 0.0)) * rng.standard_normal(vals.shape))
    return StackedPoints(ranges[hit, None] * rays[hit] + noise, pts.covariances[hit], pts.position_row[hit],
                         col[hit], pts.sensor_of_point[hit])


def bootstrap_bias(pts: StackedPoints, state: Extrinsics, radius: float, radius_error: float,
                   radius_var: float, gamma: float, max_iterations: int, resamples: int,
                   seed: int = 0, ray_normal: bool = True, model: RangeModel = NO_RANGE_MODEL,
                   huber: float = 0.0) -> tuple[Extrinsics, float]:
    """Parametric-bootstrap estimate of the estimator's second-order bias
    (E[x_hat] - x at x = the estimate), for the state and for r_e.

    The joint GLS with the radius error free is biased at O(sigma^2): a
    free-radius circle fit of a one-sided arc has a radius bias of about
    -0.3 mm at 4 m with k_d = 0.001 (it scales with sigma^2 and with no choice of
    weights), and where every position is seen from one side (line layout) r_e
    trades against the sensor translations.  Re-solving ``resamples`` synthetic
    captures drawn at the estimate measures that bias directly."""
    rng = np.random.default_rng(seed)
    states, errors = [], []
    for _ in range(resamples):
        synth = resample_points(pts, state, radius + radius_error, rng)
        est, _ = iterate_gls(synth, state, radius, radius_var, gamma, max_iterations, ray_normal, model, huber)
        errors.append(_state_step(synth, est, radius, radius_var, ray_normal, model, huber)[1].radius_error)
        states.append(est)
    return Extrinsics.mean(states).minus(state), float(np.mean(errors)) - radius_error


def length_evidence(known: Sequence[KnownDistance], positions: list[int], state: Extrinsics, final: GlsStep,
                    inflation: float = 1.0) -> LengthEvidence:
    """The known distances as the solved scene shows them, with their covariances from the
    final step's information (``inflation``: the bootstrap's factor on the covariance);
    CalibrationError naming a distance whose positions were not captured."""
    assert final.apply_inverse is not None
    m = state.centres.shape[0]
    solved, rows = [], []
    for k in known:
        missing = [i for i in (k.first, k.second) if i not in positions]
        if missing:
            raise CalibrationError(f"known distance {k.first}:{k.second}: position {missing[0]} was not captured "
                                   f"(captured: {', '.join(map(str, positions))})")
        i, j = positions.index(k.first), positions.index(k.second)
        diff = state.centres[i] - state.centres[j]
        d = float(np.hypot(*diff))
        h = np.zeros((m, 2))
        h[i], h[j] = diff / d, -diff / d
        solved.append(d)
        rows.append(h)
    size = final.covariance.shape[0]
    applied = [final.apply_inverse(h, np.zeros(size)) for h in rows]
    cross = np.column_stack([u_s for _, u_s in applied]) * inflation
    among = np.array([[float(np.sum(h * u_c)) for u_c, _ in applied] for h in rows]) * inflation
    return LengthEvidence(np.array(solved), np.array([k.length for k in known]), np.array([k.sd for k in known]),
                          cross, 0.5 * (among + among.T))


def common_scale(state: Extrinsics, covariance: np.ndarray, ns: int, model: RangeModel,
                 lengths: LengthEvidence | None = None) -> tuple[Extrinsics, np.ndarray, tuple[float, float]]:
    """The state and its covariance with the scale common to all sensors restored, and
    that scale kappa_ref with its sd.

    The solve holds the reference's scale at 0, so its scene is (1 + kappa_ref) times the true
    one and the other scales are rho_s = kappa_s - kappa_ref.  With independent zero-mean priors
    (sd sigma) on every kappa_s, the posterior of kappa_ref given rho is normal with mean
    -mean(rho) (the mean over all N sensors, rho_ref = 0) and variance sigma^2 / N:
    kappa_ref = a^T x + eta, a = -1/N on the scales, eta ~ N(0, sigma^2 / N).  Measured
    distances between positions (``lengths``) update (x, kappa_ref) (known_length.length_update).
    The centres and translations are then multiplied by 1 - kappa_ref, the scales shifted by
    +kappa_ref, and the covariance propagated through that map: P = J P_(x, kappa) J^T."""
    n = state.scales.size
    if model.scale_sigma <= 0 or n == 0:
        if lengths is not None:
            raise CalibrationError("a known distance needs the range scale in the state (range_model "
                                   "with scale_sigma > 0)")
        return state, covariance, (0.0, 0.0)
    first = 3 * ns + (n if model.bias_sigma > 0 else 0)
    size = covariance.shape[0]
    a = np.zeros(size)
    a[first:first + n] = -1.0 / n
    mean = np.concatenate([np.zeros(size), [a[first:first + n] @ state.scales]])
    joint = np.zeros((size + 1, size + 1))
    joint[:size, :size] = covariance
    joint[:size, size] = joint[size, :size] = covariance @ a
    joint[size, size] = a @ covariance @ a + model.scale_sigma ** 2 / n
    if lengths is not None:
        mean, joint = length_update(mean, joint, a, lengths)
    kappa = float(mean[size])
    moved = state.moved(GlsStep(np.zeros_like(state.centres), mean[:size], covariance, 0.0, 0.0), model)
    jac = np.zeros((size, size + 1))
    jac[:, :size] = np.eye(size)
    for j in range(ns):
        for c in (1, 2):
            i = 3 * j + c
            jac[i, i] = 1.0 - kappa
            jac[i, size] = -moved.translations[j, c - 1]
    jac[first:first + n, size] = 1.0
    cov = jac @ joint @ jac.T
    return (Extrinsics(moved.centres * (1.0 - kappa), moved.thetas, moved.translations * (1.0 - kappa),
                       moved.biases, moved.scales + kappa), cov, (kappa, math.sqrt(max(float(joint[size, size]), 0.0))))


def _model_report(sensors: Sequence[str], state: Extrinsics, covariance: np.ndarray, ns: int,
                  model: RangeModel) -> tuple[dict[str, float], dict[str, float], dict[str, float], dict[str, float]]:
    """Per-sensor range bias and scale with their 1-sigma (empty where not estimated)."""
    sd = np.sqrt(np.maximum(np.diag(covariance)[3 * ns:], 0.0))
    bias, bias_sd, scale, scale_sd = {}, {}, {}, {}
    n = len(sensors)
    if model.bias_sigma > 0:
        bias = {s: float(state.biases[i]) for i, s in enumerate(sensors)}
        bias_sd = {s: float(sd[i]) for i, s in enumerate(sensors)}
        sd = sd[n:]
    if model.scale_sigma > 0:
        scale = {s: float(state.scales[i]) for i, s in enumerate(sensors)}
        scale_sd = {s: float(sd[i]) for i, s in enumerate(sensors)}
    return bias, bias_sd, scale, scale_sd


def solve_extrinsics(observations: Sequence[CylinderObservation], init: Initialisation,
                     sensors: Sequence[str], reference: str, radius: float,
                     radius_var: float = DEFAULT_RADIUS_VAR, gamma: float = DEFAULT_GAMMA,
                     max_iterations: int = DEFAULT_MAX_ITERATIONS,
                     radius_tolerance: float = DEFAULT_RADIUS_TOLERANCE,
                     bias_resamples: int = DEFAULT_BIAS_RESAMPLES, ray_normal: bool = True,
                     model: RangeModel = NO_RANGE_MODEL, huber: float = 0.0,
                     known: Sequence[KnownDistance] = ()) -> CalibrationResult:
    """Iterate eq. 22-23 from ``init`` until ||x_e|| < gamma; optionally
    (``bias_resamples`` > 0) remove a bootstrap estimate of the remaining bias
    (:func:`bootstrap_bias`; the covariance then grows by 1 / bias_resamples for
    the bootstrap's own scatter).  ``model`` adds each sensor's range bias
    and/or scale error to the state (module docstring); ``huber`` > 0 makes it an
    M-estimator (:func:`robust_weights`, rays that miss the circle weighted 0).  Raises
    CalibrationError on non-convergence or a radius far from ``radius``.
    ``ray_normal=False`` is eq. 19 as written (normals from the noisy points;
    biased, see :func:`linearise`), kept for the benchmark's before/after.  ``known``:
    measured distances between positions, which fix the range scale common to all
    sensors (:mod:`multi_calib.known_length`)."""
    solved = [s for s in sensors if s != reference]
    ns, m, n_all = len(solved), len(init.positions), len(sensors)
    pts = StackedPoints.build(observations, init.positions, sensors, reference)
    start = Extrinsics(init.centres.copy(), np.array([init.poses[s].yaw for s in solved]),
                       np.array([init.poses[s].translation for s in solved]).reshape(ns, 2),
                       np.zeros(n_all), np.zeros(n_all))
    state, iteration = iterate_gls(pts, start, radius, radius_var, gamma, max_iterations, ray_normal, model, huber)
    lin, final = _state_step(pts, state, radius, radius_var, ray_normal, model, huber)
    radius_error, full_covariance = final.radius_error, final.covariance
    if abs(radius_error) > radius_tolerance:
        raise CalibrationError(
            f"the detected cylinder radius {radius + radius_error:.4f} m is far from the given "
            f"cylinder_radius {radius:.4f} m (difference {radius_error * 1000:.1f} mm > "
            f"{radius_tolerance * 1000:.1f} mm); measure the cylinder and set cylinder_radius")
    inflation = 1.0     # the bootstrap's own scatter on the covariance
    if bias_resamples > 0 and radius_var >= BOOTSTRAP_MIN_RADIUS_VAR:
        bias, radius_bias = bootstrap_bias(pts, state, radius, radius_error, radius_var, gamma,
                                           max_iterations, bias_resamples, ray_normal=ray_normal, model=model,
                                           huber=huber)
        state, radius_error = state.minus(bias), radius_error - radius_bias
        inflation = 1.0 + 1.0 / bias_resamples
        full_covariance = full_covariance * inflation
    lengths = length_evidence(known, list(init.positions), state, final, inflation) if known else None
    state, full_covariance, (kappa, kappa_sd) = common_scale(state, full_covariance, ns, model, lengths)
    warnings = []
    length_lines = [] if lengths is None else [
        f"common range scale from {len(known)} known distance(s): {kappa * 100:+.3f} % (1-sigma "
        f"{kappa_sd * 100:.3f} %)"] + [
        f"  positions {k.first}-{k.second}: given {k.length:.4f} m, solved {d * (1.0 - kappa):.4f} m "
        f"({(d * (1.0 - kappa) - k.length) * 1000:+.1f} mm)" for k, d in zip(known, lengths.solved)]
    if abs(radius_error) > RADIUS_PRIOR_SIGMAS * np.sqrt(radius_var):
        warnings.append(f"the radius error estimate {radius_error * 1000:+.2f} mm is more than "
                        f"{RADIUS_PRIOR_SIGMAS:g} sigma of cylinder_radius_var ({np.sqrt(radius_var) * 1000:.2f} mm): "
                        "measure the cylinder again, or raise cylinder_radius_var and solve again")
    residual_rms = {}
    for i, s in enumerate(sensors):
        zs = lin.z[pts.sensor_of_point == i]
        residual_rms[s] = float(np.sqrt(np.mean(zs * zs))) if zs.size else float("nan")
    poses = {reference: Pose2D()}
    for j, s in enumerate(solved):
        poses[s] = Pose2D(float(state.translations[j, 0]), float(state.translations[j, 1]),
                          float(wrap_angle(float(state.thetas[j]))))
    bias_est, bias_sd, scale_est, scale_sd = _model_report(sensors, state, full_covariance, ns, model)
    return CalibrationResult(reference, {s: poses[s] for s in sensors}, full_covariance[:3 * ns, :3 * ns], solved,
                             state.centres, list(init.positions), iteration, residual_rms, final.chi2,
                             int(lin.z.size - 2 * m - 3 * ns), radius_error, int(lin.z.size), warnings,
                             bias_est, bias_sd, scale_est, scale_sd, length_lines)
