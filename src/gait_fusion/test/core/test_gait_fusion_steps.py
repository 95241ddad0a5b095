"""Foot contacts (speed minima between swing peaks) and GAITRite gait
parameters against an analytic walk with exact contacts."""
import numpy as np
import pytest

from gait_fusion.core.association import associate
from gait_fusion.core.combination import LEFT, RIGHT
from gait_fusion.core.gait_parameters import step_parameters, summarise
from gait_fusion.core.spline import SplineSmoother
from gait_fusion.core.steps import Contact, StepConfig, detect_contacts, swing_peaks
from gait_fusion.testing.synthetic import AnalyticWalk, SensorModel, fused_observations, triangle_sensors
from leg_detector.shared.frames import Pose2D
from lidar_driver.sim.scene import SPEEDS
from lidar_driver.sim.walker import Walker, WalkSpec

WALK = AnalyticWalk(speed=1.2, stride_time=1.1, duration=6.0)
NAMES = {LEFT: "left", RIGHT: "right"}


def exact_spline(side: int):
    """The analytic leg sampled at 200 Hz with 10 um noise-free 'covariance':
    the spline reproduces the truth to ~1e-6 m."""
    t = np.arange(0.0, WALK.duration, 0.005)
    covs = np.tile(np.eye(2) * 1e-10, (len(t), 1, 1))
    return SplineSmoother(alphas=(1e-12, 1e-12, 1e-12)).fit(t, WALK.position(side, t), covs)


def defined_contacts(side: int, lo: float, hi: float, margin: float = 0.0) -> np.ndarray:
    """True contacts with a swing peak on both sides inside [lo, hi], plus the
    first / last one when the data begin / end in that leg's swing (open ends,
    steps.py): the analytic walk starts and ends abruptly, mid-stride."""
    truth = WALK.contact_times(side, 0.0, WALK.duration)
    v = np.hypot(*WALK.velocity(side, np.array([lo, lo + 0.01, hi - 0.01, hi])).T)
    swing = StepConfig().min_swing_speed
    first = -margin if v[0] >= swing + 0.2 and v[1] < v[0] else WALK.stride_time / 2 + margin
    last = -margin if v[3] >= swing + 0.2 and v[2] < v[3] else WALK.stride_time / 2 + margin
    return truth[(truth - first > lo) & (truth + last < hi)]


def test_contacts_of_exact_trajectory_are_the_speed_minima():
    for side in (LEFT, RIGHT):
        contacts = detect_contacts(exact_spline(side), NAMES[side])
        peaks_inside = defined_contacts(side, 0.0, WALK.duration - 0.005)
        assert len(contacts) == len(peaks_inside)
        t = np.array([c.t for c in contacts])
        # parabolic refinement of a cos-shaped minimum sampled at 5 ms: the
        # error is 4th order in the sample spacing, < 0.1 ms
        assert np.max(np.abs(t - peaks_inside)) < 1e-4
        xy = np.array([[c.x, c.y] for c in contacts])
        assert np.max(np.abs(xy - WALK.position(side, peaks_inside))) < 1e-5


def test_gait_parameters_match_definitions_on_a_rotated_walk():
    contacts = [c for s in (LEFT, RIGHT) for c in detect_contacts(exact_spline(s), NAMES[s])]
    pose = Pose2D(3.0, -2.0, np.deg2rad(35.0))  # the same walk in another direction
    turned = []
    for c in contacts:
        x, y = pose.apply(np.array([c.x, c.y]))
        turned.append(Contact(c.side, c.t, float(x), float(y), c.speed))
    steps = step_parameters(turned)
    v, T, w = WALK.speed, WALK.stride_time, WALK.width
    inner = [s for s in steps if np.isfinite(s.step_length) and np.isfinite(s.stride_length)]
    assert len(inner) >= 6
    for s in inner:
        assert s.step_length == pytest.approx(v * T / 2, abs=1e-4)
        assert s.stride_length == pytest.approx(v * T, abs=1e-4)
        assert s.step_time == pytest.approx(T / 2, abs=2e-4)
        assert s.stride_time == pytest.approx(T, abs=2e-4)
        assert s.step_width == pytest.approx(w, abs=1e-4)
    summary = summarise(steps)
    n = len(steps)
    assert summary.steps == n
    assert summary.cadence == pytest.approx(120.0 / T, rel=1e-3)
    assert summary.walking_distance == pytest.approx((n - 1) * v * T / 2, abs=1e-3)
    assert summary.speed == pytest.approx(v, rel=1e-3)
    left = summarise(steps, "left")
    assert left.cadence == pytest.approx(120.0 / T, rel=1e-3)


