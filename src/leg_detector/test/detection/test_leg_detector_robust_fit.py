"""The robust leg-centre GLS (Huber start, Tukey biweight, residuals in noise
sigmas) against analytic truth with injected edge artefacts: mixed pixels
(returns part-way to the background at both edges) and the copied edge
samples of angle-compensating drivers (the last sample repeated into the next
two bins).  The tolerance is the clean fit's own predicted error, the RMS of
sqrt(trace P) over the trials."""
import numpy as np
import pytest

from leg_detector.detection.circle_fit import fit_circle_gls, huber_weights, tukey_weights
from leg_detector.detection.detector import DEFAULT_HUBER, DEFAULT_TUKEY
from leg_detector.shared.noise_model import NoiseModel
from leg_detector.testing.synthetic import still_legs_scan

NOISE = NoiseModel(0.002, 0.05, 0.003)
RADIUS = 0.055
BACKGROUND = 6.0


def _with_artefact(ranges: np.ndarray, kind: str) -> np.ndarray:
    r = ranges.copy()
    leg = np.flatnonzero(np.isfinite(r))
    first, last = leg[0], leg[-1]
    if kind == "copied":
        r[last + 1:last + 3] = r[last]
    elif kind == "mixed":
        r[first - 1] = r[first] + 0.5 * (BACKGROUND - r[first])
        r[last + 1] = r[last] + 0.3 * (BACKGROUND - r[last])
    return r


def _errors(kind: str, robust: bool, trials: int = 150) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(11)
    errors, predicted = [], []
    for _ in range(trials):
        centre = np.array([2.0 + rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5)])
        scan = still_legs_scan(centre, RADIUS, NOISE, rng, n_samples=1440, range_max=5.0)
        r = _with_artefact(scan.ranges, kind)
        a = scan.angle_min + scan.angle_increment * np.arange(scan.size)
        m = np.isfinite(r)
        pts = np.column_stack((r[m] * np.cos(a[m]), r[m] * np.sin(a[m])))
        fit = fit_circle_gls(pts, NOISE.point_covariances(r[m], a[m]), RADIUS, 1e-4,
                             huber=DEFAULT_HUBER if robust else 0.0, tukey=DEFAULT_TUKEY if robust else 0.0)
        assert fit is not None
        errors.append(np.hypot(*(fit.centre - centre)))
        predicted.append(np.sqrt(np.trace(fit.covariance)))
    return np.asarray(errors), np.asarray(predicted)


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x * x)))


def test_clean_data_robust_equals_plain_accuracy() -> None:
    plain, predicted = _errors("none", robust=False)
    robust, _ = _errors("none", robust=True)
    assert _rms(robust) <= 1.1 * _rms(plain)
    assert _rms(robust) <= 1.5 * _rms(predicted)


def test_mixed_pixels_get_no_weight() -> None:
    _, predicted = _errors("none", robust=False)
    plain, _ = _errors("mixed", robust=False)
    robust, _ = _errors("mixed", robust=True)
    assert _rms(plain) > 20 * _rms(predicted)          # the plain GLS is dragged towards the background
    assert _rms(robust) <= 1.5 * _rms(predicted)        # the robust one is as good as on clean data


def test_copied_edge_samples_hurt_less() -> None:
    _, predicted = _errors("none", robust=False)
    plain, _ = _errors("copied", robust=False)
    robust, _ = _errors("copied", robust=True)
    assert _rms(robust) < 0.8 * _rms(plain)
    assert _rms(robust) <= 3.0 * _rms(predicted)        # limit: near the tangent a copy sits close to the circle


@pytest.mark.parametrize("u", [0.0, 1.0, 2.0, 5.0, -8.0])
def test_weight_functions(u: float) -> None:
    assert huber_weights(np.array([u]), 2.0)[0] == pytest.approx(min(1.0, 2.0 / max(abs(u), 1e-300)))
    assert tukey_weights(np.array([u]), 4.685)[0] == pytest.approx(max(0.0, 1 - (u / 4.685) ** 2) ** 2)
