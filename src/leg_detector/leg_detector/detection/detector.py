"""The leg detector's pure pipeline, shared by the node and the offline tools:

    scan -> valid points (times, eq. 1-4 covariances) -> walking-area mask
         -> clusters (jump split, one-leg width, two-leg split)
         -> centre + covariance (GLS eq. 5-11 | LS eq. 12 | centroid)
         -> left/right (line of progression) -> full stamps (Algorithm 1)
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field, replace
from typing import Iterator, TypeVar, cast

import numpy as np

from leg_detector.detection.circle_fit import (
    DEFAULT_GAMMA,
    DEFAULT_MAX_ITERATIONS,
    CircleFits,
    Segments,
    fit_centroids,
    fit_circles_gls,
    fit_circles_ls,
)
from leg_detector.detection.clustering import ClusteringParams, cluster_batch
from leg_detector.detection.full_stamps import FullStampTracker
from leg_detector.detection.leg_radius import WELL_SEEN_POINTS, LegRadiusEstimator, fit_free_radii
from leg_detector.detection.scan_points import (
    PointBatch,
    batch_points,
    copied_samples,
    scan_is_usable,
    scan_metadata,
    usable_scans,
)
from leg_detector.detection.scene_motion import SceneMotion
from leg_detector.detection.walkway import inside_polygon, polar_bounds
from leg_detector.shared.chi_square import chi2_quantile
from leg_detector.shared.noise_estimation import NoiseEstimate, NoiseEstimator, residual_scale
from leg_detector.shared.noise_model import NoiseModel
from leg_detector.shared.observation import METHODS, SIDES, LegObservation, Side
from leg_detector.sides.classifier import SideClassifier, SideParams
from leg_detector.sides.trace_back import trace_back
from lidar_driver.scan import Scan

_set = object.__setattr__

NOISE_SOURCES = ("measured", "given")
RADIUS_SOURCES = ("measured", "given")
RADIUS_WINDOW = 10
"""Usable scans of a sensor between two updates of the walker's radius (the free
fits of the window's walker legs in one call, then one evaluation)."""
RADIUS_CHANGE = 0.004
"""m: a confident walker radius replaces the one in use when it differs by more than this."""
DEFAULT_HUBER = 2.0
"""Huber's k for the leg-centre GLS (residuals in noise-model sigmas)."""
DEFAULT_TUKEY = 4.685
"""Tukey's biweight c after the Huber start: a point > c sigmas off gets no weight."""
_T = TypeVar("_T")
TRACK_EVERY = 25
"""Windows of the noise estimator between re-estimates once a model is measured (15 s at 10 Hz)."""
MATERIAL_CHANGE = 1.25
"""A re-estimated noise model replaces the one in use when its range or bearing
standard deviation at 2 m differs by more than this ratio (and 0.3 mm)."""
RESIDUAL_WARNING = 8.0
"""Residual scale (capped chi2 per dof over the model's; it saturates near 9.7
when every point is > 3 sigma off) above which the model is reported too
small.  Real legs under a correctly measured sensor model give 2.2-5.3
(trousers, shins that are not circles): the fits' residuals exceed the
sensor's noise, which the robust fit tolerates."""
GATE_WARNING = 0.5
"""A chi-square gate that rejects more than this share of the plausible
leg-sized fits is reported (LegDetector.gate_report)."""

DEFAULT_RADIUS_ERROR_VAR = 1e-4
"""R_{r_h,e} (m^2).  Table 3 lists 0.01; read as a standard deviation of 1 cm
(variance 1e-4 m^2) the centre's covariance P matches the actual error
(NEES ~ 2, see bench/bench_leg_detector.py); read as a variance (std 10 cm,
twice the leg radius) P overstates the error by about an order of magnitude."""


@dataclass(frozen=True)
class DetectorConfig:
    """Settings of one sensor's leg detector: leg radius, noise model, centre estimator, gates, clustering, sides, walkway."""
    sensor: str = "lidar1"
    leg_radius: float = 0.055
    noise: NoiseModel = field(default_factory=NoiseModel)
    """The noise model: the one used throughout with ``noise_source`` 'given';
    with 'measured' (the default) the model until the sensor's own is measured
    (leg_detector.shared.noise_estimation, from its first windows of scans)."""
    noise_source: str = "measured"
    radius_source: str = "measured"
    """'measured': the walker's leg radius estimated from well-seen scans
    (leg_detector.detection.leg_radius, ``leg_radius`` the prior) replaces
    ``leg_radius`` once confident; 'given': ``leg_radius`` throughout."""
    leg_radius_prior_std: float = 0.015
    """m: the standard deviation of the configured radius as a prior."""
    drop_copied: bool = True
    """Leave out the samples an angle-compensating driver copied past a silhouette's
    edge (scan_points.copied_samples)."""
    huber: float = DEFAULT_HUBER
    """Huber k of the robust leg-centre GLS (0 = the paper's plain GLS)."""
    tukey: float = DEFAULT_TUKEY
    """Tukey c after the Huber start (0 = Huber only)."""
    radius_error_var: float = DEFAULT_RADIUS_ERROR_VAR
    gamma_c: float = DEFAULT_GAMMA
    max_iterations: int = DEFAULT_MAX_ITERATIONS
    centre_method: str = "gls"
    polygon: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    """Walking area in the sensor frame, (m, 2); empty = no mask."""
    clustering: ClusteringParams = field(default_factory=ClusteringParams)
    sides: SideParams = field(default_factory=SideParams)
    range_bias: float = 0.0
    """m the sensor's ranges read too long (multi_calib's range_bias.<s>), removed before the fits."""
    chi2_gate: float = 0.999
    """A GLS fit whose z^T Q^-1 z exceeds this quantile of chi-square(n - 2) is not
    a circle of the known radius under the noise model (a mixed cluster, a
    chair's square leg, a bag): rejected.  1.0 turns the gate off."""
    gate_near_person: bool = True
    """A robust fit (``huber`` > 0) that is plausible but fails the chi-square gate is
    still labelled where one of the tracked pair's legs is predicted (``GATE_FAILED``):
    a real leg is not a circle to the static noise model (trousers, the shin's
    outline), and the track, not the outline, says it is a leg there.  A plain GLS
    fit that fails the gate has its centre pulled by its outliers: never kept."""

    def check(self) -> str | None:
        """Why these settings are invalid, or None."""
        if self.noise_source not in NOISE_SOURCES:
            return f"noise_source must be one of {NOISE_SOURCES}, got {self.noise_source!r}"
        if self.radius_source not in RADIUS_SOURCES:
            return f"radius_source must be one of {RADIUS_SOURCES}, got {self.radius_source!r}"
        if not (np.isfinite(self.leg_radius_prior_std) and self.leg_radius_prior_std > 0):
            return "leg_radius_prior_std must be > 0 (m)"
        if not (self.huber >= 0 and self.tukey >= 0):
            return "huber and tukey must be >= 0 (0 = off)"
        if self.centre_method not in METHODS:
            return f"centre_method must be one of {METHODS}, got {self.centre_method!r}"
        if not (np.isfinite(self.leg_radius) and self.leg_radius > 0):
            return "leg_radius must be > 0"
        if not (np.isfinite(self.radius_error_var) and self.radius_error_var >= 0):
            return "radius_error_var must be >= 0 (m^2)"
        if not 0.5 <= self.chi2_gate <= 1.0:
            return "chi2_gate must be a probability in [0.5, 1] (1 = off)"
        if not self.gamma_c > 0 or self.max_iterations < 1:
            return "gamma_c must be > 0 and max_iterations >= 1"
        return self.clustering.check() or self.sides.check()


