"""The detector over recordings of other sensors (lidar_driver.recording.reader reads
rosbag2, mcap and ROS 1 bags): per topic, how many scans, how many carried a
published leg pair, how many legs had a confident side."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from leg_detector.detection.detector import DetectorConfig, LegDetector
from leg_detector.shared.noise_model import NoiseModel
from lidar_driver.recording.reader import read_scans

REAL_CONFIG = DetectorConfig(leg_radius=0.06, noise=NoiseModel(range_noise_per_m=0.01, angle_noise_deg=0.05))
"""For the leg_tracker bags (Hokuyo-class lasers at knee height, 0.35 deg steps):
shins/knees ~6 cm radius; ~1 cm range noise per metre, so the chi-square gate
accepts real, not-quite-circular legs."""


@dataclass
class TopicCounts:
    scans: int = 0
    rejected: int = 0
    candidates: int = 0
    pair_scans: int = 0
    """Scans in which both legs of the person were published."""
    confident: int = 0
    """Published legs with a confident side (>= min_confidence)."""


@dataclass
class _Counter:
    config: DetectorConfig
    max_scans: int | None
    detectors: dict[str, LegDetector] = field(default_factory=dict)
    counts: dict[str, TopicCounts] = field(default_factory=dict)


def count_pairs(path: str | Path, config: DetectorConfig = REAL_CONFIG,
                max_scans: int | None = None) -> dict[str, TopicCounts]:
    """Run one detector per topic over the recording at ``path``."""
    state = _Counter(config, max_scans)
    for topic, scan in read_scans(path):
        c = state.counts.setdefault(topic, TopicCounts())
        if max_scans is not None and c.scans >= max_scans:
            continue
        det = state.detectors.setdefault(topic, LegDetector(config))
        found = det.detect(scan)
        c.scans += 1
        c.rejected += found.rejected is not None
        c.candidates += len(found.observations)
        published = [found.published(s) for s in ("left", "right")]
        c.pair_scans += all(o is not None for o in published)
        c.confident += sum(o is not None and o.side != "unknown" for o in published)
    return state.counts
