"""Combination into the reference frame (eq. 24, 25 corrected to R P R^T) and
side association against simulated label confusion."""
import numpy as np
import pytest

from gait_fusion.core.association import AssociationConfig, associate, settled_before
from gait_fusion.core.combination import LEFT, RIGHT, combine
from gait_fusion.testing.synthetic import AnalyticWalk, fused_observations, triangle_sensors
from leg_detector.shared.frames import Pose2D
from leg_detector.shared.observation import LegObservation


def test_combination_covariance_monte_carlo():
    """Transform noisy sensor-frame samples through the combination path and
    compare the sample covariance with the combined covariance."""
    rng = np.random.default_rng(4)
    pose = Pose2D(2.0, -1.0, np.deg2rad(115.0))
    p_s = np.array([[9e-5, -3e-5], [-3e-5, 2.5e-5]])
    centre = np.array([1.5, 0.7])
    n = 20_000
    samples = rng.multivariate_normal(centre, p_s, n)
    obs = [LegObservation("b", "left", 1.0, 0.01 * i, s, p_s, 8, "gls") for i, s in enumerate(samples)]
    fused = combine(obs, {"b": pose})
    sample_cov = np.cov(fused.centre.T)
    cov = fused.covariance[0]
    # std of a sample covariance entry: sqrt((s_ii s_jj + s_ij^2) / n)
    tol = 5 * np.sqrt((np.outer(np.diag(cov), np.diag(cov)) + cov**2) / n)
    assert np.all(np.abs(sample_cov - cov) < tol)
    r = pose.matrix
    paper_eq25 = r.T @ p_s @ r
    assert np.any(np.abs(sample_cov - paper_eq25) > 10 * tol)
    assert np.mean(fused.centre, axis=0) == pytest.approx(pose.apply(centre), abs=5 * np.sqrt(np.max(cov) / n))


def test_combination_sorts_by_time_and_requires_extrinsics():
    p = np.eye(2) * 1e-4
    obs = [LegObservation("a", "left", 1.0, 0.2, np.array([1.0, 0.0]), p, 5, "gls"),
           LegObservation("b", "right", 1.0, 0.1, np.array([1.0, 0.0]), p, 5, "gls")]
    fused = combine(obs, {"a": Pose2D(), "b": Pose2D(0.0, 0.0, np.pi / 2)})
    assert fused.t.tolist() == [0.1, 0.2]
    assert fused.centre[0] == pytest.approx([0.0, 1.0])
    assert fused.side.tolist() == [RIGHT, LEFT]
    with pytest.raises(ValueError, match=r"no extrinsics for sensor\(s\) \['b'\]"):
        combine(obs, {"a": Pose2D()})


def _truth_sides(fused, walk):
    """True side of each observation: the nearer true leg at its time."""
    d_l = np.linalg.norm(fused.centre - walk.position(LEFT, fused.t), axis=1)
    d_r = np.linalg.norm(fused.centre - walk.position(RIGHT, fused.t), axis=1)
    return np.where(d_l < d_r, LEFT, RIGHT)


def test_association_repairs_one_sensors_swapped_labels():
    walk = AnalyticWalk(duration=6.0)
    fused = fused_observations(walk, triangle_sensors(), np.random.default_rng(8))
    truth = _truth_sides(fused, walk)
    assert np.all(truth == fused.side)  # the synthetic labels are right to start with
    swapped = fused.side.copy()
    burst = (fused.sensor == 1) & (fused.t > 2.0) & (fused.t < 3.5)  # lidar2 confuses the legs for 1.5 s
    swapped[burst] = 1 - swapped[burst]
    repaired, report = associate(fused.with_sides(swapped))
    kept = np.isin(fused.t, repaired.t)
    # noise (<= 25 mm) is far below the 0.12 m leg separation: every swapped
    # label must be repaired and at most a handful of observations dropped
    assert report.relabelled >= 0.95 * burst.sum()
    assert report.dropped <= 0.02 * len(fused)
    assert np.all(repaired.side == truth[kept])


def test_association_drops_an_outlier_that_fits_no_leg():
    walk = AnalyticWalk(duration=3.0)
    fused = fused_observations(walk, triangle_sensors(), np.random.default_rng(9))
    centre = fused.centre.copy()
    i = len(fused) // 2
    centre[i] += [0.0, 1.5]  # a chair leg 1.5 m to the side
    bad = type(fused)(fused.t, centre, fused.covariance, fused.side, fused.sensor, fused.sensors)
    _, report = associate(bad)
    assert i in report.dropped_index