@dataclass(frozen=True, init=False)
class ScanDetections:
    """Everything the detector found in one scan."""

    observations: list[LegObservation]
    """Every accepted leg centre: ``side`` 'left' | 'right' when confident, else
    'unknown'; ``guess`` the best-guess side of the person's legs (None = clutter)."""
    full_stamps: dict[str, float]
    """Algorithm 1: tau of each side for this scan (observed time, or previous tau + T_s)."""
    rejected: str | None = None
    """Why the scan was not used, if it was not."""
    backfill: list[LegObservation] = field(default_factory=list)
    """Earlier observations of the tracked person, held from the start of its
    track until its sides are confident (standing, first swing: the
    gait-initiation contact) and labelled now; published in this scan on
    /<s>/legs/<guess> in time order, before this scan's own."""
    withheld: bool = False
    """This scan's legs of the person are held (published with a later scan's
    backfill), not published now."""

    def __init__(self, observations: list[LegObservation], full_stamps: dict[str, float],
                 rejected: str | None = None, backfill: list[LegObservation] | None = None,
                 withheld: bool = False) -> None:
        # one instance dict instead of the frozen __init__'s five object.__setattr__ calls (one per scan)
        _set(self, "__dict__", {"observations": observations, "full_stamps": full_stamps, "rejected": rejected,
                                "backfill": [] if backfill is None else backfill, "withheld": withheld})

    def side(self, side: str) -> LegObservation | None:
        """The observation published on /<s>/legs/<side>, if any."""
        best = [o for o in self.observations if o.side == side]
        return max(best, key=lambda o: o.side_confidence) if best else None

    def published(self, side: str) -> LegObservation | None:
        """The observation the node publishes on /<s>/legs/<side>: the person's leg
        whose best guess is ``side``, whatever its confidence (0.5 = no idea)."""
        best = [o for o in self.observations if o.guess == side]
        return max(best, key=lambda o: o.side_confidence) if best else None

    def publications(self) -> list[tuple[str, LegObservation]]:
        """(topic side, observation) of everything the node publishes for this scan,
        in order: the backfill (earlier legs, stamps in the past), then this scan's
        ``published`` left and right.  Computed once (the detector needs it for its
        last published time, the offline pipeline's ``received`` again)."""
        cached = self.__dict__.get("_publications")
        if cached is None:
            cached = self._publications()
            _set(self, "_publications", cached)
        return list(cached)

    def _publications(self) -> list[tuple[str, LegObservation]]:
        out = [(o.guess, o) for o in self.backfill if o.guess in SIDES] if self.backfill else []
        if self.withheld or not self.observations:
            return out
        left, right = _most_confident(self.observations, by_guess=True)   # ``published`` of both sides
        if left is not None:
            out.append(("left", left))
        if right is not None:
            out.append(("right", right))
        return out


def fit_clusters(xy: np.ndarray, covs: np.ndarray, counts: np.ndarray, config: DetectorConfig) -> CircleFits:
    """The configured centre estimator on a batch of clusters laid end to end."""
    if config.centre_method == "gls":
        return fit_circles_gls(xy, covs, counts, config.leg_radius, config.radius_error_var,
                               gamma=config.gamma_c, max_iterations=config.max_iterations,
                               huber=config.huber, tukey=config.tukey if config.huber > 0 else 0.0)
    if config.centre_method == "ls":
        return fit_circles_ls(xy, counts, config.leg_radius, gamma=config.gamma_c,
                              max_iterations=config.max_iterations)
    return fit_centroids(xy, covs, counts)


def centre_times(centres: np.ndarray, stamp: np.ndarray, angle_min: np.ndarray, angle_increment: np.ndarray,
                 time_increment: np.ndarray, size: np.ndarray) -> np.ndarray:
    """Time at which the beam swept each centre's bearing (interpolated sample
    index), per-centre scan metadata.

    Equals the middle sample's time for a fully visible leg, and stays right
    when part of the leg is hidden (the middle sample then is not the middle).
    """
    bearing = np.arctan2(centres[:, 1], centres[:, 0])
    offset = (bearing - angle_min) / angle_increment
    turn = 2.0 * np.pi / np.abs(angle_increment)
    offset = offset % turn
    offset = np.where(offset > size - 1 + 0.5 * (turn - size), offset - turn, offset)
    return stamp + np.clip(offset, 0.0, np.maximum(size - 1, 0)) * time_increment


def fit_noise_model_mask(chi2: np.ndarray, n_points: np.ndarray, gate: float) -> np.ndarray:
    """Chi-square test of GLS fits: z^T Q^-1 z against chi-square(n - 2); a fit
    without a chi-square (LS, centroid) or without a dof passes."""
    dof = n_points - 2
    ok = (dof < 1) | ~np.isfinite(chi2)
    if gate >= 1.0:
        return np.ones(len(chi2), dtype=bool)
    test = ~ok
    if test.any():
        d = dof[test]
        ok[test] = chi2[test] <= _chi2_limits(gate, d)
    return ok


