"""Which cluster of one sensor's scans is the calibration cylinder.

Per scan, the leg_detector clustering (``leg_detector.detection.clustering``) keeps the
runs of points whose chord fits one circle of the cylinder radius; their
centres (eq. 12 known-radius fit) are linked from scan to scan into tracks.
A track is the cylinder when, over the capture,

* it is stationary: every per-scan centre lies within ``max_spread`` of the
  track's median (a person carrying the cylinder moves it);
* its points, stacked over all its scans, fit a circle of free radius (weighted by
  the noise model, eq. 4-9 with the radius free) that agrees with the given cylinder
  radius within its own uncertainty: ``|r - r0| <= radius_sigmas * sd_r`` (a 1-dof
  chi-square gate, z^2 <= radius_sigmas^2), where sd_r comes from the noise model and
  the point count, inflated by the fit's chi2/dof when that exceeds 1.  The gate is
  never narrower than ``radius_tolerance`` (a tape error is accepted where the fit is
  precise) nor wider than ``max_radius_tolerance`` (poles that far from the cylinder
  radius are always refused; a cylinder seen so poorly that it could be one is refused
  as too far).  Walls, flat clutter and poles of other radii fail it;
* it is present in at least ``min_scan_fraction`` of the scans.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from leg_detector.detection.circle_fit import fit_circle_ls
from leg_detector.detection.clustering import ClusteringParams, chord, segment_clusters
from leg_detector.detection.scan_points import scan_points
from leg_detector.shared.noise_model import NoiseModel
from lidar_driver.scan import Scan


@dataclass(frozen=True)
class DetectionParams:
    """Gates that find the calibration cylinder among a scan's clusters: radius tolerance and sigmas, clutter limits."""
    radius_tolerance: float = 0.008
    """Smallest radius gate (m): |free-fit radius - cylinder radius| up to this is always accepted."""
    radius_sigmas: float = 6.0
    """Radius gate in standard errors of the free-radius fit.  The model's sd is about 20 %
    short of the real spread at 3.7 m under harsh noise, and the tail is heavier than normal
    (up to 4.6 sd seen in 240 fits), so 6 sd keeps every true cylinder (P ~ 1e-6 per fit)."""
    max_radius_tolerance: float = 0.02
    """Widest radius gate (m): objects further than this from the cylinder radius are refused
    however poorly they are seen.  Under harsh noise a 5 cm pole 4.4 m away fits as 7.2 cm
    (few points, grazing rays), 28 mm off a 10 cm cylinder: 30 mm let it in (the triangle,
    seed 5), 20 mm keeps it out and still keeps a 10 cm cylinder at 4.5 m (sd 3-6 mm)."""
    max_spread: float = 0.04
    """Largest distance of a per-scan centre from the track median (m): above the
    scatter of single-scan centres at 4 m under harsh noise (up to ~0.025 m), far
    below how far a carried cylinder moves in a capture."""
    min_scan_fraction: float = 0.5
    min_scans: int = 3
    max_residual_rms: float = 0.01
    """Known-radius fit RMS for a cluster to be cylinder-like (m)."""
    max_gap: float = 0.5
    """Longest time a track may be unseen and continue (s)."""
    link_gate: float = 0.3
    """Largest jump of a centre between scans of one track (m); a carried cylinder stays one track."""

    def check(self) -> str | None:
        """Why these settings are invalid, or None."""
        if not 0 < self.radius_tolerance <= self.max_radius_tolerance:
            return "need 0 < radius_tolerance <= max_radius_tolerance"
        if not self.radius_sigmas > 0:
            return "radius_sigmas must be > 0"
        if not self.max_spread > 0:
            return "max_spread must be > 0"
        if not 0 < self.min_scan_fraction <= 1:
            return "min_scan_fraction must be in (0, 1]"
        if self.min_scans < 1:
            return "min_scans must be >= 1"
        if not (self.max_residual_rms > 0 and self.max_gap > 0 and self.link_gate > 0):
            return "max_residual_rms, max_gap and link_gate must be > 0"
        return None


@dataclass(frozen=True)
class Blob:
    """A cylinder-like cluster in one scan (sensor frame)."""

    time: float
    centre: np.ndarray
    points: np.ndarray
    covariances: np.ndarray


@dataclass(frozen=True)
class Candidate:
    """A track judged over a capture."""

    centre: np.ndarray
    """Median of the per-scan centres (sensor frame)."""
    radius: float
    """Free-radius fit of all the track's points."""
    spread: float
    n_scans: int
    t0: float
    t1: float
    points: np.ndarray
    covariances: np.ndarray


