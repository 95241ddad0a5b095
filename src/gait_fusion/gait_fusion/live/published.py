"""What gait_fusion_node receives from one leg detector, without DDS.

The detector node publishes, per scan, ``ScanDetections.publications()``: the
backfill (the person's legs held before the pair was confirmed, labelled now)
and per side ``published(side)`` (every leg of the tracked person on its
best-guess topic, with the confidence in covariance[21]); gait_fusion_node decodes it with
``leg_detector.ros.observation_msg.observation_from_msg``: below ``min_confidence``
the side becomes 'unknown' and ``guess`` is the topic's side, and the stamp is
rounded to the nanosecond.  The offline pipeline feeds the association exactly
this, so live and offline agree by construction (checked against the real
message round trip in test_gait_fusion_published.py).
"""
from __future__ import annotations

from typing import cast

import numpy as np

from leg_detector.detection.detector import ScanDetections
from leg_detector.shared.observation import LegObservation, Side
from leg_detector.sides.classifier import SideParams
from lidar_driver.scan import seconds_to_stamp, stamp_to_seconds

MIN_CONFIDENCE = SideParams().min_confidence
"""The decoder's default threshold (observation_msg.MIN_CONFIDENCE, same source)."""


def as_received(obs: LegObservation, topic_side: str, min_confidence: float = MIN_CONFIDENCE) -> LegObservation:
    """``obs`` published on /<s>/legs/<topic_side>, as the subscriber decodes it."""
    sec, nsec = seconds_to_stamp(obs.t)
    side = cast(Side, topic_side if obs.side_confidence >= min_confidence else "unknown")
    return LegObservation(obs.sensor, side, obs.side_confidence, stamp_to_seconds(sec, nsec), obs.centre,
                          obs.covariance, obs.n_points, obs.method, topic_side)


def received(found: ScanDetections, min_confidence: float = MIN_CONFIDENCE) -> list[LegObservation]:
    """Everything one scan's detections put on /<s>/legs/left and /<s>/legs/right
    (``ScanDetections.publications``: the backfill of earlier legs first), decoded."""
    return [as_received(obs, side, min_confidence) for side, obs in found.publications()]


def received_times(t: np.ndarray) -> np.ndarray:
    """The stamps' decoded times (as_received: seconds_to_stamp then
    stamp_to_seconds) of an array of times, with the same arithmetic: nanoseconds
    rounded half to even, then float(sec) + float(nanosec) * 1e-9."""
    ns = np.round(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64)
    return (ns // 1_000_000_000).astype(np.float64) + (ns % 1_000_000_000).astype(np.float64) * 1e-9
