"""Per-sensor noise parameters, the noise/radius sources, and the chi-square
gate's report: a model far below the sensor's noise is reported with the
measured residual, never silent."""
import numpy as np
import pytest

from leg_detector.detection.detector import DetectorConfig, LegDetector
from leg_detector.shared.config import SharedConfig
from leg_detector.shared.noise_model import NoiseModel
from leg_detector.testing.synthetic import still_legs_scan

WALLS = np.array([[10.0, 0.0], [-10.0, 0.0], [0.0, 10.0], [0.0, -10.0]])


def test_per_sensor_noise_and_sources() -> None:
    cfg = SharedConfig.from_params({"sensors": ["a", "b"], "noise.b": [0.01, 0.05, 0.003],
                                    "noise_source": "given", "radius_source": "given"})
    assert cfg.noise_of("b") == NoiseModel(0.01, 0.05, 0.003)
    assert cfg.noise_of("a") == cfg.noise
    assert (cfg.noise_source, cfg.radius_source) == ("given", "given")
    assert SharedConfig().noise_source == "measured" and SharedConfig().radius_source == "measured"


@pytest.mark.parametrize("params, key", [
    ({"noise.b": [0.01]}, "noise.b"), ({"noise.b": [-0.01, 0.05]}, "noise.b"),
    ({"noise.c": [0.01, 0.05]}, "noise.c"), ({"noise_source": "paper"}, "noise_source"),
    ({"radius_source": 3}, "radius_source")])
def test_bad_noise_parameters_name_their_key(params: dict, key: str) -> None:
    with pytest.raises(ValueError, match=key):
        SharedConfig.from_params({"sensors": ["a", "b"], **params})


def _scans(noise: NoiseModel, n: int = 60) -> list:
    rng = np.random.default_rng(3)
    centres = np.vstack(([[1.5, 0.4], [1.6, 0.1]], WALLS))
    radii = np.array([0.055, 0.055, 6.0, 6.0, 6.0, 6.0])
    return [still_legs_scan(centres, radii, noise, rng, stamp=0.1 * k, n_samples=1440) for k in range(n)]


def test_gate_rejecting_most_legs_is_reported() -> None:
    scans = _scans(NoiseModel(0.01, 0.1, 0.005))
    given = LegDetector(DetectorConfig(noise_source="given", radius_source="given"))   # the paper's model
    given.detect_many(scans)
    report = given.gate_report()
    assert report is not None and "residuals are" in report, given.gate_summary()
    assert given.gate_summary()["residual_scale"] > 8         # nearly every point > 3 of the paper's sigmas
    measured = LegDetector(DetectorConfig())
    measured.detect_many(scans)
    assert measured.gate_report() is None, measured.gate_summary()
    truth = LegDetector(DetectorConfig(noise=NoiseModel(0.01, 0.1, 0.005), noise_source="given"))
    truth.detect_many(scans)
    # the measured model sees the fits as the true one does (to the estimator's sampling error)
    ratio = measured.gate_summary()["residual_scale"] / truth.gate_summary()["residual_scale"]
    assert 0.67 < ratio < 1.5, (measured.gate_summary(), truth.gate_summary())