def test_contacts_from_three_noisy_sensors():
    """Realistic leg-centre noise (2 mm + 1 mm/m radially, x1.6 tangentially).
    Per-contact position error ~ smoothed position error (~4 mm) plus the stance
    speed v(1-beta) = 0.18 m/s times the contact-time error (~50 ms for this
    flat cos-shaped minimum with ~0.04 m/s speed noise): ~10 mm, so a step
    length (difference of two contacts) has ~14 mm std; RMSE bound 25 mm over
    ~8 steps (chi-square 95 % of 8 dof is 1.94 sigma^2 -> 1.4 sigma = 20 mm)."""
    sensors = {n: SensorModel(m.pose, m.rate_hz, m.offset, 0.002, 0.001) for n, m in triangle_sensors().items()}
    fused, _ = associate(fused_observations(WALK, sensors, np.random.default_rng(12)))
    contacts = []
    for side in (LEFT, RIGHT):
        o = fused.of_side(side)
        traj = SplineSmoother(alphas=(1e-2, 1e-2, 1e-2)).fit(o.t, o.centre, o.covariance)
        found = detect_contacts(traj, NAMES[side], StepConfig())
        truth = defined_contacts(side, traj.t_start, traj.t_end, 0.05)
        assert len(found) == len(truth)  # every contact, no false step
        dt = np.array([c.t for c in found]) - truth
        assert np.max(np.abs(dt)) < 0.12  # a fifth of a step
        contacts += found
    steps = [s for s in step_parameters(contacts) if np.isfinite(s.step_length)]
    err = np.array([s.step_length for s in steps]) - WALK.speed * WALK.stride_time / 2
    assert np.sqrt(np.mean(err**2)) < 0.025


def walker_leg_spline(walker: Walker, side: str, hide: tuple[float, float], rate: float = 10.0,
                      noise: float = 0.003, seed: int = 0):
    """One shin of a sim_walker walk seen by one 10 Hz sensor with ``noise`` (m, per
    axis), nothing seen inside ``hide``: its spline."""
    t = np.arange(walker.t0, walker.t_end, 1.0 / rate)
    t = t[(t < hide[0]) | (t > hide[1])]
    centres = walker.positions(t)[side] + noise * np.random.default_rng(seed).standard_normal((len(t), 2))
    return SplineSmoother().fit(t, centres, np.tile(np.eye(2) * noise**2, (len(t), 1, 1)))


def true_last_swing_peak(walker: Walker, side: str) -> float:
    t = np.arange(walker.t0, walker.t_end, 0.005)
    speed = np.linalg.norm(walker.velocities(t)[side], axis=1)
    return float(t[swing_peaks(t, speed, StepConfig())[-1]])


@pytest.mark.parametrize("speed", ["slow", "normal", "fast"])
def test_closing_contact_of_a_hidden_landing(speed):
    """The leg unseen from just after its last swing peak until 0.15 s or 0.3 s
    after it stops (the line layout's far leg at the walk's end: a 0.5-0.8 s gap).
    The spline alone stops early, or overshoots the stop by up to 27 cm (fast)
    and rings back, which the former rule missed or put 0.15-0.45 s late (and
    the ringing could add a swing peak: a false step).  Exactly one contact after
    the last swing peak, within 0.15 s of the truth: the mirrored swing doubles the
    spline's peak-time error at the gap's edge (up to half a 10 Hz sample, 50 ms)
    and adds the two half-strides' difference (2 % step-time variability, ~15 ms);
    measured 40-48 ms RMSE, max 74 ms over these cases.  Its position is the mean
    of the rest as seen after the gap, 0.1-0.5 s after it: ~4 observations of 3 mm
    noise, 1.5 mm sigma, plus what is left of the ringing; bound 6 mm (4 sigma;
    measured max 3.2 mm)."""
    for seed in range(4):
        walker = Walker(WalkSpec(n_strides=3, seed=seed, **SPEEDS[speed]))
        for side in ("left", "right"):
            closing = [c for c in walker.contacts() if c.side == side][-1]
            peak = true_last_swing_peak(walker, side)
            for after in (0.15, 0.3):
                traj = walker_leg_spline(walker, side, (peak + 0.02, closing.t + after), seed=seed)
                found = [c for c in detect_contacts(traj, side) if c.t > peak]
                assert len(found) == 1, (seed, side, after, [c.t - closing.t for c in found])
                c = found[0]
                assert abs(c.t - closing.t) < 0.15, (seed, side, after, c.t - closing.t)
                assert np.hypot(c.x - closing.x, c.y - closing.y) < 0.006, (seed, side, after)


