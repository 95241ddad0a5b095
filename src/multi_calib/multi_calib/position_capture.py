"""Cylinder positions from scans: one capture on request (live), explicit time
windows, or automatic segmentation of a whole recording into stationary
episodes seen by at least two sensors (paper: one second of data per position).
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from leg_detector.detection.clustering import ClusteringParams, segment_clusters
from leg_detector.detection.scan_points import scan_points
from leg_detector.shared.noise_model import NoiseModel
from lidar_driver.scan import Scan
from multi_calib.cylinder_detection import (
    Blob,
    Candidate,
    DetectionParams,
    detect_in_blobs,
    fit_circle_free,
    judge_track,
    link_tracks,
    scan_blobs,
    trim_edge_points,
)
from multi_calib.observation import CalibrationError, CylinderObservation


@dataclass(frozen=True)
class CapturedPosition:
    """One still position of the cylinder: its capture window and every sensor's observation of it."""
    index: int
    window: tuple[float, float]
    observations: list[CylinderObservation]
    notes: list[str] = field(default_factory=list)
    """Why a sensor did not contribute."""

    @property
    def sensors(self) -> list[str]:
        """The sensors that saw the cylinder at this position."""
        return [o.sensor for o in self.observations]

    def describe(self, t_ref: float = 0.0) -> str:
        """The position as one log line: window (s after ``t_ref``, e.g. the first scan,
        as ``--window`` takes it) and, per sensor, points and scans."""
        seen = ", ".join(f"{o.sensor} ({o.n_points} pts, {o.n_scans} scans)" for o in self.observations)
        return (f"position {self.index}: t = {self.window[0] - t_ref:.2f} .. {self.window[1] - t_ref:.2f} s, "
                f"seen by {seen}")


def _observation(sensor: str, index: int, cand: Candidate) -> CylinderObservation:
    return CylinderObservation(sensor, index, cand.points, cand.covariances, (cand.t0, cand.t1), cand.n_scans)


def _choose(sensor: str, cands: Sequence[Candidate], rejections: Sequence[str], n_scans: int
            ) -> Candidate | str:
    if len(cands) == 1:
        return cands[0]
    if len(cands) > 1:
        where = "; ".join(f"({c.centre[0]:.2f}, {c.centre[1]:.2f}) m r={c.radius:.3f}" for c in cands)
        return f"{sensor}: {len(cands)} stationary objects match the cylinder ({where}); remove all but one"
    why = listed(rejections) if rejections else "no cluster of the cylinder's size"
    return f"{sensor}: no cylinder in {n_scans} scans ({why})"


REASONS_LISTED = 3
"""rejections named one by one in a message; the rest are counted"""


def listed(reasons: Sequence[str], first: int = REASONS_LISTED, sep: str = "; ") -> str:
    """The first ``first`` reasons joined, then '... and N more'."""
    more = len(reasons) - first
    return sep.join(reasons[:first]) + (f"{sep}and {more} more" if more > 0 else "")


def assemble(index: int, window: tuple[float, float], per_sensor: Mapping[str, Candidate | str]
             ) -> CapturedPosition:
    """A position from each sensor's verdict; CalibrationError unless >= 2 sensors saw it."""
    obs = [_observation(s, index, v) for s, v in per_sensor.items() if isinstance(v, Candidate)]
    notes = [v for v in per_sensor.values() if isinstance(v, str)]
    if len(obs) < 2:
        seen = f"by {obs[0].sensor} only" if obs else "by no sensor"
        raise CalibrationError(f"position {index} was seen {seen}; a position needs at least two sensors. "
                               + listed(notes, sep=" | "))
    return CapturedPosition(index, window, obs, notes)


