"""Detector output against simulator truth (lidar_driver.sim.truth.GroundTruth):
each observation's error against the true shin centre at the observation's own
time, side correctness, and what was not a leg.  Used by the tests and the bench."""
from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from leg_detector.detection.detector import DetectorConfig, LegDetector
from leg_detector.shared.observation import SIDES
from lidar_driver.scan import Scan
from lidar_driver.sim.truth import GroundTruth

LEG_MATCH = 0.05
"""An observation within this distance (m) of a true shin centre is that leg."""


@dataclass(frozen=True)
class SimRow:
    """One detection matched to the simulator's truth: true and labelled side, centre error, covariance, line of sight, shin speed."""
    sensor: str
    t: float
    true_side: int
    """0 left, 1 right, -1 not a leg (clutter, mixed cluster)."""
    side: str
    guess: str | None
    confidence: float
    error: np.ndarray
    """(2,) centre minus truth in the sensor frame (m)."""
    covariance: np.ndarray
    line_of_sight: np.ndarray
    """(2,) unit vector sensor -> true centre."""
    speed: float
    """true shin speed (m/s)."""


def evaluate(scans: Iterable[Scan], truth: GroundTruth, config: DetectorConfig) -> list[SimRow]:
    """Run one detector per sensor over ``scans`` and compare with ``truth``."""
    detectors: dict[str, LegDetector] = {}
    rows: list[SimRow] = []
    for scan in scans:
        det = detectors.setdefault(scan.frame_id, LegDetector(config))
        for o in det.process(scan):
            rows.append(_row(o, truth))
    return rows


def _row(o, truth: GroundTruth) -> SimRow:
    sensor_pose = truth.sensor_world_pose(o.sensor)
    yaw = sensor_pose[2]
    rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    world = np.array([truth.leg_position(s, [o.t])[0] for s in SIDES])
    local = (world - sensor_pose[:2]) @ rot          # rot^T (p - x)
    dist = np.hypot(*(local - o.centre).T)
    i = int(np.argmin(dist))
    true_side = i if dist[i] < LEG_MATCH else -1
    v = truth.leg_position(SIDES[i], [o.t + 1e-3])[0] - world[i]
    los = local[i] / max(np.hypot(*local[i]), 1e-12)
    return SimRow(o.sensor, o.t, true_side, o.side, o.guess, o.side_confidence, o.centre - local[i],
                  o.covariance, los, float(np.hypot(*v) / 1e-3))
