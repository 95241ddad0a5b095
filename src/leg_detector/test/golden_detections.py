"""Frozen detector output on fixed recordings, to prove that a faster
implementation gives the same answer as the per-scan code it replaced.

    python src/leg_detector/test/golden_detections.py   # rewrites data/golden_detections.npz

Run only against a commit whose detector is the reference (it was generated
from commit 40dc5b8, the per-scan implementation before batching).
"""
from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path

import numpy as np

from leg_detector.detection.detector import LegDetector, ScanDetections
from leg_detector.detection.real_scans import REAL_CONFIG
from leg_detector.shared.config import SharedConfig, load_yaml_params
from lidar_driver.recording import read_scans

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]
GOLDEN = HERE / "data" / "golden_detections.npz"
SHIPPED = ROOT / "data" / "sim" / "triangle_normal" / "triangle_normal.mcap"
REAL = Path(os.environ.get("GAIT_REAL_SCANS", "/work/shared/data/real-scans/leg_tracker"))
REAL_BAGS = ("positive_1.bag", "negative_2_three_lasers.bag")
REAL_MAX_SCANS = 400
SIDE_CODE = {"left": 0, "right": 1, "unknown": 2, None: 3}
METHODS = ("gls", "ls", "centroid")


def shipped_detectors(method: str) -> dict[str, LegDetector]:
    from gait_fusion.offline.pipeline import detectors_for  # only for the shipped config's polygons
    shared = SharedConfig.from_params(load_yaml_params([ROOT / "config" / "triangle.yaml"], "gait_fusion"))
    dets = detectors_for(shared)
    return {s: LegDetector(replace(d.config, centre_method=method)) for s, d in dets.items()}


def cases() -> dict[str, tuple[list, dict[str, LegDetector] | None]]:
    """name -> (scans as (key, Scan), detectors by key or None = one REAL_CONFIG detector per topic)."""
    out = {}
    shipped = [(s.frame_id, s) for _, s in read_scans(SHIPPED)]
    for m in METHODS:
        out[f"shipped_{m}"] = (shipped, shipped_detectors(m))
    for bag in REAL_BAGS:
        if (REAL / bag).exists():
            scans = [(topic, s) for topic, s in read_scans(REAL / bag)][:REAL_MAX_SCANS]
            out[bag] = (scans, None)
    return out


def flatten(found: list[ScanDetections]) -> dict[str, np.ndarray]:
    """Observations of every scan as rows: scan, side, guess, confidence, t, centre, covariance, n."""
    rows, stamps = [], []
    for i, det in enumerate(found):
        for o in det.observations:
            rows.append([i, SIDE_CODE[o.side], SIDE_CODE[o.guess], o.side_confidence, o.t, *o.centre,
                         *o.covariance.ravel(), o.n_points])
        stamps.append([det.full_stamps.get("left", np.nan), det.full_stamps.get("right", np.nan),
                       float(det.rejected is not None)])
    return {"obs": np.array(rows, dtype=np.float64).reshape(-1, 12), "stamps": np.array(stamps).reshape(-1, 3)}


def run_per_scan(scans: list, detectors: dict[str, LegDetector] | None) -> list[ScanDetections]:
    dets = {} if detectors is None else detectors
    return [dets.setdefault(key, LegDetector(REAL_CONFIG)).detect(s) for key, s in scans]


def main() -> None:
    arrays = {}
    for name, (scans, dets) in cases().items():
        flat = flatten(run_per_scan(scans, dets))
        arrays[f"{name}.obs"], arrays[f"{name}.stamps"] = flat["obs"], flat["stamps"]
        print(f"{name}: {len(scans)} scans, {len(flat['obs'])} observations")
    np.savez_compressed(GOLDEN, **arrays)


if __name__ == "__main__":
    main()