def capture_position(index: int, scans: Mapping[str, Sequence[Scan]], radius: float, noise: NoiseModel,
                     params: DetectionParams = DetectionParams()) -> CapturedPosition:
    """Live capture: the cylinder in each sensor's recent scans."""
    verdicts: dict[str, Candidate | str] = {}
    t0, t1 = np.inf, -np.inf
    for sensor, sensor_scans in scans.items():
        if sensor_scans:
            t0, t1 = min(t0, sensor_scans[0].stamp), max(t1, sensor_scans[-1].stamp)
        blobs = [scan_blobs(s, radius, noise, params) for s in sensor_scans]
        det = detect_in_blobs(blobs, radius, params)
        verdicts[sensor] = _choose(sensor, det.candidates, det.rejections, det.n_scans) if sensor_scans \
            else f"{sensor}: no scans received"
    return assemble(index, (float(t0), float(t1)), verdicts)


class BlobTimeline:
    """Cylinder-like blobs of every sensor over a recording, scan by scan
    (the scans themselves are not kept)."""

    def __init__(self, sensors: Sequence[str], radius: float, noise: NoiseModel | Mapping[str, NoiseModel],
                 params: DetectionParams = DetectionParams()) -> None:
        self.sensors = list(sensors)
        self.radius, self.params = radius, params
        self.noise = noise if isinstance(noise, NoiseModel) else next(iter(noise.values()), NoiseModel())
        """The first sensor's model (a single model when one is given)."""
        self.noise_by_sensor = {s: noise if isinstance(noise, NoiseModel) else noise.get(s, self.noise)
                                for s in self.sensors}
        """Each sensor's own noise model (sensors of different models in one calibration)."""
        self.times: dict[str, list[float]] = {s: [] for s in sensors}
        self.blobs: dict[str, list[list[Blob]]] = {s: [] for s in sensors}
        self.first = float("nan")
        """the first scan's stamp: the notes give times from it (as ``--window`` takes them)"""

    def add(self, sensor: str, scan: Scan) -> None:
        """Record the circle-like blobs of one scan of ``sensor``."""
        self.first = scan.stamp if not self.first <= scan.stamp else self.first
        self.times[sensor].append(scan.stamp)
        self.blobs[sensor].append(scan_blobs(scan, self.radius, self.noise_by_sensor[sensor], self.params))

    def span(self) -> tuple[float, float]:
        """(first, last) scan stamp over every sensor."""
        stamps = [t for ts in self.times.values() for t in ts]
        if not stamps:
            raise CalibrationError("no scans")
        return min(stamps), max(stamps)

    def in_window(self, sensor: str, t0: float, t1: float) -> list[list[Blob]]:
        """The blobs of ``sensor``'s scans stamped in [t0, t1], per scan."""
        return [b for t, b in zip(self.times[sensor], self.blobs[sensor]) if t0 <= t <= t1]

    def windows(self, windows: Iterable[tuple[float, float]]) -> list[CapturedPosition]:
        """Explicit time windows, one position each."""
        out = []
        for k, (t0, t1) in enumerate(windows):
            verdicts = {}
            for s in self.sensors:
                det = detect_in_blobs(self.in_window(s, t0, t1), self.radius, self.params)
                verdicts[s] = _choose(s, det.candidates, det.rejections, det.n_scans)
            out.append(assemble(k, (t0, t1), verdicts))
        return out

    def episodes(self, sensor: str, min_duration: float) -> list[Candidate]:
        """Stationary cylinder episodes of one sensor lasting >= ``min_duration``."""
        tracks = link_tracks(self.blobs[sensor], self.params.max_spread, self.params.max_gap)
        out = []
        for tr in tracks:
            if len(tr) >= self.params.min_scans and tr[-1].time - tr[0].time >= min_duration:
                verdict = judge_track(tr, self.radius, self.params)
                if isinstance(verdict, Candidate):
                    out.append(verdict)
        return out

    def segment(self, min_duration: float = 1.0) -> tuple[list[CapturedPosition], list[str]]:
        """Positions = time intervals >= ``min_duration`` in which >= 2 sensors
        each have one stationary episode; also the notes on skipped intervals."""
        eps = {s: self.episodes(s, min_duration) for s in self.sensors}
        cuts = sorted({t for es in eps.values() for e in es for t in (e.t0, e.t1)})
        intervals: list[tuple[float, float, frozenset[int]]] = []
        for a, b in zip(cuts[:-1], cuts[1:]):
            mid = 0.5 * (a + b)
            active = frozenset(i for i, s in enumerate(self.sensors)
                               if any(e.t0 <= mid <= e.t1 for e in eps[s]))
            if len(active) >= 2:
                if intervals and intervals[-1][1] == a and intervals[-1][2] <= active | intervals[-1][2]:
                    intervals[-1] = (intervals[-1][0], b, intervals[-1][2] | active)
                else:
                    intervals.append((a, b, active))
        positions: list[CapturedPosition] = []
        notes: list[str] = []
        ref = self.first if np.isfinite(self.first) else 0.0
        for t0, t1, _ in intervals:
            if t1 - t0 < min_duration:
                notes.append(f"t = {t0 - ref:.2f} .. {t1 - ref:.2f} s: sensors overlap for only {t1 - t0:.2f} s "
                             f"(< {min_duration} s)")
                continue
            verdicts: dict[str, Candidate | str] = {}
            for s in self.sensors:
                det = detect_in_blobs(self.in_window(s, t0, t1), self.radius, self.params)
                verdicts[s] = _choose(s, det.candidates, det.rejections, det.n_scans)
            try:
                positions.append(assemble(len(positions), (t0, t1), verdicts))
            except CalibrationError as exc:
                notes.append(f"t = {t0 - ref:.2f} .. {t1 - ref:.2f} s: {exc}")
        return positions, notes


