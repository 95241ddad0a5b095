"""The detector at its defaults on scans with realistic sensor effects (lidar_driver.sim.effects
'realistic': R_d = 0.0015 d, 0.05 deg, mixed pixels, the copied edge samples of angle-compensating
drivers, a per-sensor range bias and scale, A3 range steps, incidence noise, elliptic shins)
against the walker truth.

Tolerance: the same walk's RMSE under the paper's noise alone plus the sensor's range bias (which
moves every centre along its ray; multi_calib estimates it, the detector is not told) plus 5 mm for
the elliptic shins (axis ratio 1.15: 8 mm between the axes).  Without the copied-sample rule the
copies drag the centres sideways; with the paper's plain GLS the chi-square gate rejects the legs."""
import numpy as np
import pytest

from leg_detector.detection.detector import DetectorConfig, LegDetector
from leg_detector.shared.frames import Pose2D
from lidar_driver.sim.effects import parse_effects
from lidar_driver.sim.raycast import simulate
from lidar_driver.sim.scene import preset

BASE = preset("triangle", "walk", seed=1)


def _errors(effects: str, cfg: DetectorConfig) -> np.ndarray:
    scene = BASE.with_effects(parse_effects(effects, []))
    sensor = scene.sensors[0]
    pose = Pose2D(sensor.x, sensor.y, sensor.yaw)
    scans = [s for s in simulate(scene, None, scene.t0 + 8) if s.frame_id == sensor.name]
    errors = []
    for found in LegDetector(cfg).detect_many(scans):
        for o in found.observations:
            if o.guess is None:
                continue
            truth = scene.walker.positions(np.array([o.t]))
            world = pose.apply(o.centre[None])[0]
            errors.append(min(np.hypot(*(truth[side][0] - world)) for side in ("left", "right")))
    return np.asarray(errors)


def _rms(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(e * e))) if len(e) else float("inf")


@pytest.fixture(scope="module")
def paper() -> np.ndarray:
    return _errors("paper", DetectorConfig())


def test_realistic_effects_at_defaults(paper: np.ndarray) -> None:
    scene = BASE.with_effects(parse_effects("realistic", []))
    effects = scene.sensors[0].effects
    assert effects is not None
    bias = abs(effects.range_bias)
    found = _errors("realistic", DetectorConfig())
    assert len(found) >= 0.9 * len(paper), (len(found), len(paper))
    assert _rms(found) <= _rms(paper) + bias + 0.005, (_rms(found), _rms(paper), bias)


def test_copied_samples_and_robust_fit_matter(paper: np.ndarray) -> None:
    found = _errors("realistic", DetectorConfig())
    kept_copies = _errors("realistic", DetectorConfig(drop_copied=False))
    assert _rms(found) < 0.5 * _rms(kept_copies[kept_copies < 0.15]), (_rms(found), _rms(kept_copies))
    plain = _errors("realistic", DetectorConfig(drop_copied=False, huber=0.0, tukey=0.0))
    assert len(plain) < 0.2 * len(found)          # the failure: the gate rejects the legs


def test_copied_sample_rule() -> None:
    from leg_detector.detection.scan_points import batch_points, copied_samples, scan_metadata
    from leg_detector.shared.noise_model import NoiseModel
    from lidar_driver.scan import Scan

    #          wall, equal pair inside ..., leg 2.00 2.01 2.02 + two copies, background
    r = np.array([4.0, 4.001, 4.001, 4.002, 2.0, 2.01, 2.02, 2.02, 2.02, 4.01, 4.02])
    scan = Scan("s", 0.0, 0.0, 0.005, 1e-4, 0.1, 0.1, 10.0, r)
    pts = batch_points([scan], NoiseModel(), None, scan_metadata([scan]))
    assert copied_samples(pts).tolist() == [False] * 7 + [True, True, False, False]
