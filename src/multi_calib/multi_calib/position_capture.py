"""Cylinder positions from scans: one capture on request (live), explicit time
windows, or automatic segmentation of a whole recording into stationary
episodes seen by at least two sensors (paper: one second of data per position).
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from leg_detector.shared.noise_model import NoiseModel
from lidar_driver.scan import Scan
from multi_calib.cylinder_detection import (
    Blob,
    Candidate,
    DetectionParams,
    detect_in_blobs,
    judge_track,
    link_tracks,
    scan_blobs,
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

    def describe(self) -> str:
        """The position as one log line: window and, per sensor, points and scans."""
        seen = ", ".join(f"{o.sensor} ({o.n_points} pts, {o.n_scans} scans)" for o in self.observations)
        return f"position {self.index}: t = {self.window[0]:.2f} .. {self.window[1]:.2f} s, seen by {seen}"


def _observation(sensor: str, index: int, cand: Candidate) -> CylinderObservation:
    return CylinderObservation(sensor, index, cand.points, cand.covariances, (cand.t0, cand.t1), cand.n_scans)


def _choose(sensor: str, cands: Sequence[Candidate], rejections: Sequence[str], n_scans: int
            ) -> Candidate | str:
    if len(cands) == 1:
        return cands[0]
    if len(cands) > 1:
        where = "; ".join(f"({c.centre[0]:.2f}, {c.centre[1]:.2f}) m r={c.radius:.3f}" for c in cands)
        return f"{sensor}: {len(cands)} stationary objects match the cylinder ({where}); remove all but one"
    why = "; ".join(rejections) if rejections else "no cluster of the cylinder's size"
    return f"{sensor}: no cylinder in {n_scans} scans ({why})"


def assemble(index: int, window: tuple[float, float], per_sensor: Mapping[str, Candidate | str]
             ) -> CapturedPosition:
    """A position from each sensor's verdict; CalibrationError unless >= 2 sensors saw it."""
    obs = [_observation(s, index, v) for s, v in per_sensor.items() if isinstance(v, Candidate)]
    notes = [v for v in per_sensor.values() if isinstance(v, str)]
    if len(obs) < 2:
        seen = [o.sensor for o in obs] or ["no sensor"]
        raise CalibrationError(f"position {index} was seen by {' and '.join(seen)} only; a position needs "
                               f"at least two sensors. " + " | ".join(notes))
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

    def __init__(self, sensors: Sequence[str], radius: float, noise: NoiseModel,
                 params: DetectionParams = DetectionParams()) -> None:
        self.sensors = list(sensors)
        self.radius, self.noise, self.params = radius, noise, params
        self.times: dict[str, list[float]] = {s: [] for s in sensors}
        self.blobs: dict[str, list[list[Blob]]] = {s: [] for s in sensors}

    def add(self, sensor: str, scan: Scan) -> None:
        """Record the circle-like blobs of one scan of ``sensor``."""
        self.times[sensor].append(scan.stamp)
        self.blobs[sensor].append(scan_blobs(scan, self.radius, self.noise, self.params))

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
        for t0, t1, _ in intervals:
            if t1 - t0 < min_duration:
                notes.append(f"t = {t0:.2f} .. {t1:.2f} s: sensors overlap for only {t1 - t0:.2f} s "
                             f"(< {min_duration} s)")
                continue
            verdicts: dict[str, Candidate | str] = {}
            for s in self.sensors:
                det = detect_in_blobs(self.in_window(s, t0, t1), self.radius, self.params)
                verdicts[s] = _choose(s, det.candidates, det.rejections, det.n_scans)
            try:
                positions.append(assemble(len(positions), (t0, t1), verdicts))
            except CalibrationError as exc:
                notes.append(f"t = {t0:.2f} .. {t1:.2f} s: {exc}")
        return positions, notes