SURVEY_RADIUS = 0.3
"""m: the radius of the survey's clustering (chords up to 2 x 0.3 + 0.03 m), above any calibration cylinder"""
SAME_OBJECT = 0.2
"""relative radius difference below which two surveyed episodes count as one kind of object
(under realistic scan effects one cylinder's episodes scatter by 10-30 %)"""


@dataclass(frozen=True)
class RoundObject:
    """A stationary round object one sensor saw, with its free-fit radius."""
    sensor: str
    radius: float
    sd: float
    t0: float
    t1: float


class RadiusSurvey:
    """Which radius the stationary round objects of a recording have, whatever the
    configured cylinder radius: clusters of any width up to 2 SURVEY_RADIUS, each
    placed at its algebraic circle centre (no known radius, no trimming), linked
    into tracks as BlobTimeline does,
    kept when stationary (``max_spread``) for ``min_duration``; each track's
    stacked points get a free-radius fit (_robust_free_fit: Kasa's algebraic fit,
    the noise-weighted geometric fit of cylinder_detection.fit_circle_free, edge
    artefacts trimmed).  For the message that names the radius the data show when
    no cylinder of the given radius is found.  A limit: with mixed pixels and
    copied edge samples (sim_record --effects realistic) the radius reads 0-30 %
    high (a 0.10 m cylinder: 0.10-0.13 m); the message is a hint, not a
    measurement."""

    def __init__(self, sensors: Sequence[str], noise: NoiseModel, params: DetectionParams = DetectionParams()
                 ) -> None:
        self.sensors, self.noise, self.params = list(sensors), noise, params
        self.blobs: dict[str, list[list[Blob]]] = {s: [] for s in sensors}

    def add(self, sensor: str, scan: Scan) -> None:
        """Record the clusters of one scan of ``sensor`` with their algebraic (free-radius) centres."""
        pts = scan_points(scan, self.noise)
        width = 2.0 * SURVEY_RADIUS + 0.03
        cp = ClusteringParams(min_points=5, max_width=width, max_pair_width=width, max_residual_rms=np.inf)
        blobs = []
        for cl in segment_clusters(pts, SURVEY_RADIUS, cp, scan_size=scan.size):
            centre, _ = _kasa(cl.xy)
            if np.all(np.isfinite(centre)):
                blobs.append(Blob(float(np.median(cl.points.times)), centre, cl.xy, cl.points.covariances))
        self.blobs[sensor].append(blobs)

    def objects(self, min_duration: float) -> list[RoundObject]:
        """Every stationary round object of every sensor (radius in [0.005, SURVEY_RADIUS] m)."""
        out = []
        for s in self.sensors:
            for tr in link_tracks(self.blobs[s], self.params.link_gate, self.params.max_gap):
                if len(tr) < self.params.min_scans or tr[-1].time - tr[0].time < min_duration:
                    continue
                centres = np.array([b.centre for b in tr])
                if np.max(np.hypot(*(centres - np.median(centres, axis=0)).T)) > self.params.max_spread:
                    continue
                fit = _robust_free_fit(tr)
                if fit is not None and 0.005 <= fit[1] <= SURVEY_RADIUS and fit[2] < 0.2 * fit[1]:
                    out.append(RoundObject(s, float(fit[1]), float(fit[2]), tr[0].time, tr[-1].time))
        return out


