"""A reference for real recordings without labels, independent of the detector:
what moved in front of a still laser.

Rule (stated in docs/leg_detector.md): a bin's background is the 80th
percentile of its readings over the recording, a reading without a return
(inf, or an error code <= ``NO_RETURN`` m) counted as beyond every range (a
walker covers a bin a small share of the time; where nothing stands within
the laser's reach the bin returns only while someone passes), except where
at least ``SURFACE_SHARE`` of the bin's returns lie within ``FOREGROUND`` of
the 80th percentile of its returns: a surface that drops some returns, whose
background is that percentile; a return at least ``FOREGROUND`` m nearer is
foreground; neighbouring foreground returns (consecutive bins, < ``LINK`` m
apart) form a blob; a blob with a chord of 0.04-0.30 m and at least 3 returns
within ``max_range`` (``MAX_RANGE`` m unless given) is a leg-sized mover, its reference point the blob's
centroid pushed ``RADIUS`` m away from the sensor; a scan "has a walker" when
two leg-sized movers lie within ``PAIR`` m of each other."""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from lidar_driver.scan import Scan

FOREGROUND = 0.25
NO_RETURN = 0.05
"""m: readings at or below it are no return (the Hokuyo's error codes, 0.0-0.019 m)."""
SURFACE_SHARE = 0.5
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
    """(n,) per-bin background: the 80th percentile of the readings, no return = inf,
    except the 80th percentile of the returns where ``SURFACE_SHARE`` of them lie within
    ``FOREGROUND`` of it (inf where a bin never returns)."""
    r = np.stack([s.ranges for s in scans]).astype(np.float64)
    hit = np.isfinite(r) & (r > NO_RETURN)
    of_readings = np.percentile(np.where(hit, r, np.inf), 80, axis=0, method="lower")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        of_returns = np.nanpercentile(np.where(hit, r, np.nan), 80, axis=0)
    near = hit & (np.abs(r - of_returns) < FOREGROUND)
    surface = hit.all(axis=0) | (near.sum(axis=0) >= SURFACE_SHARE * hit.sum(axis=0))
    bg = np.where(surface, of_returns, of_readings)
    return np.where(np.isfinite(bg), bg, np.inf)


def movers(scans: list[Scan], max_range: float = MAX_RANGE) -> MoverReference:
    """The reference over one still sensor's scans (same geometry), movers within ``max_range`` m."""
    bg = background(scans)
    legs, walker = [], []
    for s in scans:
        r = s.ranges.astype(np.float64)
        a = s.angle_min + s.angle_increment * np.arange(s.size)
        fg = np.isfinite(r) & (r > NO_RETURN) & (r < bg - FOREGROUND) & (r < max_range)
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