EDGE_WIDTH = 0.06
"""m a cluster may extend beyond the cylinder's diameter at any range (mixed pixels at the edges)."""
EDGE_BINS = 4
"""Bearing steps a cluster may extend beyond the diameter, on top of EDGE_WIDTH: an
angle-compensating driver copies the last sample of a silhouette into the next 2-3 bins and a
mixed pixel takes one more (at 4.3 m and 0.5 deg a bin is 38 mm, so four are 0.15 m)."""
TRIM_SIGMAS = 4.0
"""A point whose known-radius residual exceeds this many sigmas of its noise is an edge artefact
(P ~ 6e-5 for a true point under Gaussian noise)."""
TRIM_FLOOR = 0.002
"""m: the smallest sigma used for trimming (range quantisation, incidence noise, shape error)."""
MISS_SIGMAS = 3.0
"""A point whose ray passes more than this many bearing sigmas (plus MISS_FLOOR) outside the fitted
circle cannot be a return from it: a copied sample or a mixed pixel beyond the silhouette."""
MISS_FLOOR = 0.001
"""m added to the miss threshold (the circle's own uncertainty)."""


def copied_samples(ranges: np.ndarray) -> np.ndarray:
    """(n,) bool: the samples among the EDGE_BINS outermost at either end of a cluster (in
    acquisition order) that repeat their inner neighbour's range exactly.  Angle-compensating
    drivers fill the bins past a silhouette with copies of its last sample (and the simulator's
    effects also copy one sample inward where the last one grazes the cylinder beside a
    no-return); a measured range repeats its neighbour bit for bit only by chance
    (quantisation), and dropping such a sample loses one point, not accuracy."""
    r = np.asarray(ranges)
    n = r.size
    out = np.zeros(n, dtype=bool)
    if n < 3:
        return out
    same = r[1:] == r[:-1]                      # same[i]: samples i and i + 1 read alike
    j = np.arange(1, n)
    out[1:] |= same & (j >= n - EDGE_BINS)      # tail: sample j repeats its inner neighbour j - 1
    out[:-1] |= same & (j - 1 < EDGE_BINS)      # head: sample j - 1 repeats its inner neighbour j
    return out


def ray_misses(xy: np.ndarray, covariances: np.ndarray, centre: np.ndarray, radius: float) -> np.ndarray:
    """(n,) how far each point's ray (sensor origin through the point) passes outside the circle, in
    units of the miss threshold (MISS_SIGMAS bearing sigmas of the point plus MISS_FLOOR); above 1
    the ray cannot have hit the circle."""
    rng = np.hypot(xy[:, 0], xy[:, 1])
    v = xy / np.maximum(rng, 1e-12)[:, None]
    across = np.abs(v[:, 0] * centre[1] - v[:, 1] * centre[0])
    w = np.column_stack((-v[:, 1], v[:, 0]))
    sd_across = np.sqrt(np.maximum(np.einsum("ni,nij,nj->n", w, covariances, w), 0.0))
    return (across - radius) / (MISS_SIGMAS * sd_across + MISS_FLOOR)


