"""The walker against the commanded walk and the gait facts it must honour
(gait-background.md §5): steps, antiphase, stance share, shin creep, swing
peak, contacts at minimum shin speed, C1 velocity."""
from __future__ import annotations

import math

import numpy as np
import pytest

from lidar_driver.sim.scene import SPEEDS
from lidar_driver.sim.walker import SIDES, Walker, WalkSpec


def steady(walker: Walker) -> list:
    """Steps between gait initiation and the stop (the first two and last two are transitions)."""
    return walker.steps()[1:-2]


@pytest.mark.parametrize("speed", list(SPEEDS))
def test_noise_free_walk_reproduces_the_commanded_steps(speed: str) -> None:
    p = SPEEDS[speed]
    spec = WalkSpec(variability=0.0, n_strides=4, **p)  # type: ignore[arg-type]
    w = Walker(spec, t0=10.0)
    steps = steady(w)
    assert len(steps) >= 4
    for s in steps:
        assert s.step_length == pytest.approx(spec.step_length, abs=1e-6)
        assert s.stride_length == pytest.approx(2 * spec.step_length, abs=1e-6)
        assert s.step_time == pytest.approx(spec.step_length / spec.speed, abs=1e-6)
        assert s.stride_time == pytest.approx(2 * spec.step_length / spec.speed, abs=1e-6)
        assert s.step_width == pytest.approx(spec.step_width, abs=1e-9)
    assert w.steps()[-1].step_length == pytest.approx(spec.step_length / 2, abs=1e-6)   # closing half step
    sides = [c.side for c in w.contacts()]
    assert all(a != b for a, b in zip(sides, sides[1:]))                                  # alternate
    assert sides[0] == spec.first_side


def test_variable_walk_is_consistent_with_the_command_in_the_mean() -> None:
    spec = WalkSpec(n_strides=30, seed=4, variability=0.02)
    steps = steady(Walker(spec))
    length = np.array([s.step_length for s in steps])
    step_t = np.array([s.step_time for s in steps])
    n = length.size
    # the mean of n steps has standard error s/sqrt(n); accept 5 standard errors
    assert abs(length.mean() - spec.step_length) < 5 * length.std(ddof=1) / math.sqrt(n)
    assert abs(step_t.mean() - spec.step_time) < 5 * step_t.std(ddof=1) / math.sqrt(n)
    # variability is present and of the commanded size (CV 2 % per step, a few % on differences)
    assert 0.005 < length.std() / spec.step_length < 0.06


def test_gait_shape_stance_creep_swing_peak_and_contacts() -> None:
    spec = WalkSpec(variability=0.0, n_strides=3)
    w = Walker(spec, 0.0)
    grid = np.arange(w.t0, w.t_end, 1e-4)
    vel = w.velocities(grid)
    speed = {s: np.linalg.norm(vel[s], axis=1) for s in SIDES}
    peak = max(speed[s].max() for s in SIDES) / spec.speed
    assert 2.5 <= peak <= 3.0
    walking = [st for st in w.stances() if st.t_on > w.t0 + spec.standing_before and st.t_off < w.t_end - 1]
    assert len(walking) >= 4
    for st in walking:
        p = w.positions(np.array([st.t_on, st.t_off]))[st.side]
        creep = p[1, 0] - p[0, 0]
        assert 0.25 <= creep <= 0.35
        stride = 2 * spec.step_time
        assert (st.t_off - st.t_on) / stride == pytest.approx(spec.stance_fraction, abs=0.01)
        inside = (grid >= st.t_on) & (grid <= st.t_off)
        t_min = grid[inside][np.argmin(speed[st.side][inside])]
        assert st.contact.t == pytest.approx(t_min, abs=2e-4)     # grid step 1e-4 s
        cp = w.positions(np.array([st.contact.t]))[st.side][0]
        assert (st.contact.x, st.contact.y) == pytest.approx(tuple(cp), abs=1e-12)
    # no backward motion, both legs at rest before and after
    assert all(vel[s][:, 0].min() > -1e-6 for s in SIDES)
    assert all(speed[s][0] == 0 and speed[s][-1] == 0 for s in SIDES)


def test_velocity_is_the_derivative_and_is_continuous() -> None:
    spec = WalkSpec(n_strides=2, seed=1)
    w = Walker(spec, 0.0)
    t = np.linspace(w.t0 + 0.01, w.t_end - 0.01, 4001)
    h = 1e-5
    for side in SIDES:
        fd = (w.positions(t + h)[side] - w.positions(t - h)[side]) / (2 * h)
        # central difference error h^2 |jerk| / 6 with |jerk| < 1e4 m/s^3: < 2e-7 m/s (+ rounding 1e-10/h)
        assert np.abs(fd - w.velocities(t)[side]).max() < 1e-4
        # acceleration has no jumps: one-sided slopes of v agree at every phase boundary to O(h |jerk|)
        for st in [s for s in w.stances() if s.side == side]:
            for tk in (st.t_on, st.t_off):
                if not (w.t0 < tk < w.t_end):
                    continue
                e = 1e-5
                v = w.velocities(np.array([tk - 2 * e, tk - e, tk + e, tk + 2 * e]))[side]
                left, right = (v[1] - v[0]) / e, (v[3] - v[2]) / e
                assert np.abs(left - right).max() < 0.5


def test_heading_and_start_only_move_the_walk() -> None:
    base = Walker(WalkSpec(seed=2), 0.0)
    turned = Walker(WalkSpec(seed=2, start=(2.0, 3.0), heading=1.0), 0.0)
    for a, b in zip(base.steps(), turned.steps()):
        assert (b.step_length, b.stride_length, b.step_width) == pytest.approx(
            (a.step_length, a.stride_length, a.step_width), abs=1e-9, nan_ok=True)
        c, s = math.cos(1.0), math.sin(1.0)
        assert (b.x, b.y) == pytest.approx((2 + c * a.x - s * a.y, 3 + s * a.x + c * a.y), abs=1e-9)
    left = base.positions(np.array([0.0]))["left"][0]
    assert left[1] > 0    # left leg on the left of the line of progression


@pytest.mark.parametrize("bad, match", [
    (dict(speed=-1.0), "speed"), (dict(first_side="middle"), "first_side"),
    (dict(n_strides=None), "exactly one"), (dict(stance_fraction=0.9), "stance_fraction"),
    (dict(speed=1.6, step_length=0.78), "no smooth"),
])
def test_bad_walks_are_rejected_with_a_reason(bad: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Walker(WalkSpec(**bad), 0.0)