_CHI2_TABLES: dict[float, np.ndarray] = {}
"""Per gate probability, its chi-square quantile by dof (NaN: not computed yet)."""


def _chi2_limits(gate: float, dof: np.ndarray) -> np.ndarray:
    """The ``gate`` quantile of chi-square(d) for every d of ``dof`` (integers >= 1), each
    distinct dof computed once per process and looked up after."""
    table = _CHI2_TABLES.get(gate)
    top = int(dof.max())
    if table is None or top >= len(table):
        grown = np.full(max(64, 1 << top.bit_length()), np.nan)
        if table is not None:
            grown[:len(table)] = table
        table = _CHI2_TABLES[gate] = grown
    limit = table.take(dof)
    if np.isnan(limit).any():
        for d in set(dof[np.isnan(limit)].tolist()):
            table[d] = float(chi2_quantile(gate, d))
        limit = table.take(dof)
    return limit


PD_MARGIN = 1e-9
"""A 2x2 covariance is positive definite here when its determinant exceeds this
share of the product of its variances (its correlation is below 1 - 5e-10): a
fit along a straight edge whose points do not pin the centre across it gives a
covariance that is singular up to rounding, and one that is positive by less
would not stay so through the rotation into the fusion's frame."""


def positive_definite(covs: np.ndarray) -> np.ndarray:
    """Per covariance of ``covs`` (n, 2, 2): finite, symmetric, positive variances
    and a determinant above :data:`PD_MARGIN` of their product."""
    a, b, c, d = covs[:, 0, 0], covs[:, 0, 1], covs[:, 1, 0], covs[:, 1, 1]
    with np.errstate(invalid="ignore", over="ignore"):
        finite = np.isfinite(a) & np.isfinite(b) & np.isfinite(c) & np.isfinite(d)
        return finite & (a > 0) & (d > 0) & (b == c) & (a * d - b * c > PD_MARGIN * a * d)


def plausible_fits(fits: CircleFits, xy: np.ndarray, ranges: np.ndarray, radius: float) -> np.ndarray:
    """A finite centre behind the points, within about one radius of them, with a
    positive definite covariance, for every cluster of a batch (``xy``,
    ``ranges`` the clusters' rows end to end)."""
    c = np.isfinite(fits.centres)
    good = fits.ok & c[:, 0] & c[:, 1] & positive_definite(fits.covariances)
    if not len(xy):
        return good
    seg = Segments.of_counts(fits.n_points)
    starts, owner = seg.starts, seg.owner()
    with np.errstate(invalid="ignore"):
        nearest = np.minimum.reduceat(np.hypot(*(xy - fits.centres.take(owner, axis=0)).T), starts)
        behind = np.hypot(fits.centres[:, 0], fits.centres[:, 1]) > np.minimum.reduceat(ranges, starts)
        return good & behind & (nearest <= 1.5 * radius + 0.02)


Candidate = tuple[float, np.ndarray, np.ndarray, int, tuple[float, float], int]
"""A leg centre before labelling: time, centre, covariance, point count, centre as two floats,
and for a half of a cluster split without a range notch its run (``ClusterBatch.modelled``;
kept only as the tracked person's two legs, ``LegDetector._near_person``), ``GATE_FAILED``
for a fit that failed the chi-square gate, else -1."""
GATE_FAILED = -2
"""Candidate run code of a plausible fit that failed the chi-square gate
(``DetectorConfig.gate_near_person``): labelled only within the side classifier's
association gate of a tracked leg's predicted place, never a stateless candidate,
never in the radius estimate."""
FreeRadius = float | tuple[np.ndarray, np.ndarray, np.ndarray] | None
"""A candidate's well-seen free radius (NaN: not well seen), or the (points,
covariances, centre) to fit it from later, or None (too few points)."""


def fitted_candidates(pts: PointBatch, meta: np.ndarray, cfg: DetectorConfig,
                      gate_log: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] | None = None,
                      radii: list[list[FreeRadius]] | None = None) -> list[list[Candidate]]:
    """Clusters, centres, plausibility and chi-square gates and times of every
    scan of ``pts`` (``meta``: its scans' scan_metadata rows), all at once;
    ``gate_log`` gets (scan index, passed, chi2 -- the capped one of a robust
    fit --, n_points) of the plausible fits;
    ``radii`` (a list per scan, filled) each candidate's :data:`FreeRadius`: for a
    batch of several scans the free radius of every well-seen candidate, fitted
    in one call; for a single scan its rows, fitted only if it is the walker's
    leg (each cluster's fit is its own, so the radius is the same either way)."""
    out: list[list[Candidate]] = [[] for _ in range(len(meta))]
    if radii is not None:
        radii[:] = [[] for _ in range(len(meta))]
    clusters = cluster_batch(pts, cfg.leg_radius, cfg.clustering, cfg.noise)
    if not clusters.size:
        return out
    rows = clusters.rows
    xy = pts.xy.take(rows, axis=0)          # = pts.xy[rows] (take: several times faster for rows)
    covs_rows = pts.covariances(rows)
    xy_rows = xy
    fits = fit_clusters(xy, covs_rows, clusters.counts, cfg)
    keep = plausible_fits(fits, xy, pts.ranges[rows], cfg.leg_radius)
    passed = fit_noise_model_mask(fits.chi2, fits.n_points, cfg.chi2_gate)
    if gate_log is not None:   # the halves of a split without a notch passed its noise test: not logged
        seen = fits.capped_chi2 if fits.capped_chi2 is not None else fits.chi2
        logged = keep & (clusters.modelled < 0)
        gate_log.append((clusters.scan[logged], passed[logged], seen[logged], fits.n_points[logged]))
    near = cfg.gate_near_person and cfg.huber > 0
    failed = keep & ~passed & (clusters.modelled < 0) if near else np.zeros_like(keep)
    keep &= passed | failed
    kept = keep.nonzero()[0]
    run_code = np.where(failed, GATE_FAILED, clusters.modelled).take(kept)
    scan_of = clusters.scan[kept]
    m = meta.take(scan_of, axis=0)
    centres, covs = fits.centres.take(kept, axis=0), fits.covariances.take(kept, axis=0)
    times = centre_times(centres, m[:, 0], m[:, 1], m[:, 2], m[:, 3], m[:, 6])
    for c, cov, k, t, n, xy, mod in zip(centres, covs, scan_of.tolist(), times.tolist(),
                                        fits.n_points[kept].tolist(), centres.tolist(),
                                        run_code.tolist()):
        out[k].append((t, c, cov, int(n), tuple(xy), mod))
    if radii is not None and len(meta) == 1:
        big = ((fits.n_points[kept] >= WELL_SEEN_POINTS) & (run_code != GATE_FAILED)).tolist()
        first = (clusters.counts.cumsum() - clusters.counts)[kept].tolist()
        counts = fits.n_points[kept].tolist()
        radii[0] = [(xy_rows[a:a + n], covs_rows[a:a + n], fits.centres[j]) if b else None
                    for a, n, b, j in zip(first, counts, big, kept.tolist())]
    elif radii is not None:
        free = np.full(len(kept), np.nan)
        big = (fits.n_points[kept] >= WELL_SEEN_POINTS) & (run_code != GATE_FAILED)
        if big.any():
            sel = np.zeros(clusters.size, dtype=bool)
            sel[kept[big]] = True
            rows_sel = sel.repeat(clusters.counts)
            r, _, well = fit_free_radii(xy_rows.compress(rows_sel, axis=0),
                                        covs_rows.compress(rows_sel, axis=0), clusters.counts[sel],
                                        fits.centres[sel], cfg.leg_radius, huber=cfg.huber, tukey=cfg.tukey)
            free[big] = np.where(well, r, np.nan)
        for k, r_free in zip(scan_of.tolist(), free.tolist()):
            radii[k].append(r_free)
    return out


