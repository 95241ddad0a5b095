"""The detector's figures on real recordings without labels, against the mover
reference (leg_detector.testing.real_reference): legs found, walker scans with a
leg, published legs on a mover, and what the published legs off every mover are.

A reference leg of a walker scan (movers within ``real_reference.MAX_RANGE``) is
found when a detected centre lies within ``FOUND`` m of it; a published leg is on
the walker when it lies within ``ON_WALKER`` m of a leg-sized mover of its own scan
at any range (a backfilled leg is published scans after the one it was seen in):
the reference's 5 m bounds the legs the detector is asked to find, not where a
published leg can be checked."""
from __future__ import annotations

from collections import Counter

import numpy as np

from leg_detector.detection.detector import DetectorConfig, LegDetector, ScanDetections
from leg_detector.testing.real_reference import FOREGROUND, NO_RETURN, MoverReference, background, movers
from lidar_driver.scan import Scan

FOUND = 0.1
ON_WALKER = 0.15
PLACED_OFF = 0.3
"""m: a published leg 0.15-0.3 m from a mover: the walker's leg placed off (a merged blob's
centre, a leg fitted beside its blob), or the reference's point of two legs as one blob."""
NEAR_LASER = 0.5
STATIC_SHARE = 0.5
"""A place (3+ returns within ``PLACE`` m) returning in at least this share of the scans is
static: furniture, the robot's own mount."""
PLACE = 0.1
OFF_WALKER_KINDS = ("0.15-0.3 m from a mover", "static place", "within 0.5 m of the laser",
                    "on the background", "in front of the background, no leg-sized blob")


def nearest(points: np.ndarray, p: np.ndarray) -> float:
    """Distance from p to the nearest of ``points`` (inf when none)."""
    return float(np.min(np.hypot(*(points - p).T))) if len(points) else np.inf


def published_legs(found: list[ScanDetections]) -> list[tuple[int, np.ndarray]]:
    """(index of the scan it was seen in, centre) of every published leg, in publication order."""
    seen_in = {o.t: i for i, d in enumerate(found) for o in d.observations}
    return [(seen_in.get(o.t, i), np.asarray(o.centre)) for i, d in enumerate(found) for _, o in d.publications()]


def shares(scans: list[Scan]) -> dict[str, float]:
    """Legs found, walker scans with a leg, published on the walker, gate and noise figures."""
    ref, anywhere = movers(scans), movers(scans, max_range=np.inf)
    det = LegDetector(DetectorConfig())
    found = det.detect_many(scans)
    legs = hit = scans_with = 0
    for d, ref_legs, walker in zip(found, ref.legs, ref.walker):
        if walker:
            obs = np.array([o.centre for o in d.observations]).reshape(-1, 2)
            near = [nearest(obs, p) <= FOUND for p in ref_legs]
            legs += len(near)
            hit += sum(near)
            scans_with += any(near)
    pub = published_legs(found)
    on_walker = sum(nearest(anywhere.legs[j], c) <= ON_WALKER for j, c in pub)
    gate = det.gate_summary()
    return {"walker_scans": float(ref.walker.sum()), "legs_found": hit / max(legs, 1),
            "walker_scans_with_leg": scans_with / max(ref.walker.sum(), 1),
            "published_on_walker": on_walker / max(len(pub), 1),
            "gate_pass_share": float(gate["gate_pass_share"]), "residual_scale": float(gate["residual_scale"]),
            "measured": det.noise_estimate is not None,
            "floor_mm": 1000 * det.config.noise.range_noise_floor, "phi_deg": det.config.noise.angle_noise_deg}


def returns_xy(scans: list[Scan]) -> tuple[np.ndarray, np.ndarray]:
    """(scans, bins) x and y of every return (nan: no return)."""
    r = np.stack([s.ranges for s in scans]).astype(np.float64)
    a = scans[0].angle_min + scans[0].angle_increment * np.arange(scans[0].size)
    r = np.where(np.isfinite(r) & (r > NO_RETURN), r, np.nan)
    return r * np.cos(a), r * np.sin(a)


def static_place(x: np.ndarray, y: np.ndarray, c: np.ndarray) -> bool:
    """At least ``STATIC_SHARE`` of the scans have 3+ returns within ``PLACE`` m of c."""
    with np.errstate(invalid="ignore"):
        seen = (np.hypot(x - c[0], y - c[1]) < PLACE).sum(axis=1) >= 3
    return bool(seen.mean() >= STATIC_SHARE)


def off_walker_kind(c: np.ndarray, j: int, x: np.ndarray, y: np.ndarray, fg: np.ndarray,
                    anywhere: MoverReference) -> str | None:
    """What a published leg at c seen in scan j is when it is off every mover (None: on one)."""
    d = nearest(anywhere.legs[j], c)
    if d <= ON_WALKER:
        return None
    if d <= PLACED_OFF:
        return OFF_WALKER_KINDS[0]
    if static_place(x, y, c):
        return OFF_WALKER_KINDS[1]
    if np.hypot(*c) < NEAR_LASER:
        return OFF_WALKER_KINDS[2]
    with np.errstate(invalid="ignore"):
        front = fg[j] & (np.hypot(x[j] - c[0], y[j] - c[1]) < 2 * PLACE)
    return OFF_WALKER_KINDS[4] if front.any() else OFF_WALKER_KINDS[3]


def off_walker(scans: list[Scan]) -> Counter[str]:
    """The published legs by kind: 'on a mover' or one of ``OFF_WALKER_KINDS`` (first that
    fits): placed off a mover, at a static place, near the laser, on the background
    (no foreground return within 0.2 m), or in front of it where no leg-sized blob is
    (two legs as one blob wider than 0.30 m, fewer than 3 returns)."""
    anywhere = movers(scans, max_range=np.inf)
    found = LegDetector(DetectorConfig()).detect_many(scans)
    x, y = returns_xy(scans)
    r = np.hypot(x, y)
    with np.errstate(invalid="ignore"):
        fg = r < background(scans) - FOREGROUND
    kinds: Counter[str] = Counter()
    for j, c in published_legs(found):
        kinds[off_walker_kind(c, j, x, y, fg, anywhere) or "on a mover"] += 1
    return kinds
