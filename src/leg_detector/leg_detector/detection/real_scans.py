"""The detector over recordings of other sensors (lidar_driver.recording.reader reads
rosbag2, mcap and ROS 1 bags): per topic, how many scans, how many carried a
published leg pair, how many legs had a confident side, the measured noise and
the chi-square gate's record."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from leg_detector.detection.detector import DetectorConfig, LegDetector
from lidar_driver.recording import read_scans
from lidar_driver.scan import Scan

REAL_CONFIG = DetectorConfig()
"""The defaults: the noise measured from each topic's own scans
(leg_detector.shared.noise_estimation), the robust GLS."""


@dataclass
class TopicCounts:
    """Per-topic tallies of a detector run on a real recording: scans, rejections, candidates, pair and confident scans."""
    scans: int = 0
    rejected: int = 0
    candidates: int = 0
    pair_scans: int = 0
    """Scans in which both legs of the person were published (then, or with a later
    scan's backfill; a leg withheld and never published does not count)."""
    confident: int = 0
    """Published legs with a confident side (>= min_confidence)."""
    noise: dict[str, object] = field(default_factory=dict)
    """The measured noise (NoiseEstimate.as_dict), empty when not measured."""
    gate: dict[str, float | int] = field(default_factory=dict)
    """LegDetector.gate_summary: plausible fits, share passed, residual scale."""
    warning: str | None = None
    """LegDetector.gate_report at the end."""


@dataclass
class _Counter:
    config: DetectorConfig
    max_scans: int | None
    detectors: dict[str, LegDetector] = field(default_factory=dict)
    counts: dict[str, TopicCounts] = field(default_factory=dict)
    seen_in: dict[str, dict[float, int]] = field(default_factory=dict)
    """per topic: the index of the scan each observation was seen in, by stamp"""
    sides_of_scan: dict[str, dict[int, set[str]]] = field(default_factory=dict)
    """per topic: the published topic sides of each scan's own legs (then or with a later backfill)"""


BATCH = 512
"""Scans per ``detect_many`` call (the batched path gives the per-scan answer exactly)."""


def count_pairs(path: str | Path, config: DetectorConfig = REAL_CONFIG,
                max_scans: int | None = None) -> dict[str, TopicCounts]:
    """Run one detector per topic over the recording at ``path``."""
    state = _Counter(config, max_scans)
    waiting: dict[str, list[Scan]] = {}
    for topic, scan in read_scans(path):
        c = state.counts.setdefault(topic, TopicCounts())
        if max_scans is not None and c.scans + len(waiting.get(topic, ())) >= max_scans:
            continue
        batch = waiting.setdefault(topic, [])
        batch.append(scan)
        if len(batch) >= BATCH:
            _count(state, topic, batch)
            batch.clear()
    for topic, batch in waiting.items():
        _count(state, topic, batch)
    for topic, det in state.detectors.items():
        c = state.counts[topic]
        c.pair_scans = sum(len(sides) == 2 for sides in state.sides_of_scan.get(topic, {}).values())
        c.noise = det.noise_estimate.as_dict() if det.noise_estimate is not None else {}
        c.gate, c.warning = det.gate_summary(), det.gate_report()
    return state.counts


def _count(state: _Counter, topic: str, scans: list[Scan]) -> None:
    """Detect ``scans`` (``topic``'s next ones, in order) and tally them."""
    c = state.counts[topic]
    det = state.detectors.setdefault(topic, LegDetector(state.config))
    seen_in = state.seen_in.setdefault(topic, {})
    sides_of_scan = state.sides_of_scan.setdefault(topic, {})
    for found in det.detect_many(scans):
        c.scans += 1
        c.rejected += found.rejected is not None
        c.candidates += len(found.observations)
        seen_in.update((o.t, c.scans - 1) for o in found.observations)
        for side, o in found.publications():
            sides_of_scan.setdefault(seen_in.get(o.t, c.scans - 1), set()).add(side)
            c.confident += o.side != "unknown"