def scan_times(meta: np.ndarray) -> np.ndarray:
    """Middle of each scan's turn, stamp + size / 2 * time_increment, from its
    scan_metadata row: the time the side classifier sees the scan at."""
    return meta[:, 0] + 0.5 * meta[:, 6] * meta[:, 3]


LEG_MODEL = ("leg_radius", "noise", "radius_error_var", "gamma_c", "max_iterations", "centre_method",
             "clustering", "chi2_gate", "gate_near_person", "huber", "tukey", "radius_source")
"""The DetectorConfig fields the clustering and the fits depend on."""


def detect_sensors(work: list[tuple[LegDetector, list[Scan]]]) -> list[list[ScanDetections]]:
    """``detector.detect_many(scans)`` of every (detector, scans) pair, each
    detector's scans cut where its measured noise model changes and after the
    scan where its measured leg radius changes (the same scans whether they
    come one by one or in a batch): :func:`_detect_sensors` on every stretch
    of one model, until every scan is done."""
    plans = [det._noise_plan(scans) for det, scans in work]
    out: list[list[ScanDetections]] = [[] for _ in work]
    pos = [0] * len(work)
    segment = [-1] * len(work)
    while True:
        sub, which = [], []
        for i, ((det, scans), plan) in enumerate(zip(work, plans)):
            k = next((j for j, (_, end, _) in enumerate(plan) if end > pos[i]), None)
            if k is None:
                continue
            start, end, model = plan[k]
            if k != segment[i]:
                segment[i] = k
                if model is not None:
                    det._use_noise(model)
            sub.append((det, scans[pos[i]:end]))
            which.append(i)
        if not sub:
            return out
        for i, found in zip(which, _detect_sensors(sub)):
            out[i] += found
            pos[i] += len(found)


def _detect_sensors(work: list[tuple[LegDetector, list[Scan]]]) -> list[list[ScanDetections]]:
    """``detector.detect_many(scans)`` of every (detector, scans) pair (one
    detector per sensor, each pair's scans in order).  The stateless stages
    after the walkway mask -- clustering, fits, gates -- of all the detectors
    that share a leg model (``LEG_MODEL``) run as one batch over all their
    points (each cluster's arithmetic is its own, so the result is the same;
    the fixed cost of those stages' calls is paid once, not per sensor), then
    every detector labels its own scans in order."""
    prepared = [(det, scans, *det._usable(scans)) for det, scans in work]
    found: list[list[list[Candidate]]] = [[] for _ in work]
    radii: list[list[list[FreeRadius]] | None] = [None for _ in work]
    logs: list[list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]] = [[] for _ in work]
    groups: dict[tuple, list[int]] = {}
    for i, (det, _, _, usable, _) in enumerate(prepared):
        if usable:
            groups.setdefault(tuple(getattr(det.config, f) for f in LEG_MODEL), []).append(i)
    for members in groups.values():
        points = [prepared[i][0]._points(prepared[i][3], prepared[i][4]) for i in members]
        meta = np.concatenate([prepared[i][4] for i in members])
        log: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        cfg = prepared[members[0]][0].config
        free: list[list[FreeRadius]] | None = [] if cfg.radius_source == "measured" else None
        cands = fitted_candidates(PointBatch.concatenate(points), meta, cfg, log, free)
        at = 0
        for i in members:
            n = len(prepared[i][3])
            found[i] = cands[at:at + n]
            radii[i] = free[at:at + n] if free is not None else None
            logs[i] = [(scan - at, passed, c2, npts) for scan, passed, c2, npts in log]
            at += n
    out = []
    for (det, scans, reasons, _, meta), cands, free, gate_log in zip(prepared, found, radii, logs):
        labelled = det._labelled(scans, reasons, cands, meta, free)
        done = sum(r is None for r in reasons[:len(labelled)])     # usable scans labelled: the rest is fitted again
        for scan, passed, c2, npts in gate_log:
            mine = (scan >= 0) & (scan < done)
            det._gate.add(passed[mine], c2[mine], npts[mine])
        out.append(labelled)
    return out