def _robust_free_fit(track: Sequence[Blob], rounds: int = 5) -> tuple[np.ndarray, float, float] | None:
    """Free-radius fit of a track's stacked points (Kasa's start, then fit_circle_free),
    refitted after each scan's cluster is trimmed of its edge artefacts at the current
    radius (cylinder_detection.trim_edge_points: mixed pixels, copied samples) until the
    radius settles (0.1 mm)."""
    points = np.concatenate([b.points for b in track])
    covariances = np.concatenate([b.covariances for b in track])
    fit = fit_circle_free(points, *_kasa(points), covariances=covariances)
    for _ in range(rounds):
        if fit is None or not 0.0 < fit[1] <= SURVEY_RADIUS:
            return None
        kept = [(b.points[t[0]], b.covariances[t[0]]) for b in track if len(b.points) >= 5
                for t in [trim_edge_points(b.points, fit[1], b.covariances)] if t is not None]
        if not kept:
            return None
        points = np.concatenate([k[0] for k in kept])
        refit = fit_circle_free(points, *_kasa(points), covariances=np.concatenate([k[1] for k in kept]))
        settled = refit is not None and abs(refit[1] - fit[1]) < 1e-4
        fit = refit
        if settled:
            break
    return fit


def _kasa(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Algebraic circle fit (Kasa): |p|^2 = 2 a.p + c, centre a, radius sqrt(c + |a|^2)."""
    design = np.column_stack((2.0 * points, np.ones(len(points))))
    (a, b, c), *_ = np.linalg.lstsq(design, np.einsum("ij,ij->i", points, points), rcond=None)
    return np.array([a, b]), float(np.sqrt(max(c + a * a + b * b, 0.0)))


def radius_groups(objects: Sequence[RoundObject]) -> list[tuple[float, dict[str, int]]]:
    """The objects grouped by radius (within SAME_OBJECT of each other, sorted by radius):
    (median radius, episodes per sensor), the group seen by the most sensors, then
    the most episodes, first."""
    groups: list[list[RoundObject]] = []
    for o in sorted(objects, key=lambda o: o.radius):
        if groups and o.radius <= groups[-1][0].radius * (1.0 + SAME_OBJECT):
            groups[-1].append(o)
        else:
            groups.append([o])
    out = []
    for g in groups:
        counts: dict[str, int] = {}
        for o in g:
            counts[o.sensor] = counts.get(o.sensor, 0) + 1
        out.append((float(np.median([o.radius for o in g])), counts))
    return sorted(out, key=lambda rc: (-len(rc[1]), -sum(rc[1].values())))


def radius_hint(objects: Sequence[RoundObject], radius: float, params: DetectionParams = DetectionParams()
                ) -> str | None:
    """'the data show stationary round objects of radius R m (...)' when the objects
    seen by the most sensors have a radius outside the cylinder gate around
    ``radius``; None when they agree with it or there are none."""
    groups = radius_groups(objects)
    if not groups:
        return None
    best, counts = groups[0]
    if abs(best - radius) <= params.max_radius_tolerance:
        return None
    seen = ", ".join(f"{s} {n}" for s, n in sorted(counts.items()))
    others = "; ".join(f"{r:.3f} m ({', '.join(f'{s} {n}' for s, n in sorted(c.items()))})" for r, c in groups[1:3])
    return (f"the data show stationary round objects of radius {best:.3f} m (episodes: {seen})"
            + (f", also {others}" if others else "")
            + f", but cylinder_radius is {radius:.3f} m: set cylinder_radius to the cylinder's measured radius")
