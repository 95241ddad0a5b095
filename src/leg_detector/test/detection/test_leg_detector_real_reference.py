"""The real-bag reference (leg_detector.testing.real_reference) against the truth of a
ray-cast scene: a walker pacing to and fro along one bearing through open space (the
bins there return only while a leg is in them, 40-60 % of the scans), a wall, and a
surface that drops 40 % of its returns at random."""
import numpy as np

from leg_detector.testing.real_reference import movers
from lidar_driver.scan import Scan

BINS = 720
LEG_RADIUS = 0.06
SCANS = 200


def _cast(angles: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """Range of each ray to the nearest of the discs of ``LEG_RADIUS`` at ``centres`` (inf: none)."""
    u = np.column_stack((np.cos(angles), np.sin(angles)))
    along = u @ centres.T                                        # (bins, discs)
    miss2 = (centres ** 2).sum(axis=1) - along ** 2
    with np.errstate(invalid="ignore"):
        hit = along - np.sqrt(LEG_RADIUS ** 2 - miss2)
    hit = np.where((miss2 <= LEG_RADIUS ** 2) & (along > 0), hit, np.inf)
    return hit.min(axis=1)


def _scene(seed: int = 0) -> tuple[list[Scan], list[np.ndarray]]:
    """Scans and the legs' true centres: the walker paces 1.2 -> 2.8 m and back about
    bearing 3.4 rad, drifting +-0.35 rad (nothing behind it within reach), a wall at 4 m over bearings
    0-1.5 rad, a surface at 2.5 m over 1.8-2.2 rad returning 60 % of the time."""
    rng = np.random.default_rng(seed)
    angles = -np.pi + 2 * np.pi * np.arange(BINS) / BINS
    wall = (angles >= 0.0) & (angles <= 1.5)
    surface = (angles >= 1.8) & (angles <= 2.2)
    scans, truth = [], []
    for k in range(SCANS):
        phase = k / 40.0 * np.pi
        body = 2.0 - 0.8 * np.cos(phase)
        swing = 0.15 * np.sin(4 * phase)
        bearing = 3.4 + 0.35 * np.sin(phase / 3) + np.array([-1.0, 1.0]) * 0.09
        legs = np.column_stack(((body + np.array([swing, -swing])) * np.cos(bearing),
                                (body + np.array([swing, -swing])) * np.sin(bearing)))
        r = _cast(angles, legs)
        r = np.where(wall & ~np.isfinite(r), 4.0, r)
        r = np.where(surface & ~np.isfinite(r) & (rng.random(BINS) < 0.6), 2.5, r)
        r = r + np.where(np.isfinite(r), rng.normal(0.0, 0.003, BINS), 0.0)
        scans.append(Scan(frame_id="laser", stamp=0.1 * k, angle_min=float(angles[0]),
                          angle_increment=2 * np.pi / BINS, time_increment=0.1 / BINS, scan_time=0.1,
                          range_min=0.05, range_max=5.6, ranges=r.astype(np.float32)))
        truth.append(legs)
    return scans, truth


def test_a_walker_through_open_space_is_a_mover_and_a_dropping_surface_is_not() -> None:
    scans, truth = _scene()
    ref = movers(scans)
    near = [np.min(np.hypot(*(ref.legs[k] - leg).T)) <= 0.1 if len(ref.legs[k]) else False
            for k in range(SCANS) for leg in truth[k]]
    # a disc of 0.06 m at 1.2-2.8 m spans 7-16 bins of 0.5 deg, its reference point within
    # 1-4 cm of the centre.  Measured, seeds 0-4: 0.92-0.93 of the legs, walker in 0.84-0.86
    # of the scans (the rest: bins where the walker's returns lie at one range, taken for a
    # surface); the 80th percentile of the returns alone: 0.51 / 0.44 (the legs are their
    # bins' own background)
    assert np.mean(near) >= 0.85, np.mean(near)
    assert ref.walker.mean() >= 0.75, ref.walker.mean()
    on_surface = [p for legs in ref.legs for p in legs if 1.7 <= np.arctan2(p[1], p[0]) <= 2.3]
    # the surface's returns lie at one range: it stays background (without that exception
    # its random gaps cut it into leg-sized blobs)
    assert on_surface == []