class LegDetector:
    """``LegDetector(config).process(scan) -> list[LegObservation]``; stateful
    across scans of one sensor (left/right tracks, full stamps)."""

    def __init__(self, config: DetectorConfig) -> None:
        reason = config.check()
        if reason:
            raise ValueError(reason)
        self.config = config
        self.sides = SideClassifier(config.sides)
        self.scene = SceneMotion()
        """Whether this sensor's scene moves (a sensor on a moving robot), scan by scan."""
        self._stamps: dict[str, FullStampTracker] = {}
        self._bounds = polar_bounds(config.polygon)
        self._held: list[tuple[float, list[LegObservation], list[tuple[float, float]]]] = []
        """(scan time, the tracked pair's detections, their centres as floats) held since its track started."""
        self._before: deque[tuple[float, list[LegObservation], list[tuple[float, float]]]] = deque()
        """(scan time, candidates, their centres) of the recent scans without a person, while
        holding, since the last scan in which nothing moved (only static clutter: no person
        starts there): a new person's legs are traced back through them (sides.trace_back);
        held for a backfill like the person's (``held_from``), so no leg is published
        behind a progress report."""
        self._unsure: list[tuple[float, list[LegObservation], list[tuple[float, float]]]] = []
        """(scan time, detections, centres) of a confirmed person whose sides are not confident,
        held for a relabelling (``_hold_unsure``)."""
        self._held_generation = self.sides.generation
        self._holding = True
        """The current track generation's legs are still held (not yet released)."""
        self._confirmed_at = np.inf
        self._last_published = -np.inf
        self._given_noise = config.noise
        self.noise_estimator = NoiseEstimator() if config.noise_source == "measured" else None
        self.noise_estimate: NoiseEstimate | None = None
        """The last measured noise (None until measured, or when the noise is given)."""
        self._pending_noise: NoiseModel | None = None
        self._gate = GateStatistics()
        self.radius_estimator = LegRadiusEstimator(config.leg_radius, config.leg_radius_prior_std)
        self._given_radius = config.leg_radius
        self._radius_window: list[tuple[str, FreeRadius]] = []
        """The walker's well-seen legs since the last radius update: (side, free radius or its rows)."""
        self._radius_scans = 0
        """Usable scans labelled (the radius window's clock)."""

    def _noise_plan(self, scans: list[Scan]) -> list[tuple[int, int, NoiseModel | None]]:
        """Feed ``scans`` to the noise estimator; (start, end, model to switch to
        at start or None) stretches of ``scans`` of one noise model.  A model
        measured at scan i applies from scan i + 1 (the next call's first scan
        when i is the last)."""
        est = self.noise_estimator
        first, self._pending_noise = self._pending_noise, None
        if not scans:
            if first is not None:
                self._use_noise(first)
            return []
        if est is None:
            return [(0, len(scans), first)]
        cuts: list[tuple[int, NoiseModel]] = []
        current = first if first is not None else self.config.noise

        def due(windows: int) -> bool:
            return self.noise_estimate is None or not windows % TRACK_EVERY

        remaining, i = iter(scans), -1
        while i + 1 < len(scans):
            taken, stopped = est.add_many(remaining, due)
            i += taken
            if not stopped:
                continue
            e = est.estimate()
            if e is None or e is self.noise_estimate:
                continue
            self.noise_estimate = e
            model = e.model()
            if materially_different(model, current):
                cuts.append((i + 1, model))
                current = model
        plan: list[tuple[int, int, NoiseModel | None]] = []
        start, model_at = 0, first
        for at, model in cuts:
            if at >= len(scans):
                self._pending_noise = model
                break
            if at > start:
                plan.append((start, at, model_at))
            start, model_at = at, model
        plan.append((start, len(scans), model_at))
        return plan

    def _use_noise(self, model: NoiseModel) -> None:
        """The detector's noise model from now on (a measured one)."""
        self.config = replace(self.config, noise=model)

    def gate_report(self) -> str | None:
        """A warning when the chi-square gate rejects most plausible leg-sized
        fits (the noise model too small for the sensor), with the measured
        residual scale; None when it does not."""
        return self._gate.report(self.config.noise)

    def gate_summary(self) -> dict[str, float | int]:
        """Plausible leg-sized fits seen, the share the chi-square gate passed,
        and their residual scale (chi2 per dof over the model's; 1 = the model fits)."""
        return self._gate.summary()

    def reconfigure(self, config: DetectorConfig) -> None:
        """New parameters (e.g. a polygon mapped through new extrinsics); tracks are kept."""
        reason = config.check()
        if reason:
            raise ValueError(reason)
        if config.sides != self.config.sides:
            self.sides = SideClassifier(config.sides)
            self._held, self._held_generation, self._holding = [], self.sides.generation, True
            self._before.clear()
            self._unsure = []
        if config.noise_source == "measured" and self.noise_estimate is not None and config.noise == self._given_noise:
            config = replace(config, noise=self.config.noise)     # keep the measured model
        elif config.noise_source == "measured" and self.noise_estimator is None:
            self.noise_estimator = NoiseEstimator()
        self._given_noise = config.noise if self.noise_estimate is None else self._given_noise
        if config.radius_source == "measured" and config.leg_radius == self._given_radius:
            config = replace(config, leg_radius=self.config.leg_radius)    # keep the measured radius
        else:
            self._given_radius = config.leg_radius
            self.radius_estimator = LegRadiusEstimator(config.leg_radius, config.leg_radius_prior_std)
            self._radius_window = []
        self.config = config
        self._bounds = polar_bounds(config.polygon)

    def process(self, scan: Scan) -> list[LegObservation]:
        """The leg observations of one scan (sides from the classifier's state)."""
        return self.detect(scan).observations

    def candidates(self, scan: Scan, modelled: bool = False) -> list[LegObservation]:
        """Leg centres of one scan without sides (stateless)."""
        return self.candidates_many([scan], modelled=modelled)[0]

    def candidates_many(self, scans: list[Scan], meta: np.ndarray | None = None,
                        modelled: bool = False) -> list[list[LegObservation]]:
        """Leg centres of each of ``scans`` (this sensor's) without sides
        (stateless), every stage batched over all the scans' points and clusters;
        ``meta`` = scan_points.scan_metadata(scans) if the caller has it;
        ``modelled``: with the halves of the splits without a range notch and the
        fits that failed the chi-square gate, which the labelling keeps only near
        the tracked person (``Candidate``)."""
        cfg = self.config
        return [[LegObservation(scan.frame_id, "unknown", 0.0, t, c, cov, n, cfg.centre_method)
                 for t, c, cov, n, _, run in found if modelled or run == -1]
                for scan, found in zip(scans, self._candidates(scans, meta))]

    def _candidates(self, scans: list[Scan], meta: np.ndarray | None = None) -> list[list[Candidate]]:
        """:meth:`candidates_many` as :data:`Candidate` rows, for the labelling."""
        if not scans:
            return []
        meta = scan_metadata(scans) if meta is None else meta
        return fitted_candidates(self._points(scans, meta), meta, self.config)

    def _points(self, scans: list[Scan], meta: np.ndarray) -> PointBatch:
        """The scans' valid points in the walkway (polar bounds, then the exact test)."""
        cfg = self.config
        if cfg.range_bias:
            scans = [replace(sc, ranges=sc.ranges - cfg.range_bias) for sc in scans]
        pts = batch_points(scans, cfg.noise, self._bounds, meta)
        if pts.size and len(cfg.polygon) >= 3:
            pts = pts.subset(inside_polygon(pts.xy, cfg.polygon))
        if cfg.drop_copied and pts.size:
            copies = copied_samples(pts)
            if copies.any():
                pts = pts.subset(~copies)
        return pts

    def detect(self, scan: Scan) -> ScanDetections:
        """Detections of one scan: observations, backfill and publications."""
        return self.detect_many([scan])[0]

    def detect_many(self, scans: list[Scan]) -> list[ScanDetections]:
        """:meth:`detect` of each scan in order: the stateless stages batched over
        all of them, then sides and full stamps scan by scan."""
        return detect_sensors([(self, scans)])[0]

    def _usable(self, scans: list[Scan]) -> tuple[list[str | None], list[Scan], np.ndarray]:
        """(reason each scan is ignored or None, the usable scans, their metadata)."""
        meta = scan_metadata(scans)
        ok = usable_scans(meta)
        reasons = [None if good else scan_is_usable(s) for s, good in zip(scans, ok.tolist())]
        return reasons, [s for s, r in zip(scans, reasons) if not r], meta[ok]

    def _labelled(self, scans: list[Scan], reasons: list[str | None], candidates: list[list[Candidate]],
                  meta: np.ndarray, radii: list[list[FreeRadius]] | None = None) -> list[ScanDetections]:
        """Each scan's detections, in order (``candidates``, ``meta`` and ``radii``:
        those of the usable ones); stops after a scan that changed the leg radius
        (the later scans' fits are stale)."""
        ranges = [(s.ranges, s.range_min, s.range_max) for s, r in zip(scans, reasons) if not r]
        found = iter(zip(candidates, scan_times(meta).tolist(), ranges, self.scene.planned_shares(ranges)))
        free = iter(radii) if radii is not None else None
        out = []
        for s, r in zip(scans, reasons):
            if r:
                out.append(ScanDetections([], {}, f"scan from {s.frame_id!r} ignored: {r}"))
                continue
            cands, t_scan, scan_ranges, share = next(found)
            keep = self._near_person(cands, t_scan)
            self.sides.scene_moving = self.scene.advance(scan_ranges, share)
            det = self._label(s, _kept(cands, keep), t_scan)
            out.append(det)
            if free is not None and self._learn_radius(det, _kept(next(free), keep)):
                break
        return out

    def _near_person(self, cands: list[Candidate], t_scan: float) -> list[bool] | None:
        """Which candidates to label (None: all of them, no split halves): all but the halves of a split without a range
        notch (``Candidate``) that are not both there and the tracked pair's two legs
        where they are predicted at ``t_scan`` (SideClassifier.pair_near_person, confirmed
        or not): a standing pair pressed together, a leg half hidden behind the other are
        kept; furniture, a leg merged with furniture, a blob where no pair is tracked are
        not (two circles explain many a blob).  Only the gait check confirms a pair.
        A fit that failed the chi-square gate (``GATE_FAILED``) is kept where one of the
        tracked legs is predicted (SideClassifier.near_tracked_leg)."""
        runs: dict[int, list[int]] = {}
        failed = []
        for k, c in enumerate(cands):
            if c[5] >= 0:
                runs.setdefault(c[5], []).append(k)
            elif c[5] == GATE_FAILED:
                failed.append(k)
        if not runs and not failed:
            return None
        keep = [True] * len(cands)
        for k in failed:
            keep[k] = self.sides.near_tracked_leg(cands[k][4], t_scan)
        for halves in runs.values():
            if not (len(halves) == 2 and self.sides.pair_near_person(cands[halves[0]][4], cands[halves[1]][4], t_scan)):
                for k in halves:
                    keep[k] = False
        return keep

    def _learn_radius(self, det: ScanDetections, radii: list[FreeRadius]) -> bool:
        """Collect the walker's well-seen legs (``radii`` in ``det.observations``
        order); every RADIUS_WINDOW usable scans fit the collected ones' free radii
        in one call, feed them to the radius estimator and evaluate the walker's
        radius: True when the radius in use changed."""
        window = self._radius_window
        for o, r in zip(det.observations, radii):
            if r is not None and o.guess in SIDES:
                window.append((o.guess, r))
        self._radius_scans += 1
        if self._radius_scans % RADIUS_WINDOW or not window:
            return False
        est, cfg = self.radius_estimator, self.config
        rows = [r for _, r in window if isinstance(r, tuple)]
        found: Iterator[float] = iter(())
        if rows:
            fitted, _, well = fit_free_radii(np.concatenate([r[0] for r in rows]), np.concatenate([r[1] for r in rows]),
                                             np.array([len(r[0]) for r in rows]), np.array([r[2] for r in rows]),
                                             cfg.leg_radius, huber=cfg.huber, tukey=cfg.tukey)
            found = iter(np.where(well, fitted, np.nan).tolist())
        for side, r in window:
            value = next(found) if isinstance(r, tuple) else cast(float, r)
            if value == value:
                est.add(side, value)
        self._radius_window = []
        radius, _, confident = est.walker()
        if confident and abs(radius - cfg.leg_radius) > RADIUS_CHANGE:
            self.config = replace(cfg, leg_radius=float(radius))
            return True
        return False

    def leg_radii(self) -> dict[str, tuple[float, float, int]]:
        """The walker's legs' measured radii: side -> (radius, std, well-seen scans),
        and 'walker' -> (radius, std, confident 0/1)."""
        est = self.radius_estimator
        out = {side: est.leg(side) for side in SIDES}
        r, std, confident = est.walker()
        out["walker"] = (r, std, int(confident))
        return out

    def held_from(self) -> float:
        """Time of the oldest leg held for a backfill (published later, once the pair's sides
        are known, or never), inf when none is: every leg before it is out."""
        held = (*self._unsure, *self._held, *self._before) if self._holding else self._unsure
        return min((o.t for _, group, _ in held for o in group), default=float("inf"))

    HOLD_AFTER_CONFIRMATION = 0.5
    """s: the longest a confirmed pair's legs are held while its sides are not yet
    confident (then released with whatever labels their geometry gives)."""

    def _backfill(self, cands: list[LegObservation], xys: list[tuple[float, float]], t_scan: float
                  ) -> tuple[list[LegObservation], bool]:
        """(backfill, withheld): hold the tracked pair's detections from the start
        of its track (nothing is published of a pair that has never walked, and a
        just-confirmed pair's sides are still unsure); once its sides are confident
        (or ``HOLD_AFTER_CONFIRMATION`` after it was confirmed) label the held ones
        scan by scan from their geometry about the now known line of progression
        (SideClassifier.label_past) and release them in time order; from then on
        the pair's legs are published scan by scan.  Held detections older than
        ``backfill_window`` or than the last published one are dropped, so the
        stamps of a sensor's legs never go back and a released one is at most
        ``backfill_window`` old: the extra latency of a new track's first
        observations (the standing start), none for anything after.  The track's
        first scan first takes in the person's legs followed back through the
        scans before it (``_before``, sides.trace_back): a walker is picked only
        once both legs move, after most of the first swing."""
        sides, window = self.sides, self.config.sides.backfill_window
        if sides.scene_moving:                             # its confirmation waits gait_confirm
            window += self.config.sides.gait_confirm
        if sides.generation != self._held_generation:      # a new person (or clutter reset)
            self._held, self._held_generation, self._holding = [], sides.generation, True
            self._confirmed_at = np.inf
        if window <= 0 or not self._holding:
            return [], False
        person = [k for k, _, _ in sides.last_identities]
        since = t_scan - window
        before = self._before
        while before and before[0][0] < since:
            before.popleft()
        if person:
            if not self._held and before:      # the person's first scan: its legs before it, traced back
                self._held = self._traced_back([xys[k] for k in person], t_scan)
            self._held.append((t_scan, [cands[k] for k in person], [xys[k] for k in person]))
        elif sides.moving_candidates:
            before.append((t_scan, cands, xys))
        else:
            before.clear()
        self._held = [h for h in self._held if h[0] >= since]
        if sides.confirmed and t_scan < self._confirmed_at:      # min(confirmed_at, t_scan)
            self._confirmed_at = t_scan
        if not (sides.confident or t_scan - self._confirmed_at >= self.HOLD_AFTER_CONFIRMATION):
            return [], bool(person)
        out = self._relabelled(self._held, keep_unguessed=False)
        self._held, self._holding = [], False
        self._before.clear()
        return out, True

    def _hold_unsure(self, cands: list[LegObservation], xys: list[tuple[float, float]], t_scan: float
                     ) -> tuple[list[LegObservation], bool]:
        """(backfill, withheld) for a confirmed person whose sides are not confident (the
        identities in doubt after a turn in place, a walk resuming from a stand: its line
        of progression has not moved yet): its legs are held, up to ``backfill_window``,
        and released labelled by their own geometry about the line of progression
        (SideClassifier.label_past) once the sides are confident again; older ones, and
        all of them when the person is no longer confirmed, are released as they were
        labelled (unknown, on the best-guess topic, or not at all without a guess).  So a
        walk's first steps after a turn carry sides, a standing walker's legs after a turn
        are not a gap the fusion's spline bridges, and no leg is published out of time order."""
        sides, window = self.sides, self.config.sides.backfill_window
        if sides.confident:
            out = self._relabelled(self._unsure, keep_unguessed=True)
            self._unsure = []
            return out, False
        if not sides.confirmed or window <= 0:
            return self._release_unsure(), False
        since = t_scan - window
        expired = [h for h in self._unsure if h[0] < since]
        self._unsure = [h for h in self._unsure if h[0] >= since]
        person = [k for k, _, _ in sides.last_identities]
        if person:
            self._unsure.append((t_scan, [cands[k] for k in person], [xys[k] for k in person]))
        return self._in_order([o for _, group, _ in expired for o in group]), bool(person)

    def _release_unsure(self) -> list[LegObservation]:
        """The held legs of ``_hold_unsure``, as they were labelled, in time order."""
        out = self._in_order([o for _, group, _ in self._unsure for o in group])
        self._unsure = []
        return out

    def _relabelled(self, held: list[tuple[float, list[LegObservation], list[tuple[float, float]]]],
                    keep_unguessed: bool) -> list[LegObservation]:
        """The legs of the held entries ``held`` labelled by their geometry about the line of
        progression (SideClassifier.label_past), in time order (``_in_order``); those it
        gives no best guess kept as they were (``keep_unguessed``) or dropped."""
        out = []
        for _, group, centres in held:
            for o, lab in zip(group, self.sides.label_past(centres)):
                if lab[2] is not None:
                    out.append(o.with_side(cast(Side, lab[0]), lab[1], lab[2]))
                elif keep_unguessed:
                    out.append(o)
        return self._in_order(out)

    def _in_order(self, obs: list[LegObservation]) -> list[LegObservation]:
        """``obs`` newer than the last published leg, in time order."""
        return sorted((o for o in obs if o.t > self._last_published), key=lambda o: o.t)

    def _traced_back(self, legs: list[tuple[float, float]], t_scan: float
                     ) -> list[tuple[float, list[LegObservation], list[tuple[float, float]]]]:
        """Held entries (time order) of a new person's legs ``legs`` (their centres in
        this scan) followed back through the scans before it (sides.trace_back)."""
        earlier = list(reversed(self._before))
        picks = trace_back(legs, t_scan, [(t, xy) for t, _, xy in earlier])
        held = []
        for (t, obs, xy), pick in zip(earlier, picks):
            ks = [i for i in pick if i is not None]
            held.append((t, [obs[i] for i in ks], [xy[i] for i in ks]))
        return held[::-1]

    def _label(self, scan: Scan, cands: list[Candidate], t_scan: float) -> ScanDetections:
        """Sides, backfill and full stamps of one scan's candidates (``_candidates``
        rows), in scan order, ``t_scan`` its :func:`scan_times`: the sequential part."""
        xys = [c[4] for c in cands]
        labels = self.sides.classify(xys, t_scan)
        sensor, method = scan.frame_id, self.config.centre_method
        # LegObservation.with_side of the unlabelled candidate, built once (classify's
        # confidences are floats already)
        obs = [LegObservation(sensor, cast(Side, side), conf, t, c, cov, n, method,
                              guess if guess is not None else (side if side in SIDES else None))
               for (t, c, cov, n, _, _), (side, conf, guess) in zip(cands, labels)]
        if self._holding or self.sides.generation != self._held_generation:
            flushed = self._release_unsure() if self._unsure else []
            backfill, withheld = self._backfill(obs, xys, t_scan)
            backfill = flushed + backfill
        elif self._unsure or (self.sides.confirmed and not self.sides.confident):
            backfill, withheld = self._hold_unsure(obs, xys, t_scan)
        else:                                   # released, same person, sides known: nothing held
            backfill, withheld = [], False
        det = ScanDetections(obs, self._full_stamps(scan, obs, t_scan), None, backfill, withheld)
        if backfill or not withheld:
            last = self._last_published         # max() over the published times
            for _, o in det.publications():
                if o.t > last:
                    last = o.t
            self._last_published = last
        return det

    def _full_stamps(self, scan: Scan, obs: list[LegObservation], t_scan: float) -> dict[str, float]:
        """Algorithm 1 per side for this scan: the most confident observation of the
        side, else the side's previous stamp + T_s (trackers made at the first scan
        with a sampling period)."""
        stamps = self._stamps
        if not stamps:
            period = scan.scan_time if scan.scan_time > 0 else scan.size * scan.time_increment
            if not period > 0:
                return {}
            stamps = self._stamps = {side: FullStampTracker(period) for side in SIDES}
        left, right = _most_confident(obs) if obs else (None, None)
        return {"left": stamps["left"].update(left.t if left else None, t_scan),
                "right": stamps["right"].update(right.t if right else None, t_scan)}


