"""Foot contacts (speed minima between swing peaks) and GAITRite gait
parameters against an analytic walk with exact contacts."""
import numpy as np
import pytest

from gait_fusion.association import associate
from gait_fusion.combination import LEFT, RIGHT
from gait_fusion.gait_parameters import step_parameters, summarise
from gait_fusion.spline_smoother import SplineSmoother
from gait_fusion.steps import Contact, StepConfig, detect_contacts
from gait_fusion.synthetic import AnalyticWalk, SensorModel, fused_observations, triangle_sensors
from leg_detector.frames import Pose2D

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
        truth = WALK.contact_times(side, 0.0, WALK.duration)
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


def test_step_config_rejects_bad_values():
    with pytest.raises(ValueError, match="min_swing_speed"):
        StepConfig(min_swing_speed=0.0)
