"""The leg radius from the data against truth: a simulated walker (analytic
scans, legs of radius 0.045-0.09 m, R_d = hypot(3 mm, 0.001 d), 0.03 deg, four
large round walls to measure the noise on) is recovered by the detector at its
defaults (configured 0.055 m the prior) within 3 of its reported standard
deviations plus 2 mm (the free fits' systematic error on partial arcs,
measured 0.2-1.3 mm); the switch to the measured radius gives the same
detections batched as scan by scan; on the real leg_tracker bags the
walker's radius is plausible (0.04-0.10 m)."""
import os
from pathlib import Path

import numpy as np
import pytest

from leg_detector.detection.detector import DetectorConfig, LegDetector
from leg_detector.detection.leg_radius import LegRadiusEstimator, fit_free_radii
from leg_detector.shared.noise_model import NoiseModel
from leg_detector.testing.synthetic import gait_legs, legs_scan, still_legs_scan
from lidar_driver.recording.reader import read_scans

WALLS = np.array([[10.0, 0.0], [-10.0, 0.0], [0.0, 10.0], [0.0, -10.0]])
NOISE = NoiseModel(0.001, 0.03, 0.003)
DATA = Path(os.environ["GAIT_REAL_SCANS"])


def _walk(radius: float, seed: int = 0, n: int = 150) -> list:
    rng = np.random.default_rng(seed)
    start = np.array([-1.5, 1.2])

    def centres(t: np.ndarray) -> np.ndarray:
        return np.concatenate([gait_legs(t, start, 0.0, 1.0), np.broadcast_to(WALLS, (len(t), 4, 2))], axis=1)

    radii = np.array([radius, radius, 6.0, 6.0, 6.0, 6.0])
    return [legs_scan(centres, radii, NOISE, rng, stamp=k * 0.1, n_samples=1440) for k in range(n)]


@pytest.mark.parametrize("radius", [0.045, 0.06, 0.075, 0.09])
def test_walker_radius_recovered(radius: float) -> None:
    det = LegDetector(DetectorConfig())
    det.detect_many(_walk(radius))
    r, std, confident = det.leg_radii()["walker"]
    assert confident, det.leg_radii()
    assert abs(r - radius) <= 3 * std + 0.002, det.leg_radii()
    assert abs(det.config.leg_radius - radius) <= 3 * std + 0.002      # the known-radius fit uses it


def test_radius_switch_same_batched_and_per_scan() -> None:
    scans = _walk(0.085, seed=3, n=120)
    batched, single = LegDetector(DetectorConfig()), LegDetector(DetectorConfig())
    a = batched.detect_many(scans)
    b = [single.detect(s) for s in scans]
    assert batched.config.leg_radius == single.config.leg_radius != 0.055
    for x, y in zip(a, b):
        assert [(o.side, o.guess, o.t, *o.centre) for o in x.observations] == \
               [(o.side, o.guess, o.t, *o.centre) for o in y.observations]


def test_free_radius_of_one_leg() -> None:
    """One still leg at 1.5-3 m: the free radius within 4 of its own predicted std."""
    rng = np.random.default_rng(2)
    z = []
    for _ in range(80):
        c = np.array([1.5 + 1.5 * rng.random(), rng.uniform(-0.5, 0.5)])
        s = still_legs_scan(c, 0.07, NOISE, rng, n_samples=1440)
        a = s.angle_min + s.angle_increment * np.arange(s.size)
        m = np.isfinite(s.ranges)
        pts = np.column_stack((s.ranges[m] * np.cos(a[m]), s.ranges[m] * np.sin(a[m])))
        r, var, well = fit_free_radii(pts, NOISE.point_covariances(s.ranges[m], a[m]), np.array([len(pts)]),
                                      c[None] + 0.01, 0.055)
        assert well[0]
        z.append((r[0] - 0.07) / np.sqrt(var[0]))
    z = np.asarray(z)
    assert abs(np.mean(z)) < 0.5 and 0.6 < np.std(z) < 1.6, (np.mean(z), np.std(z))


def test_prior_until_enough_scans() -> None:
    est = LegRadiusEstimator(0.055)
    for _ in range(10):
        est.add("left", 0.08)
    assert est.walker() == (0.055, 0.015, False)       # fewer than min_scans


@pytest.mark.skipif(not list(DATA.glob("positive_*.bag")), reason=f"no real scans in {DATA}")
@pytest.mark.parametrize("bag", ["positive_1.bag", "positive_4.bag", "positive_6.bag"])
def test_real_walker_radius_plausible(bag: str) -> None:
    det = LegDetector(DetectorConfig())
    det.detect_many([s for _, s in read_scans(DATA / bag)])
    radii = det.leg_radii()
    for side in ("left", "right"):
        r, _, n = radii[side]
        assert n >= 15 and 0.04 <= r <= 0.10, radii