def test_association_config_rejects_bad_values():
    with pytest.raises(ValueError, match="gate"):
        AssociationConfig(gate=-1.0)


def test_confidence_prior_margin_is_twice_the_log_odds():
    m = AssociationConfig(max_confidence=0.95).prior_margins(np.array([0.0, 0.5, 0.9, 0.95, 1.0]))
    assert m == pytest.approx([0.0, 0.0, 2 * np.log(9.0), 2 * np.log(19.0), 2 * np.log(19.0)])
    with pytest.raises(ValueError, match="max_confidence"):
        AssociationConfig(max_confidence=1.0)


def test_association_with_one_sensor_swapped_and_another_unsure():
    """lidar2 labels every leg the wrong way round, confidently (1.0); lidar3 is
    below the decoder's threshold (side 'unknown') with guesses right with
    probability 0.7, published as confidence 0.7 (calibrated).  The gate and the
    prior must give every kept observation its true leg and keep the smoothed
    trajectories on the true ones."""
    from gait_fusion.core.spline import SplineSmoother
    walk = AnalyticWalk(duration=6.0)
    rng = np.random.default_rng(21)
    fused = fused_observations(walk, triangle_sensors(), rng)
    truth = _truth_sides(fused, walk)
    side, guess, conf = fused.side.copy(), fused.side.copy(), np.ones(len(fused))
    two, three = fused.sensor == 1, fused.sensor == 2
    side[two] = guess[two] = 1 - side[two]
    wrong = three & (rng.random(len(fused)) < 0.3)
    guess[wrong] = 1 - guess[wrong]
    side[three], conf[three] = -1, 0.7
    repaired, report = associate(fused.with_sides(side).with_guesses(guess, conf))
    kept = np.isin(fused.t, repaired.t)
    # before a leg's velocity is known (velocity_baseline: its first 0.05 s) its
    # prediction spans both legs and the first label decides; from then on (0.4 s
    # margin) every observation must be on its true leg, every swapped one repaired
    settled = fused.t > 0.4
    right = repaired.side == truth[kept]
    assert np.all(right[settled[kept]]) and (~right).sum() <= 4
    assert np.all(kept[two & settled]) and report.relabelled >= (two & settled).sum()
    assert kept[three].mean() >= 0.98
    # trajectory against the truth: the observations' RMS error is
    # sqrt(mean tr P) = 18 mm here; the alpha=1e-2 spline averages ~10 of them
    # (~30 per second and leg): ~5.7 mm RMSE expected; over ~10 independent
    # 0.5 s stretches an RMSE spreads by ~1/sqrt(20) = 22 %, so 10 mm is > 3 sigma
    # above it.  (The side check above is the sharp one: nothing torn.)
    smoother = SplineSmoother()
    for code in (LEFT, RIGHT):
        leg = repaired.of_side(code)
        tr = smoother.fit(leg.t, leg.centre, leg.covariance)
        t = np.linspace(0.5, walk.duration - 0.5, 500)
        err = np.linalg.norm(tr.position(t) - walk.position(code, t), axis=1)
        assert np.sqrt(np.mean(err ** 2)) < 0.010, (code, np.sqrt(np.mean(err ** 2)), err.max())


def _standing_pair(rng: np.random.Generator, seconds: float = 3.0) -> list[LegObservation]:
    """A person standing: sensor a sees both legs every 0.1 s at 1.5 mm, sensor b
    the left one 86 ms later at 6 mm, off by a bias cycling through the 1-2 cm a
    second viewpoint's centre differs by (the emulator's triangle walk: lidar2
    against lidar1 on the standing left leg)."""
    left, right = np.array([1.478, -1.665]), np.array([1.325, -1.930])
    b_bias = np.array([[-0.005, 0.003], [0.001, -0.006], [-0.014, 0.0], [0.006, -0.004]])
    obs = []

    def leg(sensor: str, side: str, t: float, c: np.ndarray, sd: float) -> None:
        obs.append(LegObservation(sensor, side, 0.998, t, c + rng.normal(0, sd, 2), np.eye(2) * sd ** 2, 8,
                                  "gls", side))
    for k in range(int(seconds * 10)):
        t = 0.1 * k
        leg("a", "left", t, left, 0.0015)
        leg("a", "right", t + 0.002, right, 0.0015)
        leg("b", "left", t + 0.086, left + b_bias[k % 4], 0.006)
    return obs


