"""The leg detector's pure pipeline, shared by the node and the offline tools:

    scan -> valid points (times, eq. 1-4 covariances) -> walking-area mask
         -> clusters (jump split, one-leg width, two-leg split)
         -> centre + covariance (GLS eq. 5-11 | LS eq. 12 | centroid)
         -> left/right (line of progression) -> full stamps (Algorithm 1)
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from scipy.stats import chi2 as chi2_distribution

from leg_detector.circle_fit import (DEFAULT_GAMMA, DEFAULT_MAX_ITERATIONS, CircleFit, fit_centroid,
                                     fit_circle_gls, fit_circle_ls)
from leg_detector.clustering import Cluster, ClusteringParams, segment_clusters
from leg_detector.full_stamps import FullStampTracker
from leg_detector.noise_model import NoiseModel
from leg_detector.observation import METHODS, SIDES, LegObservation
from leg_detector.scan_points import scan_is_usable, scan_points
from leg_detector.side_classifier import SideClassifier, SideParams
from leg_detector.walkway import inside_polygon
from lidar_driver.scan import Scan

DEFAULT_RADIUS_ERROR_VAR = 1e-4
"""R_{r_h,e} (m^2).  Table 3 lists 0.01; read as a standard deviation of 1 cm
(variance 1e-4 m^2) the centre's covariance P matches the actual error
(NEES ~ 2, see bench/bench_leg_detector.py); read as a variance (std 10 cm,
twice the leg radius) P overstates the error by about an order of magnitude."""


@dataclass(frozen=True)
class DetectorConfig:
    sensor: str = "lidar1"
    leg_radius: float = 0.055
    noise: NoiseModel = field(default_factory=NoiseModel)
    radius_error_var: float = DEFAULT_RADIUS_ERROR_VAR
    gamma_c: float = DEFAULT_GAMMA
    max_iterations: int = DEFAULT_MAX_ITERATIONS
    centre_method: str = "gls"
    polygon: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    """Walking area in the sensor frame, (m, 2); empty = no mask."""
    clustering: ClusteringParams = field(default_factory=ClusteringParams)
    sides: SideParams = field(default_factory=SideParams)
    chi2_gate: float = 0.999
    """A GLS fit whose z^T Q^-1 z exceeds this quantile of chi-square(n - 2) is not
    a circle of the known radius under the noise model (a mixed cluster, a
    chair's square leg, a bag): rejected.  1.0 turns the gate off."""

    def check(self) -> str | None:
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


@dataclass(frozen=True)
class ScanDetections:
    """Everything the detector found in one scan."""

    observations: list[LegObservation]
    """Every accepted leg centre: ``side`` 'left' | 'right' when confident, else
    'unknown'; ``guess`` the best-guess side of the person's legs (None = clutter)."""
    full_stamps: dict[str, float]
    """Algorithm 1: tau of each side for this scan (observed time, or previous tau + T_s)."""
    rejected: str | None = None
    """Why the scan was not used, if it was not."""

    def side(self, side: str) -> LegObservation | None:
        """The observation published on /<s>/legs/<side>, if any."""
        best = [o for o in self.observations if o.side == side]
        return max(best, key=lambda o: o.side_confidence) if best else None

    def published(self, side: str) -> LegObservation | None:
        """The observation the node publishes on /<s>/legs/<side>: the person's leg
        whose best guess is ``side``, whatever its confidence (0.5 = no idea)."""
        best = [o for o in self.observations if o.guess == side]
        return max(best, key=lambda o: o.side_confidence) if best else None


def fit_cluster(cluster: Cluster, config: DetectorConfig) -> CircleFit | None:
    """The configured centre estimator on one cluster."""
    pts = cluster.points
    if config.centre_method == "gls":
        return fit_circle_gls(pts.xy, pts.covariances, config.leg_radius, config.radius_error_var,
                              gamma=config.gamma_c, max_iterations=config.max_iterations)
    if config.centre_method == "ls":
        return fit_circle_ls(pts.xy, config.leg_radius, gamma=config.gamma_c,
                             max_iterations=config.max_iterations)
    return fit_centroid(pts.xy, pts.covariances)


def centre_time(centre: np.ndarray, scan: Scan) -> float:
    """Time at which the beam swept the centre's bearing (interpolated sample index).

    Equals the middle sample's time for a fully visible leg, and stays right
    when part of the leg is hidden (the middle sample then is not the middle).
    """
    bearing = np.arctan2(centre[1], centre[0])
    offset = (bearing - scan.angle_min) / scan.angle_increment
    turn = 2.0 * np.pi / abs(scan.angle_increment)
    offset = offset % turn
    if offset > scan.size - 1 + 0.5 * (turn - scan.size):
        offset -= turn
    return float(scan.stamp + np.clip(offset, 0.0, max(scan.size - 1, 0)) * scan.time_increment)


def fits_noise_model(fit: CircleFit, gate: float) -> bool:
    """Chi-square test of a GLS fit: z^T Q^-1 z against chi-square(n - 2)."""
    dof = fit.n_points - 2
    if gate >= 1.0 or dof < 1 or not np.isfinite(fit.chi2):
        return True
    return fit.chi2 <= _chi2_quantile(gate, dof)


@lru_cache(maxsize=1024)
def _chi2_quantile(gate: float, dof: int) -> float:
    return float(chi2_distribution.ppf(gate, dof))


def _plausible(fit: CircleFit | None, cluster: Cluster, radius: float) -> bool:
    """A finite centre behind the points, within about one radius of them."""
    if fit is None or not (np.all(np.isfinite(fit.centre)) and np.all(np.isfinite(fit.covariance))):
        return False
    pts = cluster.points.xy
    nearest = float(np.min(np.hypot(*(pts - fit.centre).T)))
    behind = np.hypot(*fit.centre) > float(np.min(cluster.points.ranges))
    return behind and nearest <= 1.5 * radius + 0.02


class LegDetector:
    """``LegDetector(config).process(scan) -> list[LegObservation]``; stateful
    across scans of one sensor (left/right tracks, full stamps)."""

    def __init__(self, config: DetectorConfig) -> None:
        reason = config.check()
        if reason:
            raise ValueError(reason)
        self.config = config
        self.sides = SideClassifier(config.sides)
        self._stamps: dict[str, FullStampTracker] = {}

    def reconfigure(self, config: DetectorConfig) -> None:
        """New parameters (e.g. a polygon mapped through new extrinsics); tracks are kept."""
        reason = config.check()
        if reason:
            raise ValueError(reason)
        if config.sides != self.config.sides:
            self.sides = SideClassifier(config.sides)
        self.config = config

    def process(self, scan: Scan) -> list[LegObservation]:
        return self.detect(scan).observations

    def candidates(self, scan: Scan) -> list[LegObservation]:
        """Leg centres of one scan without sides (stateless)."""
        cfg = self.config
        pts = scan_points(scan, cfg.noise)
        if pts.size and len(cfg.polygon) >= 3:
            pts = pts.subset(inside_polygon(pts.xy, cfg.polygon))
        out = []
        for cluster in segment_clusters(pts, cfg.leg_radius, cfg.clustering, scan.size):
            fit = fit_cluster(cluster, cfg)
            if not _plausible(fit, cluster, cfg.leg_radius) or not fits_noise_model(fit, cfg.chi2_gate):
                continue
            out.append(LegObservation(scan.frame_id, "unknown", 0.0, centre_time(fit.centre, scan),
                                      fit.centre, fit.covariance, cluster.n_points, cfg.centre_method))
        return out

    def detect(self, scan: Scan) -> ScanDetections:
        reason = scan_is_usable(scan)
        if reason:
            return ScanDetections([], {}, f"scan from {scan.frame_id!r} ignored: {reason}")
        cands = self.candidates(scan)
        t_scan = scan.stamp + 0.5 * scan.size * scan.time_increment
        labels = self.sides.classify(np.array([o.centre for o in cands]).reshape(-1, 2), t_scan)
        obs = [o.with_side(side, conf, guess) for o, (side, conf, guess) in zip(cands, labels)]
        det = ScanDetections(obs, {})
        period = scan.scan_time if scan.scan_time > 0 else scan.size * scan.time_increment
        for side in SIDES:
            seen = det.side(side)
            if side not in self._stamps and period > 0:
                self._stamps[side] = FullStampTracker(period)
            if side in self._stamps:
                det.full_stamps[side] = self._stamps[side].update(seen.t if seen else None, t_scan)
        return det
