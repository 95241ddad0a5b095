"""A static calibration target of several cylinders (beyond the paper's one
cylinder moved between positions).

All the target's cylinders are seen at once; each is one position of the joint
GLS (its centre is free, so the target's geometry need not be known).  The
only new problem is correspondence: which cylinder of sensor B is which of
sensor A, with the sensors' relative pose unknown.  The constellation of
centres fixes it: the pairwise distances are invariant under the unknown rigid
transform, so every injective assignment of B's centres to A's is scored by the
RMS residual of its least-squares rigid fit (eq. 13), and the best one with
the most matched cylinders wins.  A target whose constellation is symmetric
(a square, an equilateral triangle: two assignments fit equally well) cannot
be told apart and is refused, as is a sensor that shares fewer than two
cylinders with the others.
"""
from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence

import numpy as np

from leg_detector.shared.noise_model import NoiseModel
from lidar_driver.scan import Scan
from multi_calib.cylinder_detection import Candidate, detect_in_blobs
from multi_calib.initialisation import fit_rigid_2d
from multi_calib.observation import CalibrationError, CylinderObservation
from multi_calib.position_capture import BlobTimeline, CapturedPosition

MAX_CYLINDERS = 7
"""Largest constellation matched by enumeration (7!/(7-k)! assignments)."""
MATCH_TOLERANCE = 0.03
"""m: largest RMS residual of a rigid fit between two sensors' constellations
(centre errors of a few mm, plus the sensors' unknown range biases)."""
AMBIGUITY_RATIO = 3.0
"""The best assignment must fit this many times better than any other with as
many matches, or the constellation is ambiguous (symmetric)."""


def rigid_residual(child: np.ndarray, parent: np.ndarray) -> float:
    """RMS distance after the least-squares rigid fit of ``child`` onto ``parent``."""
    pose = fit_rigid_2d(child, parent)
    return float(np.sqrt(np.mean(np.sum((pose.apply(child) - parent) ** 2, axis=1))))


def match_constellations(anchor: np.ndarray, other: np.ndarray, tolerance: float = MATCH_TOLERANCE
                         ) -> dict[int, int] | str:
    """{index in ``other``: index in ``anchor``} for the cylinders two sensors share,
    or why no unambiguous correspondence exists.  Both are (k, 2) centres in the
    sensors' own frames."""
    k_a, k_o = len(anchor), len(other)
    if max(k_a, k_o) > MAX_CYLINDERS:
        return f"{max(k_a, k_o)} cylinders in view: at most {MAX_CYLINDERS} can be matched"
    for size in range(min(k_a, k_o), 1, -1):
        scored = []
        for subset in itertools.combinations(range(k_o), size):
            for image in itertools.permutations(range(k_a), size):
                res = rigid_residual(other[list(subset)], anchor[list(image)])
                if res <= tolerance:
                    scored.append((res, dict(zip(subset, image))))
        if not scored:
            continue
        scored.sort(key=lambda x: x[0])
        best = scored[0]
        rivals = [r for r, m in scored[1:] if m != best[1]]
        if size >= 3 and rivals and rivals[0] < AMBIGUITY_RATIO * max(best[0], 1e-4):
            return (f"the target's constellation is symmetric: two assignments of {size} cylinders fit "
                    f"within {best[0] * 1000:.1f} and {rivals[0] * 1000:.1f} mm; make its distances unequal")
        if size == 2 and rivals:
            return "only two cylinders shared: their correspondence is ambiguous (a third is needed)"
        return best[1]
    return f"no two cylinders fit a rigid transform within {tolerance * 1000:.0f} mm"


def _candidates(timeline: BlobTimeline, window: tuple[float, float]) -> dict[str, list[Candidate]]:
    return {s: detect_in_blobs(timeline.in_window(s, *window), timeline.radius, timeline.params).candidates
            for s in timeline.sensors}


def assign_labels(cands: Mapping[str, Sequence[Candidate]]) -> tuple[dict[str, dict[int, int]], list[str]]:
    """Per sensor {candidate index: target label}, labels numbered by the sensor
    that sees the most cylinders (the anchor); also notes on sensors left out."""
    order = sorted(cands, key=lambda s: -len(cands[s]))
    anchor = order[0]
    labels = {anchor: {i: i for i in range(len(cands[anchor]))}}
    notes: list[str] = []
    centres = {s: np.array([c.centre for c in cands[s]]).reshape(-1, 2) for s in cands}
    for s in order[1:]:
        if len(cands[s]) < 2:
            notes.append(f"{s}: sees {len(cands[s])} of the target's cylinders (at least two needed)")
            continue
        found: dict[int, int] | str = "no sensor to match against"
        for ref, ref_labels in labels.items():
            ref_idx = sorted(ref_labels)
            found = match_constellations(centres[ref][ref_idx], centres[s])
            if isinstance(found, dict):
                labels[s] = {i: ref_labels[ref_idx[j]] for i, j in found.items()}
                break
        if isinstance(found, str):
            notes.append(f"{s}: {found}")
    return labels, notes


def capture_static_target(timeline: BlobTimeline, window: tuple[float, float], first_index: int = 0
                          ) -> tuple[list[CapturedPosition], list[str]]:
    """Every cylinder of a static target seen in ``window`` as one position
    (indices from ``first_index``); notes on what was left out.  CalibrationError
    when fewer than two cylinders are seen by two sensors."""
    cands = _candidates(timeline, window)
    labels, notes = assign_labels(cands)
    per_label: dict[int, list[CylinderObservation]] = {}
    for s, mapping in labels.items():
        for i, label in mapping.items():
            c = cands[s][i]
            per_label.setdefault(label, []).append(
                CylinderObservation(s, first_index + label, c.points, c.covariances, (c.t0, c.t1), c.n_scans))
    positions = []
    for label in sorted(per_label):
        obs = per_label[label]
        if len(obs) < 2:
            notes.append(f"cylinder {label}: seen by {obs[0].sensor} only")
            continue
        positions.append(CapturedPosition(first_index + label, window, obs, []))
    if len(positions) < 2:
        raise CalibrationError(f"static target in t = {window[0]:.2f} .. {window[1]:.2f}: {len(positions)} "
                               "cylinder(s) seen by two or more sensors; " + "; ".join(notes or ["none found"]))
    return positions, notes


def capture_static_scans(first_index: int, scans: Mapping[str, Sequence[Scan]], radius: float,
                         noise: NoiseModel) -> tuple[list[CapturedPosition], list[str]]:
    """Live capture of a static target from each sensor's recent scans (calib_node)."""
    timeline = BlobTimeline(list(scans), radius, noise)
    t0, t1 = np.inf, -np.inf
    for sensor, sensor_scans in scans.items():
        for scan in sensor_scans:
            timeline.add(sensor, scan)
            t0, t1 = min(t0, scan.stamp), max(t1, scan.stamp)
    if not np.isfinite(t0):
        raise CalibrationError("no scans received")
    return capture_static_target(timeline, (float(t0), float(t1)), first_index)


def static_target_positions(timeline: BlobTimeline, windows: Sequence[tuple[float, float]]
                            ) -> tuple[list[CapturedPosition], list[str]]:
    """:func:`capture_static_target` over several windows (the target moved
    between them), positions numbered on."""
    positions: list[CapturedPosition] = []
    notes: list[str] = []
    for window in windows:
        first = max(p.index for p in positions) + 1 if positions else 0
        found, why = capture_static_target(timeline, window, first_index=first)
        positions += found
        notes += why
    return positions, notes

