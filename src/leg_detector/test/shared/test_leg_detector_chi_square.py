"""The chi-square quantiles and tails of leg_detector.shared.chi_square against
scipy.special (the regularised incomplete gamma functions) and closed forms, and
the noise fit's non-negative least squares against scipy.optimize.nnls."""
import math

import numpy as np
import pytest
from scipy.optimize import nnls
from scipy.special import gammaincc, gammaincinv

from leg_detector.shared.chi_square import chi2_quantile, chi2_upper_tail
from leg_detector.shared.noise_estimation import _weighted_nnls

DOF = np.arange(1, 400)


@pytest.mark.parametrize("p", [0.01, 0.1, 0.5, 0.9, 0.99, 0.999, 0.9999, 1.0 - 1e-9])
def test_quantile_matches_the_inverse_incomplete_gamma(p: float) -> None:
    ref = 2.0 * gammaincinv(DOF / 2.0, p)
    np.testing.assert_allclose(chi2_quantile(p, DOF), ref, rtol=1e-12, atol=0.0)


def test_quantile_closed_forms_and_edges() -> None:
    # k = 2: exponential with mean 2, x_p = -2 log(1 - p); k = 1: x_p = z_{(1+p)/2}^2
    for p in (0.05, 0.5, 0.999):
        assert chi2_quantile(p, 2) == pytest.approx(-2.0 * math.log1p(-p), rel=1e-13)
    x = float(chi2_quantile(0.5, 1))
    assert math.erf(math.sqrt(x / 2.0)) == pytest.approx(0.5, rel=1e-13)
    out = chi2_quantile(np.array([0.5, 0.0, 1.0, 0.5]), np.array([0, 4, 4, -2]))
    assert np.isnan(out[0]) and out[1] == 0.0 and out[2] == np.inf and np.isnan(out[3])
    with pytest.raises(ValueError, match="integers"):
        chi2_quantile(0.5, 2.5)


def test_upper_tail_matches_the_incomplete_gamma() -> None:
    k, x = np.meshgrid(DOF, np.linspace(0.0, 800.0, 41))
    ref = gammaincc(k / 2.0, x / 2.0)
    got = chi2_upper_tail(k, x)
    big = ref > 1e-280
    np.testing.assert_allclose(got[big], ref[big], rtol=1e-11)
    assert np.all(got[~big] < 1e-270)


def test_noise_fit_nnls_is_scipys() -> None:
    """Exact by supports (no iteration): the same minimiser as the Lawson-Hanson
    active set on random weighted problems with every support pattern."""
    rng = np.random.default_rng(7)
    zeros = 0
    for _ in range(500):
        a = rng.normal(size=(40, 3)) * np.array([1.0, 30.0, 0.02])
        b = rng.normal(size=40) + a @ rng.normal(size=3)
        w = rng.uniform(0.2, 5.0, 40)
        ref, _ = nnls(a * np.sqrt(w)[:, None], b * np.sqrt(w))
        np.testing.assert_allclose(_weighted_nnls(a, b, w), ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())
        zeros += int((ref == 0.0).sum())
    assert 100 < zeros < 1400, zeros          # the bounds were active in many, not all