def creeping_leg(t: np.ndarray, swings: int, stance_speed: float = 0.04, peak_speed: float = 2.5,
                 stride: float = 1.1, swing: float = 0.45, first: float = 0.5) -> np.ndarray:
    """(n, 2) forward positions of a leg that creeps at ``stance_speed`` between
    raised-cosine swings (peaks at first + k stride): a stance slow enough to pass
    for a rest (4 cm/s: 1.2 cm in rest_time, under rest_motion)."""
    fine = np.arange(0.0, t[-1] + 0.01, 0.001)
    v = np.full_like(fine, stance_speed)
    for k in range(swings):
        x = (fine - (first + k * stride)) / swing
        v += np.where(np.abs(x) < 0.5, (peak_speed - stance_speed) * 0.5 * (1 + np.cos(2 * np.pi * x)), 0.0)
    u = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(fine))])
    return np.column_stack([np.interp(t, fine, u), np.zeros(len(t))])


@pytest.mark.parametrize("end", [2.6, 2.65, 2.7])
def test_no_closing_contact_where_the_leg_swings_again(end):
    """A live window that ends in the leg's next swing (speed already above
    min_swing_speed, the peak not yet seen) after a creeping stance: that stance
    is not the leg's rest (the former rule took it for one: a false step in
    the line layout's live run, seed 2).  The same leg coming to rest after the
    second swing gives its closing contact (the creep's end: it stops there)."""
    rng = np.random.default_rng(4)
    t = np.arange(0.0, end, 1 / 30)
    centres = creeping_leg(t, swings=3) + 0.001 * rng.standard_normal((len(t), 2))
    traj = SplineSmoother().fit(t, centres, np.tile(np.eye(2) * 1e-6, (len(t), 1, 1)))
    found = detect_contacts(traj, "left", open_end=False)
    assert len(found) == 1 and abs(found[0].t - 1.05) < 0.02  # the stance between the two seen peaks only
    t = np.arange(0.0, 4.0, 1 / 30)      # a live window STAND_DECIDED + PEAK_AFTER_FO past the second peak
    centres = creeping_leg(t, swings=2) + 0.001 * rng.standard_normal((len(t), 2))
    traj = SplineSmoother().fit(t, centres, np.tile(np.eye(2) * 1e-6, (len(t), 1, 1)))
    found = detect_contacts(traj, "left", open_end=False)
    assert len(found) == 2 and found[1].t > 1.6 + 0.225  # a closing contact after the second swing


def test_step_config_rejects_bad_values():
    with pytest.raises(ValueError, match="min_swing_speed"):
        StepConfig(min_swing_speed=0.0)


def test_prominent_peaks_are_scipy_find_peaks() -> None:
    """prominent_peaks replaces scipy.signal.find_peaks(x, height, prominence) (whose import
    costs ~2 s): the same indices on noise, on integer runs (plateaus and ties, where the
    middle of a run is the peak) and on rounded random walks."""
    from scipy.signal import find_peaks

    from gait_fusion.core.steps import prominent_peaks
    rng = np.random.default_rng(0)
    for trial in range(3000):
        n = int(rng.integers(0, 60))
        x = (rng.normal(size=n), rng.integers(0, 4, size=n).astype(float),
             np.round(np.cumsum(rng.normal(size=n)), 1))[trial % 3]
        h, p = float(rng.uniform(-1, 2)), float(rng.uniform(0, 1.5))
        assert np.array_equal(prominent_peaks(x, h, p), find_peaks(x, height=h, prominence=p)[0]), (x, h, p)