def trim_edge_points(xy: np.ndarray, radius: float, covariances: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(kept mask, centre) of a cluster with its edge artefacts removed: known-radius LS fit
    (eq. 12), then while the worst point either has a residual beyond TRIM_SIGMAS of its noise
    along the normal (sqrt(u^T C u), eq. 4, floored at TRIM_FLOOR) or a ray that misses the circle
    (:func:`ray_misses` > 1), that point is dropped and the circle refit, keeping >= 4 points and
    at least half the cluster.  Mixed pixels, copied samples and grazing rays lie off the circle
    by far more than the range noise, or on rays beside it; the silhouette's interior does not."""
    keep = np.ones(len(xy), dtype=bool)
    fit = fit_circle_ls(xy, radius)
    while fit is not None and fit.converged:
        diff = xy - fit.centre
        dist = np.hypot(diff[:, 0], diff[:, 1])
        u = diff / np.maximum(dist, 1e-12)[:, None]
        sd = np.maximum(np.sqrt(np.einsum("ni,nij,nj->n", u, covariances, u)), TRIM_FLOOR)
        score = np.maximum(np.abs(dist - radius) / (TRIM_SIGMAS * sd), ray_misses(xy, covariances, fit.centre, radius))
        score = np.where(keep, score, -np.inf)
        worst = int(np.argmax(score))
        if score[worst] <= 1.0:
            return keep, fit.centre
        if keep.sum() - 1 < max(4, (len(xy) + 1) // 2):
            return None
        keep[worst] = False
        fit = fit_circle_ls(xy[keep], radius)
    return None


def scan_blobs(scan: Scan, radius: float, noise: NoiseModel, params: DetectionParams) -> list[Blob]:
    """Cylinder-like clusters of one scan: copied samples at the cluster ends dropped
    (:func:`copied_samples`), edge artefacts trimmed (:func:`trim_edge_points`), then the
    known-radius fit RMS gate ``max_residual_rms`` on the points kept.  A cluster may be
    EDGE_WIDTH plus EDGE_BINS bearing steps (at its range) wider than the cylinder."""
    pts = scan_points(scan, noise)
    far = min(float(scan.range_max), 10.0) if np.isfinite(scan.range_max) else 10.0
    base = 2.0 * radius + 0.03 + EDGE_WIDTH
    width = base + EDGE_BINS * pts.angle_step * far
    cp = ClusteringParams(min_points=3, max_width=width, max_pair_width=width, max_residual_rms=np.inf)
    out = []
    for cl in segment_clusters(pts, radius, cp, scan_size=scan.size):
        if chord(cl.xy) > base + EDGE_BINS * pts.angle_step * float(np.median(cl.points.ranges)):
            continue
        own = ~copied_samples(cl.points.ranges)
        xy, covs = cl.xy[own], cl.points.covariances[own]
        if len(xy) >= 5:
            trimmed = trim_edge_points(xy, radius, covs)
        elif len(xy) >= 3:                     # too few points to tell an artefact from the arc
            fit = fit_circle_ls(xy, radius)
            trimmed = (np.ones(len(xy), dtype=bool), fit.centre) if fit is not None and fit.converged else None
        else:
            trimmed = None
        if trimmed is None:
            continue
        keep, centre = trimmed
        times = cl.points.times[own][keep]
        xy, covs = xy[keep], covs[keep]
        if np.ptp(xy, axis=0).max() > 2.0 * radius + 0.03:
            continue
        rms = float(np.sqrt(np.mean((np.hypot(*(xy - centre).T) - radius) ** 2)))
        if rms <= params.max_residual_rms:
            out.append(Blob(float(np.median(times)), centre, xy, covs))
    return out


def link_tracks(blobs_per_scan: Sequence[Sequence[Blob]], gate: float, max_gap: float) -> list[list[Blob]]:
    """Greedy nearest-neighbour linking of blobs in time order; a blob joins the
    open track whose mean centre is nearest within ``gate``."""
    open_tracks: list[list[Blob]] = []
    closed: list[list[Blob]] = []
    for blobs in blobs_per_scan:
        if not blobs:
            continue
        now = blobs[0].time
        still: list[list[Blob]] = []
        for tr in open_tracks:
            (still if now - tr[-1].time <= max_gap else closed).append(tr)
        open_tracks = still
        # each open track's mean centre over its last 10 blobs, once per scan (a track that
        # takes a blob is out of the running for the rest of the scan)
        means = np.array([np.mean([x.centre for x in tr[-10:]], axis=0) for tr in open_tracks]).reshape(-1, 2)
        free = np.ones(len(open_tracks), dtype=bool)
        for b in blobs:
            d = np.hypot(b.centre[0] - means[:, 0], b.centre[1] - means[:, 1])
            near = np.flatnonzero(free & (d <= gate))
            if len(near):
                best = int(near[d[near] == d[near].min()][-1])   # the nearest; on a tie the later track
                open_tracks[best].append(b)
                free[best] = False
            else:
                open_tracks.append([b])
    return closed + open_tracks


def fit_circle_free(points: np.ndarray, centre: np.ndarray, radius: float, iterations: int = 20,
                    covariances: np.ndarray | None = None) -> tuple[np.ndarray, float, float] | None:
    """Geometric circle fit with free radius (Gauss-Newton on ||p - c|| - r): centre,
    radius and the radius' standard error.

    With ``covariances`` (n, 2, 2) (the eq. 4 point covariances) each residual is
    weighted by 1 / q_i, q_i = u_i^T C_i u_i along the normal u_i (eq. 9), and the
    standard error is sqrt([(J^T W J)^-1]_rr) from the noise model, times
    sqrt(chi2 / dof) when the points scatter more than the model says.  Without them
    it is unweighted, with the residual variance x (J^T J)^-1."""
    c, r = np.array(centre, dtype=np.float64), float(radius)
    n = len(points)
    if n <= 3:
        return None
    w = np.ones(n)
    for _ in range(iterations):
        diff = points - c
        dist = np.hypot(diff[:, 0], diff[:, 1])
        if np.any(dist == 0):
            return None
        u = diff / dist[:, None]
        if covariances is not None:
            w = 1.0 / np.einsum("ni,nij,nj->n", u, covariances, u)
        jac = np.column_stack((-u, -np.ones(n)))
        sw = np.sqrt(w)
        step, *_ = np.linalg.lstsq(jac * sw[:, None], -(dist - r) * sw, rcond=None)
        c, r = c + step[:2], r + step[2]
        if np.linalg.norm(step) < 1e-9:
            break
    res = np.hypot(*(points - c).T) - r
    jtj = jac.T @ (w[:, None] * jac)
    if not np.isfinite(r) or np.linalg.cond(jtj) > 1e12:
        return None
    chi2_dof = float(w @ res ** 2) / (n - 3)
    scale = max(1.0, chi2_dof) if covariances is not None else chi2_dof
    return c, r, float(np.sqrt(np.linalg.inv(jtj)[2, 2] * scale))


def radius_gate(sd: float, params: DetectionParams) -> float:
    """Largest accepted |free-fit radius - cylinder radius| for a fit with standard error ``sd``."""
    return float(np.clip(params.radius_sigmas * sd, params.radius_tolerance, params.max_radius_tolerance))


MAX_STRAY_FRACTION = 0.2
"""Scans of a track whose centre lies beyond max_spread of the track's median are dropped, up to
this fraction of them (one in five): at 4.4 m a scan sees the cylinder with 4-5 points, and one
with an edge artefact left in can put its centre 4-5 cm off.  A carried cylinder moves most of
its scans' centres that far, and is still refused."""


def judge_track(track: Sequence[Blob], radius: float, params: DetectionParams) -> Candidate | str:
    """The Candidate, or why this track is not the cylinder."""
    centres = np.array([b.centre for b in track])
    median = np.median(centres, axis=0)
    off = np.hypot(*(centres - median).T)
    where = f"near ({median[0]:.2f}, {median[1]:.2f}) m"
    stray = off > params.max_spread
    if stray.sum() > MAX_STRAY_FRACTION * len(track):
        return (f"object {where} moved by {float(off.max()):.3f} m (> max_spread {params.max_spread} m): "
                "not stationary")
    track = [b for b, s in zip(track, stray) if not s]
    spread = float(off[~stray].max())
    points = np.concatenate([b.points for b in track])
    covariances = np.concatenate([b.covariances for b in track])
    fit = fit_circle_free(points, median, radius, covariances=covariances)
    if fit is None:
        return f"object {where}: no circle fits its points"
    tolerance = radius_gate(fit[2], params)
    if abs(fit[1] - radius) > tolerance:
        poorly = abs(fit[1] - radius) <= params.radius_sigmas * fit[2]  # consistent, but past the widest gate
        return (f"object {where} has radius {fit[1]:.3f} m (sd {fit[2] * 1e3:.1f} mm), not the cylinder "
                f"radius {radius:.3f} +- {tolerance:.3f} m"
                + ("; seen too poorly to tell (too far or too few points): move it closer" if poorly else ""))
    return Candidate(median, float(fit[1]), spread, len(track), track[0].time, track[-1].time, points,
                     covariances)


@dataclass(frozen=True)
class Detection:
    """The cylinder candidates of a capture window, why the others were rejected, and the scans seen."""
    candidates: list[Candidate]
    rejections: list[str]
    n_scans: int


def detect_in_blobs(blobs_per_scan: Sequence[Sequence[Blob]], radius: float,
                    params: DetectionParams) -> Detection:
    """Candidates among the blobs of one capture (one list per scan)."""
    n_scans = len(blobs_per_scan)
    need = max(params.min_scans, int(np.ceil(params.min_scan_fraction * n_scans)))
    cands: list[Candidate] = []
    reasons: list[str] = []
    for tr in link_tracks(blobs_per_scan, params.link_gate, params.max_gap):
        if len(tr) < need:
            if len(tr) >= params.min_scans:
                reasons.append(f"object near ({tr[0].centre[0]:.2f}, {tr[0].centre[1]:.2f}) m seen in only "
                               f"{len(tr)} of {n_scans} scans")
            continue
        verdict = judge_track(tr, radius, params)
        if isinstance(verdict, str):
            reasons.append(verdict)
        else:
            cands.append(verdict)
    return Detection(cands, reasons, n_scans)


def detect_cylinder(scans: Sequence[Scan], radius: float, noise: NoiseModel,
                    params: DetectionParams = DetectionParams()) -> Detection:
    """Candidates in one sensor's scans of one capture."""
    return detect_in_blobs([scan_blobs(s, radius, noise, params) for s in scans], radius, params)
