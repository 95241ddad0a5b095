"""The whole offline chain on a stream of scans, calling the same cores as the
nodes in the same order: per-sensor leg detection (leg_detector) ->
combination (eq. 24-25) -> side association -> spline smoothing (eq. 26-39)
per leg -> contacts -> gait parameters."""
from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gait_fusion.core.association import AssociationConfig, AssociationReport, associate
from gait_fusion.core.combination import LEFT, RIGHT, UNKNOWN, FusedObservations, combine, combine_arrays, sensor_index
from gait_fusion.core.gait_parameters import StepParameters, WalkSummary, step_parameters, summarise
from gait_fusion.core.spline import SplineSmoother, SplineTrajectory
from gait_fusion.core.steps import Contact, StepConfig, detect_contacts
from gait_fusion.live.published import MIN_CONFIDENCE, received, received_times
from leg_detector.detection.detector import DetectorConfig, LegDetector, ScanDetections, detect_sensors
from leg_detector.detection.walkway import polygon_in_sensor_frame
from leg_detector.shared.config import SharedConfig
from leg_detector.shared.frames import Pose2D
from leg_detector.shared.observation import LegObservation
from lidar_driver.scan import Scan

SIDE_OF = {LEFT: "left", RIGHT: "right"}


@dataclass
class FusionConfig:
    """Settings of the offline fusion: spline smoother, side association, step detection."""
    smoother: SplineSmoother = field(default_factory=SplineSmoother)
    association: AssociationConfig = field(default_factory=AssociationConfig)
    steps: StepConfig = field(default_factory=StepConfig)


@dataclass
class GaitResult:
    """Everything gait_offline computes from a recording: fused observations, association, trajectories, contacts, steps, summary."""
    observations: FusedObservations
    association: AssociationReport
    trajectories: dict[str, SplineTrajectory]
    contacts: list[Contact]
    steps: list[StepParameters]
    summary: dict[str, WalkSummary]
    scans: int = 0
    ignored_scans: int = 0
    measured_noise: dict[str, dict[str, Any]] = field(default_factory=dict)
    """sensor -> the detector's measured noise model at the end (NoiseEstimate.as_dict); empty when given"""
    people: dict[str, dict[str, Any]] = field(default_factory=dict)
    """sensor -> {walker_scans, several_people_scans, several_people_spans ([first, last] data
    times of the stretches of such scans)}: scans with a confirmed walker and, of them,
    those with a second walker in view (leg_detector SideClassifier.walker_scans / several_scans)"""
    scene: dict[str, dict[str, int]] = field(default_factory=dict)
    """sensor -> {scans, moving_scans}: its scans and those in which its scene moved (a sensor
    carried by a moving robot: leg_detector.detection.scene_motion)"""


def detectors_for(shared: SharedConfig, sensors: Iterable[str] | None = None) -> dict[str, LegDetector]:
    """One detector per sensor, the walkway polygon mapped into its frame."""
    out = {}
    walkway = shared.walkway_polygon()
    for s in sensors if sensors is not None else shared.sensors:
        polygon = polygon_in_sensor_frame(walkway, shared.pose_of(s)) if len(walkway) else np.zeros((0, 2))
        out[s] = LegDetector(DetectorConfig(sensor=s, leg_radius=shared.leg_radius, noise=shared.noise_of(s),
                                            noise_source=shared.noise_source, radius_source=shared.radius_source,
                                            polygon=polygon, range_bias=shared.range_bias.get(s, 0.0)))
    return out


BATCH_SCANS = 4096
"""Scans detected per batch (all sensors together): large enough that the
detector core's fixed cost per call (~6 ms here: the fits' iterations are a
few hundred small numpy calls whatever the batch) is spread over ~1300 scans
per sensor, small enough to keep the progress line moving (~2 min of
three-sensor data per batch) and the batch's arrays at a few tens of MB."""


def _batches(scans: Iterable[Scan], size: int) -> Iterator[list[Scan]]:
    batch: list[Scan] = []
    for scan in scans:
        batch.append(scan)
        if len(batch) >= size:
            yield batch
            batch = []
    if batch:
        yield batch


def detect_batch(scans: list[Scan], detectors: dict[str, LegDetector]) -> list[ScanDetections | None]:
    """Each scan's detections (None for a sensor without a detector): every
    sensor's scans go through its detector in their order (leg_detector's
    detect_sensors: the sensors' clusters and fits in one batch), so the result
    is that of feeding the scans one by one."""
    by_sensor: dict[str, list[int]] = {}
    for k, scan in enumerate(scans):
        by_sensor.setdefault(scan.frame_id, []).append(k)
    work = [(detectors[sensor], idx) for sensor, idx in by_sensor.items() if sensor in detectors]
    out: list[ScanDetections | None] = [None] * len(scans)
    for (_, idx), found in zip(work, detect_sensors([(det, [scans[k] for k in idx]) for det, idx in work])):
        for k, f in zip(idx, found):
            out[k] = f
    return out


def _detections(scans: Iterable[Scan], detectors: dict[str, LegDetector], progress: Callable[[Scan], None] | None,
                batch: int, counts: list[int]) -> Iterator[ScanDetections]:
    """Each scan's detections (a sensor without a detector: none), ``batch``
    scans at a time; ``counts`` = [scans, ignored scans] so far."""
    for chunk in _batches(scans, batch):
        for scan, found in zip(chunk, detect_batch(chunk, detectors)):
            counts[0] += 1
            if found is None:
                counts[1] += 1
                continue
            counts[1] += bool(found.rejected)
            yield found
            if progress is not None:
                progress(scan)


