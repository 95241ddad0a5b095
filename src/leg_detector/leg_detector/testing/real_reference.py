"""A reference for real recordings without labels, independent of the detector:
what moved in front of a still laser.

Rule (stated in docs/leg_detector.md): a bin's background is the 80th
percentile of its finite ranges over the recording (a walker covers a bin a
small share of the time); a return at least ``FOREGROUND`` m nearer is
foreground; neighbouring foreground returns (consecutive bins, < ``LINK`` m
apart) form a blob; a blob with a chord of 0.04-0.30 m and at least 3 returns
within ``MAX_RANGE`` m is a leg-sized mover, its reference point the blob's
centroid pushed ``RADIUS`` m away from the sensor; a scan "has a walker" when
two leg-sized movers lie within ``PAIR`` m of each other."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lidar_driver.scan import Scan

FOREGROUND = 0.25
LINK = 0.08
MAX_RANGE = 5.0
PAIR = 0.8
RADIUS = 0.05


@dataclass(frozen=True)
class MoverReference:
    """Per scan the leg-sized movers' reference points (k, 2) and whether a walker is there."""

    legs: list[np.ndarray]
    walker: np.ndarray


def background(scans: list[Scan]) -> np.ndarray:
    """(n,) per-bin 80th percentile of the finite ranges (inf where never finite)."""
    r = np.stack([s.ranges for s in scans]).astype(np.float64)
    r = np.where(np.isfinite(r) & (r > 0.05), r, np.nan)
    with np.errstate(all="ignore"):
        import warnings
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            bg = np.nanpercentile(r, 80, axis=0)
    return np.where(np.isfinite(bg), bg, np.inf)


def movers(scans: list[Scan]) -> MoverReference:
    """The reference over one still sensor's scans (same geometry)."""
    bg = background(scans)
    legs, walker = [], []
    for s in scans:
        r = s.ranges.astype(np.float64)
        a = s.angle_min + s.angle_increment * np.arange(s.size)
        fg = np.isfinite(r) & (r > 0.05) & (r < bg - FOREGROUND) & (r < MAX_RANGE)
        idx = np.flatnonzero(fg)
        found = []
        if len(idx):
            xy = np.column_stack((r[idx] * np.cos(a[idx]), r[idx] * np.sin(a[idx])))
            gap = (np.diff(idx) > 1) | (np.hypot(*np.diff(xy, axis=0).T) > LINK)
            for blob in np.split(np.arange(len(idx)), np.flatnonzero(gap) + 1):
                p = xy[blob]
                chord = np.hypot(*(p[-1] - p[0]))
                if len(p) >= 3 and 0.04 <= chord <= 0.30:
                    c = p.mean(axis=0)
                    found.append(c + c / np.hypot(*c) * RADIUS)
        pts = np.asarray(found).reshape(-1, 2)
        legs.append(pts)
        d = np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1)) if len(pts) > 1 else np.zeros((1, 1))
        walker.append(bool(len(pts) > 1 and np.any((d > 0) & (d < PAIR))))
    return MoverReference(legs, np.asarray(walker))