def _kept(items: list[_T], keep: list[bool] | None) -> list[_T]:
    """``items`` where ``keep`` (LegDetector._near_person) is True, all of them for None."""
    return items if keep is None else [x for x, k in zip(items, keep) if k]


def _most_confident(obs: list[LegObservation], by_guess: bool = False
                    ) -> tuple[LegObservation | None, LegObservation | None]:
    """ScanDetections.side('left') and .side('right') at once (``by_guess``:
    .published, by the best-guess side): per side the first observation of the
    highest confidence."""
    left = right = None
    for o in obs:
        side = o.guess if by_guess else o.side
        if side == "left":
            if left is None or o.side_confidence > left.side_confidence:
                left = o
        elif side == "right" and (right is None or o.side_confidence > right.side_confidence):
            right = o
    return left, right


def materially_different(a: NoiseModel, b: NoiseModel, at: float = 2.0) -> bool:
    """The range or the bearing (tangential) standard deviation at ``at`` m
    differs by more than MATERIAL_CHANGE x and 0.3 mm."""
    pairs = ((float(a.range_std(np.array([at]))[0]), float(b.range_std(np.array([at]))[0])),
             (at * a.angle_std, at * b.angle_std))
    for x, y in pairs:
        lo, hi = min(x, y), max(x, y)
        if hi - lo > 3e-4 and hi > MATERIAL_CHANGE * lo:
            return True
    return False