def detect_all(scans: Iterable[Scan], detectors: dict[str, LegDetector],
               progress: Callable[[Scan], None] | None = None,
               with_unknown: bool = True, batch: int = BATCH_SCANS) -> tuple[list[LegObservation], int, int]:
    """Leg observations of every scan from a known sensor, exactly as
    gait_fusion_node receives them (published.received: every leg of the
    tracked person on its best-guess topic, 'unknown' below the decoder's
    confidence, ``guess`` = the topic).  ``with_unknown=False`` keeps only the
    confidently labelled ones.  ``batch`` scans are detected at a time (1 = the
    live node's scan-by-scan path; the result is the same)."""
    counts = [0, 0]
    obs = [o for found in _detections(scans, detectors, progress, batch, counts) for o in received(found)
           if with_unknown or o.side != "unknown"]
    return obs, counts[0], counts[1]


def detect_fused(scans: Iterable[Scan], detectors: dict[str, LegDetector], poses: dict[str, Pose2D],
                 progress: Callable[[Scan], None] | None = None,
                 batch: int = BATCH_SCANS) -> tuple[FusedObservations, int, int]:
    """``combine(detect_all(scans, detectors)[0], poses)`` without the per-leg
    objects in between: the published legs' fields gathered as columns, the
    subscriber's nanosecond stamps and side decoding (published.as_received)
    applied to the arrays with the same arithmetic, then combine_arrays."""
    counts = [0, 0]
    rows = [(side, o) for found in _detections(scans, detectors, progress, batch, counts)
            for side, o in found.publications()]
    if not rows:
        return combine([], poses), counts[0], counts[1]
    sensors, index = sensor_index((o.sensor for _, o in rows), poses)
    codes = {"left": LEFT, "right": RIGHT}
    confidence = np.array([o.side_confidence for _, o in rows], dtype=np.float64)
    topic = np.array([codes[side] for side, _ in rows], dtype=np.int8)
    fused = combine_arrays(received_times(np.array([o.t for _, o in rows], dtype=np.float64)),
                           np.array([o.centre for _, o in rows], dtype=np.float64).reshape(-1, 2),
                           np.array([o.covariance for _, o in rows], dtype=np.float64).reshape(-1, 2, 2),
                           np.where(confidence >= MIN_CONFIDENCE, topic, UNKNOWN).astype(np.int8),
                           np.array([index[o.sensor] for _, o in rows], dtype=np.int16), sensors, poses,
                           topic, confidence)
    return fused, counts[0], counts[1]


def fuse(fused: FusedObservations, cfg: FusionConfig) -> tuple[FusedObservations, AssociationReport,
                                                                dict[str, SplineTrajectory]]:
    """Associate the fused observations with the legs and fit each leg's smoothing spline (section III-E)."""
    kept, report = associate(fused, cfg.association)
    trajectories = {}
    for code, name in SIDE_OF.items():
        leg = kept.of_side(code)
        if len(leg) >= 2:
            trajectories[name] = cfg.smoother.fit(leg.t, leg.centre, leg.covariance)
    return kept, report, trajectories


def gait_from_trajectories(trajectories: dict[str, SplineTrajectory], cfg: StepConfig
                           ) -> tuple[list[Contact], list[StepParameters], dict[str, WalkSummary]]:
    """Contacts of both legs' trajectories in time order, their step parameters and the walk summary (both, left, right)."""
    other = {"left": trajectories.get("right"), "right": trajectories.get("left")}
    contacts = sorted((c for side, tr in trajectories.items()
                       for c in detect_contacts(tr, side, cfg, other=other.get(side))), key=lambda c: c.t)
    steps = step_parameters(contacts)
    summary = {"both": summarise(steps), "left": summarise(steps, "left"), "right": summarise(steps, "right")}
    return contacts, steps, summary


def run(scans: Iterable[Scan], shared: SharedConfig, cfg: FusionConfig = FusionConfig(),
        progress: Callable[[Scan], None] | None = None, batch: int = BATCH_SCANS) -> GaitResult:
    """The offline pipeline on ``scans``: detect, combine in the reference frame, fuse, then contacts and gait parameters."""
    poses = {s: shared.pose_of(s) for s in shared.sensors}
    detectors = detectors_for(shared)
    fused, n, ignored = detect_fused(scans, detectors, poses, progress, batch)
    kept, report, trajectories = fuse(fused, cfg)
    contacts, steps, summary = gait_from_trajectories(trajectories, cfg.steps)
    noise = {s: d.noise_estimate.as_dict() for s, d in detectors.items() if d.noise_estimate is not None}
    people = {s: {"walker_scans": d.sides.walker_scans, "several_people_scans": d.sides.several_scans,
                  "several_people_spans": [list(span) for span in d.sides.several_spans]}
              for s, d in detectors.items()}
    scene = {s: {"scans": d.scene.scans, "moving_scans": d.scene.moving_scans} for s, d in detectors.items()}
    return GaitResult(kept, report, trajectories, contacts, steps, summary, n, ignored, noise, people, scene)