@pytest.mark.parametrize("seam", [False, True])
def test_a_standing_pair_keeps_its_labels_across_sensors_and_seams(seam: bool) -> None:
    """Every label is right and the legs stand 0.3 m apart: nothing may be
    relabelled or dropped.  The fits' covariances (1.5 / 6 mm) hold only range
    noise; a second sensor's centre 1-2 cm off, or a leg at a turn's seam fitted
    twice (2.1 cm apart, 0.3 ms apart, its scan's other leg unseen), is within the
    centre error (AssociationConfig.centre_error).  Without it (1e-9 m) the
    unobserved leg's 0.3 m gate (max_acceleration over 0.1 s) takes such a
    centre: a standing leg jumps to the other and back, a false contact."""
    poses = {"a": Pose2D(0.0, 0.0, 0.0), "b": Pose2D(0.0, 0.0, 0.0)}
    obs = _standing_pair(np.random.default_rng(3))
    if seam:
        obs = [o for o in obs if not (o.sensor == "a" and o.side == "left" and abs(o.t - 1.5) < 1e-9)]
        obs.append(LegObservation("a", "right", 0.997, 1.5023, np.array([1.328, -1.951]), np.eye(2) * 0.0015 ** 2,
                                  9, "gls", "right"))
    fused = combine(obs, poses)
    _, report = associate(fused)
    assert (report.relabelled, report.dropped) == (0, 0), report
    _, bare = associate(fused, AssociationConfig(centre_error=1e-9))
    assert bare.relabelled + bare.dropped > 0, "the case no longer tests the centre error"


def test_the_association_before_settled_before_is_what_all_the_data_give():
    """A window's association against the association of all the data: one sensor labels
    confidently, two others are below the decoder's threshold (side unknown, guesses right
    with probability 0.7).  The backward sweep places the unlabelled observations the
    forward one left from the legs' estimates after them, so a window placed some near its
    end otherwise than all the data do; from settled_before on it may, before it never:
    every observation before it is kept or dropped, on the same side, as with all the data."""
    walk = AnalyticWalk(duration=8.0)
    rng = np.random.default_rng(5)
    fused = fused_observations(walk, triangle_sensors(), rng)
    truth = _truth_sides(fused, walk)
    unsure = fused.sensor != 0
    guess = np.where(unsure & (rng.random(len(fused)) < 0.3), 1 - truth, truth)
    side = np.where(unsure, -1, truth)
    obs = fused.with_sides(side).with_guesses(guess, np.where(unsure, 0.7, 1.0))
    full, _ = associate(obs)
    placed = {(t, x): s for t, x, s in zip(full.t, full.centre[:, 0], full.side)}
    differ_after = 0
    for end in np.arange(1.0, walk.duration - 0.5, 0.05):
        window, report = associate(obs.select(obs.t <= end))
        settled = settled_before(report, end)
        assert end - 0.6 <= settled   # no chain of backward decisions reaches further back here
        mine = {(t, x): s for t, x, s in zip(window.t, window.centre[:, 0], window.side)}
        before = (obs.t < settled) & (obs.t <= end)
        keys = list(zip(obs.t[before], obs.centre[before, 0]))
        assert [mine.get(k) for k in keys] == [placed.get(k) for k in keys], end
        after = (obs.t >= settled) & (obs.t <= end)
        keys = list(zip(obs.t[after], obs.centre[after, 0]))
        differ_after += sum(mine.get(k) != placed.get(k) for k in keys)
    assert differ_after > 0   # the window does differ from all the data after it


def test_settled_before_follows_the_chains_of_backward_decisions():
    """Backward decisions at 1.0, 3.0, 3.4 and 3.8 s in a window ending at 4.0 s: each reads
    the estimates up to reset_gap + 2 velocity_baseline = 0.5 s after it.  3.8 reads past the
    end, 3.4 reads 3.8 and 3.0 reads 3.4: not final; 1.0 is (2 s before the next one)."""
    from gait_fusion.core.association import AssociationReport
    report = AssociationReport(backward_t=np.array([1.0, 3.0, 3.4, 3.8]))
    assert settled_before(report, 4.0) == 3.0
    assert settled_before(report, 5.0) == np.inf   # 3.8 + 0.5 < 5: every one final
    assert settled_before(report, 3.5) == 3.0      # 3.8 is after the window's end