class GateStatistics:
    """The chi-square gate's record over the plausible leg-sized fits: counts over all of
    them, the residual scale over the last KEEP (bounded memory)."""

    KEEP = 4000

    def __init__(self) -> None:
        self.plausible = 0
        self.passed = 0
        self._chi2: list[np.ndarray] = []
        self._n: list[np.ndarray] = []
        self._held = 0

    def add(self, passed: np.ndarray, chi2: np.ndarray, n_points: np.ndarray) -> None:
        """One batch of plausible fits: passed the gate or not, their chi2 and sizes."""
        if not len(passed):
            return
        self.plausible += len(passed)
        self.passed += int(np.count_nonzero(passed))
        self._chi2.append(np.asarray(chi2, dtype=np.float64))
        self._n.append(np.asarray(n_points))
        self._held += len(passed)
        if self._held >= 2 * self.KEEP:
            self._chi2, self._n = [self._last(self._chi2)], [self._last(self._n)]
            self._held = self.KEEP

    def _last(self, parts: list[np.ndarray]) -> np.ndarray:
        """The last KEEP entries of ``parts`` (the same whatever the batches were)."""
        return np.concatenate(parts)[-self.KEEP:]

    def summary(self) -> dict[str, float | int]:
        """Counts, pass share and the residual scale (chi2/dof over the model's) of the last KEEP fits."""
        scale = residual_scale(self._last(self._chi2), self._last(self._n)) if self._chi2 else float("nan")
        share = self.passed / self.plausible if self.plausible else float("nan")
        return {"plausible_fits": self.plausible, "gate_passed": self.passed, "gate_pass_share": share,
                "residual_scale": scale}

    def report(self, noise: NoiseModel) -> str | None:
        """The warning text when most plausible fits fail the gate, or their
        residuals are more than twice the model's (after 50 fits)."""
        if self.plausible < 50:
            return None
        s = self.summary()
        if self.passed >= (1.0 - GATE_WARNING) * self.plausible and not s["residual_scale"] > RESIDUAL_WARNING:
            return None
        return (f"the chi-square gate passed {self.passed} of {self.plausible} leg-sized fits and "
                f"their residuals are {np.sqrt(s['residual_scale']):.1f}x the noise model's "
                f"(range {noise.range_noise_per_m:g}/m + {1000 * noise.range_noise_floor:.1f} mm, "
                f"bearing {noise.angle_noise_deg:g} deg); measure the noise (noise_source measured) or give a larger one")
