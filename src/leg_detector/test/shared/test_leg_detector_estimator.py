"""Still legs from exact ray/circle scans + the noise model: the GLS centre
agrees with its covariance P; GLS beats LS and the centroid on the same data.

Radius-error model.  R_{r_h,e} is the variance of the *taped* radius' error
(eq. 5: r_true = r_taped + r_e).  For one leg the ray pattern (which rays hit,
where) is fixed by the true radius, and P is the error covariance given that
pattern.  So each trial draws the tape error and hands the detector
``leg_radius = r_true - r_e`` while the leg keeps its true radius.  Drawing the
*true* radius instead (the previous test) is a different, population
experiment: the number of rays that hit and the arc's lateral extent then grow
with r_e, information that eq. 6-8 do not model, so the fit is conditionally
biased (a larger leg shows more points yet is fitted with the same prior) --
that gave the +0.5..0.9 mm line-of-sight bias and RMSE/sqrt(tr P) of 1.12 at
1.6-2.4 m; bench/bench_leg_detector.py prints both experiments side by side.
"""
from functools import lru_cache

import numpy as np
import pytest

from leg_detector.detection.detector import DetectorConfig, LegDetector
from leg_detector.shared.noise_model import NoiseModel
from leg_detector.testing.synthetic import still_legs_scan

pytestmark = pytest.mark.slow

NOISE = NoiseModel()
RADIUS = 0.055
RADIUS_STD = 0.01  # tape error std, matches radius_error_var = 1e-4
RANGES = (0.8, 1.6, 2.4, 3.2)
N_PER_RANGE = 500


@lru_cache(maxsize=None)
def _trials(method: str, radius_var: float, radius_std: float, seed: int = 3) -> np.ndarray:
    """Rows (range, los error, |e|^2, NEES, tr P) of one still leg per trial (the same
    trials for every test that asks for them: computed once)."""
    rng = np.random.default_rng(seed)
    trials = []                               # (range, truth, taped radius, scan), in the draws' order
    for d in RANGES:
        for _ in range(N_PER_RANGE):
            b = rng.uniform(-np.pi, np.pi)
            truth = d * np.array([np.cos(b), np.sin(b)])
            taped = RADIUS - rng.normal(0.0, radius_std) if radius_std else RADIUS
            trials.append((d, truth, taped, still_legs_scan(truth, RADIUS, NOISE, rng)))
    if radius_std:    # a detector per trial: each is given its own taped radius
        found = [LegDetector(DetectorConfig(centre_method=method, radius_error_var=radius_var, leg_radius=taped)
                             ).candidates(scan) for _, _, taped, scan in trials]
    else:             # one radius for all: one stateless batch (each scan's candidates are its own)
        found = LegDetector(DetectorConfig(centre_method=method, radius_error_var=radius_var,
                                           leg_radius=RADIUS)).candidates_many([t[3] for t in trials])
    rows, missed = [], 0
    for (d, truth, _, _), obs in zip(trials, found):
        assert len(obs) <= 1, f"one leg at {d} m, bearing {np.arctan2(truth[1], truth[0]):.2f} rad: found {len(obs)}"
        if not obs:  # fewer than min_points rays hit a thin leg far away
            missed += 1
            continue
        e = obs[0].centre - truth
        rows.append((d, e @ truth / d, e @ e, e @ np.linalg.solve(obs[0].covariance, e),
                     np.trace(obs[0].covariance)))
    assert missed <= 0.02 * len(RANGES) * N_PER_RANGE
    out = np.array(rows)
    out.flags.writeable = False
    return out


@pytest.mark.parametrize("radius_var,radius_std", [(1e-4, RADIUS_STD), (0.0, 0.0)])
def test_gls_error_matches_its_covariance(radius_var: float, radius_std: float) -> None:
    rows = _trials("gls", radius_var, radius_std)
    # NEES of a consistent 2-D estimator is chi-square(2): mean 2, std 2, so the
    # mean of N trials has std 2/sqrt(N).  P is evaluated at the estimate, which
    # with 4-5 points per leg (2.4-3.2 m) gives NEES a heavier tail (sample std up
    # to 2.5), so the standard error uses max(2, sample std): 4 sigma pooled
    # (N = 2000: ~+-0.2) and per range (N = 500: ~+-0.4).
    def tolerance(nees: np.ndarray) -> float:
        return 4.0 * max(2.0, float(nees.std())) / np.sqrt(len(nees))

    assert abs(rows[:, 3].mean() - 2.0) < tolerance(rows[:, 3])
    for d in RANGES:
        sel = rows[rows[:, 0] == d]
        assert abs(sel[:, 3].mean() - 2.0) < tolerance(sel[:, 3]), f"range {d}: NEES {sel[:, 3].mean():.2f}"
        # RMSE vs sqrt(trace P): |e|^2 has relative variance <= 2 (Gaussian errors,
        # equality for one dominant axis), so the mean square of N has relative std
        # <= sqrt(2/N) and the RMSE <= sqrt(1/(2N)) = 3.2 % at N = 500: the issue's
        # 10 % bound is > 3 sigma.
        rmse, expected = np.sqrt(sel[:, 2].mean()), np.sqrt(sel[:, 4].mean())
        assert abs(rmse / expected - 1.0) < 0.10, f"range {d}: RMSE {rmse:.4f} vs sqrt(tr P) {expected:.4f}"


def test_gls_unbiased_centroid_biased_towards_sensor() -> None:
    gls = _trials("gls", 1e-4, RADIUS_STD)
    cen = _trials("centroid", 1e-4, RADIUS_STD)
    for d in RANGES:
        sel = gls[gls[:, 0] == d]
        # line-of-sight bias within 4 standard errors of the mean (std/sqrt(N)) plus
        # the inherent second-order term of a known-radius fit: the centre's depth
        # behind an arc is concave/convex in the radius, c(r) ~ r / cos(theta), so a
        # zero-mean radius error of variance R_r shifts it by ~ R_r / (2 r) at a
        # +-45 deg arc (0.9 mm here; measured +0.35 / +0.49 mm at 2.4 / 3.2 m with
        # 3000 trials, 7 % of the RMSE, 0.5 % of the mean square error).
        se = sel[:, 1].std() / np.sqrt(len(sel))
        second_order = RADIUS_STD ** 2 / (2 * RADIUS)
        assert abs(sel[:, 1].mean()) < 4 * se + second_order, \
            f"range {d}: GLS bias {sel[:, 1].mean():.5f} m (se {se:.5f})"
    # the centroid lies on the near arc: more than half a radius short of the centre
    assert cen[:, 1].mean() < -0.5 * RADIUS
    assert np.sqrt(gls[:, 2].mean()) < 0.5 * np.sqrt(cen[:, 2].mean())
