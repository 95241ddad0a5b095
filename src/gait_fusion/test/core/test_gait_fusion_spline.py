"""Eighth-order spline smoother: banded == dense, == the paper's dense
transcription where that is well conditioned, C3 continuity, close knots, and
accuracy against an analytic trajectory."""
import numpy as np
import pytest

from gait_fusion.core.combination import LEFT
from gait_fusion.core.spline import (
    PAPER_ALPHAS,
    SplineSmoother,
    SplineTrajectory,
    banded_to_dense,
    equilibrate,
    merge_close,
)
from gait_fusion.testing.spline_reference import paper_dense_solve
from gait_fusion.testing.synthetic import AnalyticWalk

WALK = AnalyticWalk(duration=3.0)
P_FULL = np.array([[4e-5, 1.5e-5], [1.5e-5, 2e-5]])  # correlated: x and y do not decouple


def noisy(t: np.ndarray, cov: np.ndarray, seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    covs = np.tile(cov, (len(t), 1, 1))
    return WALK.position(LEFT, t) + rng.multivariate_normal([0, 0], cov, len(t)), covs


def test_data_knots_equal_dense_transcription_of_paper_on_uniform_times():
    t = np.arange(0.0, 2.0, 0.1)
    c, covs = noisy(t, P_FULL)
    paper = paper_dense_solve(t, c, covs)
    ours = SplineSmoother(alphas=PAPER_ALPHAS, knots="data").fit(t, c, covs)
    te = np.linspace(0.0, t[-1], 401)
    # Both solve the same 160-unknown SPD system; cond(M1) ~ 1e9 here, so
    # agreement to ~1e-16 * cond * |x| ~ 1e-7 m is all double precision gives.
    assert np.max(np.abs(ours.position(te) - paper.position(te))) < 1e-7
    assert np.max(np.abs(ours.velocity(te) - paper.velocity(te))) < 1e-5
    assert np.max(np.abs(ours.position(te) - WALK.position(LEFT, te))) > 1e-4  # not interpolating truth


@pytest.mark.parametrize("mode", ["grid", "data"])
def test_banded_equals_dense_solve(mode):
    rng = np.random.default_rng(5)
    t = np.sort(rng.uniform(0.0, 1.5, 40))
    c, covs = noisy(t, P_FULL)
    sm = SplineSmoother(knots=mode, knot_spacing=0.03)
    a, b = sm.fit(t, c, covs), sm.fit_dense(t, c, covs)
    _, banded, _ = sm.normal_equations(t, c, covs)
    scaled, d = equilibrate(banded)
    # both solve the equilibrated system D M1 D y = D b (x = D y); backward-stable
    # solvers agree to ~ eps * cond * |y| in y
    y_a, y_b = a.states.ravel() / d, b.states.ravel() / d
    tol = 10 * np.finfo(float).eps * np.linalg.cond(banded_to_dense(scaled)) * np.max(np.abs(y_b))
    assert np.max(np.abs(y_a - y_b)) < tol
    assert np.max(np.abs(a.states[:, 0] - b.states[:, 0])) < 1e-5  # positions: 10 um, far below any noise


def test_value_and_three_derivatives_continuous_at_knots_fourth_not():
    t = np.arange(0.0, 1.5, 0.033)
    c, covs = noisy(t, P_FULL)
    traj = SplineSmoother(knot_spacing=0.05).fit(t, c, covs)
    k = traj.knots[1:-1]
    eps = 1e-7
    for d in range(4):
        jump = traj.evaluate(k + eps, d) - traj.evaluate(k - eps, d)
        scale = np.max(np.abs(traj.evaluate(k, d))) + 1.0
        assert np.max(np.abs(jump)) < 1e-3 * scale, d
    assert np.max(np.abs(traj.evaluate(k + eps, 4) - traj.evaluate(k - eps, 4))) > 1.0  # pieces are not one polynomial


def test_close_observations_grid_knots_stay_accurate():
    """Three unsynchronised sensors: observations 2 us apart.  Paper knots
    (one per observation) put a/h^5 ~ 3e24 into M1; grid knots do not care."""
    base = np.arange(0.0, 3.0, 0.1)
    t = np.sort(np.concatenate([base, base + 2e-6, base + 0.05]))
    sigma = 0.004
    c, covs = noisy(t, np.eye(2) * sigma**2, seed=11)
    traj = SplineSmoother().fit(t, c, covs)
    te = np.linspace(0.2, 2.8, 500)
    rmse = np.sqrt(np.mean(np.sum((traj.position(te) - WALK.position(LEFT, te)) ** 2, axis=1)))
    # A smoother of n=90 points with isotropic noise sigma cannot do worse than
    # the raw per-axis sigma*sqrt(2) unless it is broken (bias from 1e-4 penalties
    # on this 6 m/s^2 trajectory is < 1 mm); a broken solve gives metres.
    assert rmse < sigma * np.sqrt(2)
    # the paper's knots on the same data, after merging within 1 ms: same accuracy
    merged = SplineSmoother(knots="data", merge_window=1e-3).fit(t, c, covs)
    rmse_m = np.sqrt(np.mean(np.sum((merged.position(te) - WALK.position(LEFT, te)) ** 2, axis=1)))
    assert rmse_m < sigma * np.sqrt(2)
    assert len(merged.knots) == 2 * len(base)


def test_merge_close_is_information_weighted():
    t = np.array([0.0, 1e-6, 0.5])
    c = np.array([[0.0, 0.0], [1.0, 2.0], [5.0, 5.0]])
    covs = np.array([np.eye(2), np.eye(2) * 3.0, np.eye(2)])
    tm, cm, pm = merge_close(t, c, covs, 1e-3)
    assert len(tm) == 2
    assert cm[0] == pytest.approx([0.25, 0.5])  # weights 1 and 1/3
    assert pm[0] == pytest.approx(np.eye(2) * 0.75)


def test_accuracy_against_truth_three_sensor_rate():
    """30 observations/s, sigma 5 mm: smoothed RMSE must beat the raw noise by
    the averaging the smoother does; we require at least a factor 1.5 (a
    window of ~5 observations would give sqrt(5) = 2.2)."""
    rng = np.random.default_rng(2)
    t = np.sort(rng.uniform(0.0, 3.0, 90))
    sigma = 0.005
    c, covs = noisy(t, np.eye(2) * sigma**2, seed=21)
    traj = SplineSmoother().fit(t, c, covs)
    err = traj.position(t) - WALK.position(LEFT, t)
    rmse = np.sqrt(np.mean(np.sum(err**2, axis=1)))
    raw = sigma * np.sqrt(2)
    assert rmse < raw / 1.5


@pytest.mark.parametrize("bad, match", [
    (dict(alphas=(1e-4, 1e-4, 0.0)), "alpha3"),
    (dict(knots="spline"), "knots"),
    (dict(knot_spacing=0.0), "knot_spacing"),
])
def test_bad_parameters_rejected_with_reason(bad, match):
    with pytest.raises(ValueError, match=match):
        SplineSmoother(**bad)


def test_bad_observation_named():
    t = np.array([0.0, 0.1, 0.2])
    c = np.zeros((3, 2))
    covs = np.tile(np.eye(2) * 1e-4, (3, 1, 1))
    covs[1] = [[1e-4, 0.0], [0.0, -1e-4]]
    with pytest.raises(ValueError, match="observation 1"):
        SplineSmoother().fit(t, c, covs)


def test_position_and_velocity_at_full_stamps_and_on_a_grid():
    """Eq. 29 at Algorithm 1's full time stamps (a leg occluded for 0.3 s) and on
    a regular grid, against the analytic position and velocity."""
    from leg_detector.detection.full_stamps import full_stamps
    scans = np.arange(0.0, 3.0, 0.1)
    seen = np.where((scans > 1.2) & (scans < 1.5), np.nan, scans + 0.004)
    tau = full_stamps(seen, 0.1)
    obs_t = seen[np.isfinite(seen)]
    sigma = 0.002
    c, covs = noisy(obs_t, np.eye(2) * sigma**2, seed=31)
    traj = SplineSmoother().fit(obs_t, c, covs)
    assert np.all(np.isfinite(tau)) and np.allclose(np.diff(tau), 0.1, atol=1e-9)
    inner = (tau > 0.2) & (tau < 2.8)
    err = traj.position(tau[inner]) - WALK.position(LEFT, tau[inner])
    # observed stamps: smoothed error < raw sigma*sqrt(2); the three bridged
    # stamps of the 0.3 s gap: < 1 cm (a degree-7 spline over 6 m/s^2 motion)
    assert np.max(np.linalg.norm(err, axis=1)) < 0.01
    t, p, v = traj.sample(100.0)
    assert np.allclose(np.diff(t), 0.01)
    sel = (t > 0.3) & (t < 2.7)
    v_err = np.linalg.norm(v[sel] - WALK.velocity(LEFT, t[sel]), axis=1)
    # velocity noise of a smoother with ~0.1 s kernel on 2 mm noise: ~sigma/0.1 s*sqrt(2) ~ 0.03 m/s;
    # the occluded stretch without data is allowed 3x that
    assert np.sqrt(np.mean(v_err**2)) < 0.1


def test_longest_gap_is_the_longest_stretch_of_the_interval_without_an_observation() -> None:
    traj = SplineTrajectory(np.array([0.0, 10.0]), np.zeros((2, 4, 2)), np.array([1.0, 1.1, 2.0, 2.1, 5.0]))
    assert traj.longest_gap(1.0, 1.1) == pytest.approx(0.1)
    assert traj.longest_gap(1.05, 1.08) == pytest.approx(0.03)    # inside one gap: all of the interval
    assert traj.longest_gap(1.9, 2.05) == pytest.approx(0.1)      # 1.9 -> 2.0 (the gap before 1.9 is cut)
    assert traj.longest_gap(2.0, 6.0) == pytest.approx(2.9)       # 2.1 -> 5.0
    assert traj.longest_gap(0.2, 1.0) == pytest.approx(0.8)       # before the data begin
    assert traj.longest_gap(4.5, 7.0) == pytest.approx(2.0)       # after the data end
    assert SplineTrajectory(np.array([0.0, 1.0]), np.zeros((2, 4, 2))).longest_gap(0.0, 1.0) == 0.0


def test_on_grid_is_evaluate_on_any_stretch_of_the_global_grid() -> None:
    """on_grid(t) equals evaluate(t) bit for bit on stretches of the global grid asked
    for in any order (the cache grows to their union), is read-only, and evaluates any
    other t directly."""
    from gait_fusion.core.events import speed_grid
    obs_t = np.arange(0.0, 3.0, 0.1) + 0.004
    c, covs = noisy(obs_t, P_FULL, seed=5)
    traj = SplineSmoother().fit(obs_t, c, covs)
    fresh = SplineSmoother().fit(obs_t, c, covs)
    rng = np.random.default_rng(7)
    rate = 200.0
    for _ in range(200):
        lo = rng.uniform(traj.t_start, traj.t_end)
        t = speed_grid(lo, min(lo + rng.choice([0.0, 0.01, 0.4, 3.0]), traj.t_end), rate)
        for d in range(4):
            got = traj.on_grid(t, rate, d)
            assert np.array_equal(got, fresh.evaluate(t, d)) and not (len(t) and got.flags.writeable)
    off = np.array([0.1234, 0.5, 2.0001])
    assert np.array_equal(traj.on_grid(off, rate, 1), fresh.evaluate(off, 1))
    assert traj.on_grid(np.zeros(0), rate).shape == (0, 2)
