"""The side classifier's parts against references: the line of progression
against np.polyfit, static clutter against its definition, the lateral
log-likelihood against its closed form."""
from __future__ import annotations

import math

import numpy as np
import pytest

from leg_detector.sides import Fixtures, ProgressionLine, StaticClutter, lateral_llr, on_static_pair


def _line(window: float = 1.0) -> ProgressionLine:
    return ProgressionLine(window, recent_window=0.5, min_progression=0.15, spread_floor=0.03)


def _walk(rng: np.random.Generator, n: int, speed: float, heading: float, t0: float = 1.7e9,
          noise: float = 0.01) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = t0 + np.sort(rng.uniform(0.0, 3.0, n))
    x = 2.0 + speed * math.cos(heading) * (t - t0) + rng.normal(0.0, noise, n)
    y = -1.0 + speed * math.sin(heading) * (t - t0) + rng.normal(0.0, noise, n)
    return t, x, y


@pytest.mark.parametrize("seed", range(6))
def test_direction_is_the_least_squares_velocity_of_the_window(seed: int) -> None:
    """After every midpoint, the direction equals np.polyfit's slopes over the
    midpoints inside the window (unix-time stamps: the running sums must not lose
    precision), normalised; its sigma is the residual RMS (floored) over sqrt(S_tt)|v|."""
    rng = np.random.default_rng(seed)
    speed, heading = rng.uniform(0.5, 1.6), rng.uniform(-math.pi, math.pi)
    t, x, y = _walk(rng, 300, speed, heading)
    line = _line()
    checked = 0
    for k in range(len(t)):
        line.expire(t[k])
        line.add(t[k], x[k], y[k])
        inside = (t[k] - t[: k + 1]) <= line.window
        tw, xw, yw = t[: k + 1][inside], x[: k + 1][inside], y[: k + 1][inside]
        assert len(line.times) == len(tw)
        if len(tw) < 10 or not line.moving:
            continue
        vx, bx = np.polyfit(tw - tw[0], xw, 1)
        vy, by = np.polyfit(tw - tw[0], yw, 1)
        v = math.hypot(vx, vy)
        assert line.direction == pytest.approx((vx / v, vy / v), abs=1e-9)
        resid = np.hypot(xw - (bx + vx * (tw - tw[0])), yw - (by + vy * (tw - tw[0])))
        rms = max(float(np.sqrt(np.mean(resid ** 2))), 0.03)
        s_tt = float(np.sum((tw - tw.mean()) ** 2))
        assert line.direction_sigma == pytest.approx(rms / (math.sqrt(s_tt) * v), rel=1e-6)
        checked += 1
    assert checked > 200
    assert math.atan2(line.direction[1], line.direction[0]) == pytest.approx(heading, abs=0.05)


def test_standing_still_is_not_moving_and_keeps_the_last_direction() -> None:
    rng = np.random.default_rng(1)
    t, x, y = _walk(rng, 120, 1.2, 0.3, noise=0.005)
    line = _line()
    for tk, xk, yk in zip(t, x, y):
        line.expire(tk)
        line.add(tk, xk, yk)
    assert line.moving and line.direction is not None
    ts = t[-1] + np.arange(1, 60) * 0.05          # standing at the last point with 5 mm of sway
    kept = []
    for tk in ts:
        line.expire(tk)
        line.add(tk, x[-1] + rng.normal(0, 0.005), y[-1] + rng.normal(0, 0.005))
        if not line.moving:
            kept.append(line.direction)
    assert not line.moving and len(kept) > 40
    assert all(d == kept[0] for d in kept)        # frozen from the moment it stopped
    assert math.atan2(kept[0][1], kept[0][0]) == pytest.approx(0.3, abs=0.05)


def test_turn_in_place_stops_progress_within_the_recent_window() -> None:
    """Midpoints that advance over the window but not over its last recent_window: not moving."""
    line = _line()
    t = np.arange(0, 1.0, 0.05)
    for tk in t[:10]:
        line.add(float(tk), 1.2 * float(tk), 0.0)
    for tk in t[10:]:
        line.add(float(tk), 1.2 * 0.45, 0.0)       # stopped for the last 0.5 s
    assert not line.moving
    assert line.centre() == pytest.approx((float(np.mean([1.2 * min(tk, 0.45) for tk in t])), 0.0))


def test_static_clutter_flags_what_stayed_put_for_static_time() -> None:
    clutter = StaticClutter(static_time=0.3)
    chair, leg = (1.0, 1.0), (2.0, 0.0)
    flags = []
    for k in range(12):
        t = 0.1 * k
        flags.append(clutter.flags([chair, (leg[0] + 0.1 * k, leg[1])], t))
    assert [f[0] for f in flags] == [False] * 3 + [True] * 9     # the chair: from 0.3 s on
    assert not any(f[1] for f in flags)                         # the walking leg: never
    assert clutter.flags([], 1.2) == []
    # within 3 cm of where it was static_time ago = static; 3 cm or more = not
    clutter = StaticClutter(static_time=0.3)
    clutter.flags([(0.0, 0.0)], 0.0)
    assert clutter.flags([(0.029, 0.0), (0.0, 0.031)], 0.3) == [True, False]


def test_fixtures_are_places_seen_without_a_long_pause_for_fixture_time() -> None:
    """A mount seen in most scans (1 cm scatter, well within FIXTURE_RADIUS; hidden 0.5 s, then
    2 s) is a fixture from fixture_time on and stays one through the 2 s, longer than
    FIXTURE_GRACE; a walking leg never is one; a post hidden 1.5 s before it became a fixture
    is a new place when it reappears, a fixture fixture_time after that."""
    rng = np.random.default_rng(0)
    fixtures = Fixtures(fixture_time=5.0)
    mount, post = np.array([-0.17, -0.09]), (2.0, 1.0)
    seen: dict[str, list[tuple[float, bool]]] = {"mount": [], "leg": [], "post": []}
    for k in range(121):
        t = 0.1 * k
        c = {"leg": (0.5 * t - 2.0, 1.5)}
        if not (2.0 <= t < 2.5 or 7.0 <= t < 9.0):
            x, y = mount + rng.normal(0.0, 0.01, 2)
            c["mount"] = (float(x), float(y))
        if t < 3.0 or t >= 4.5:
            c["post"] = post
        for name, flag in zip(c, fixtures.flags(list(c.values()), t)):
            seen[name].append((t, flag))
    eps = 1e-9
    assert all(flag == (t >= 5.0 - eps) for t, flag in seen["mount"]), seen["mount"]
    assert len(seen["leg"]) == 121 and not any(flag for _, flag in seen["leg"])
    assert all(flag == (t >= 4.5 + 5.0 - eps) for t, flag in seen["post"]), seen["post"]


def test_a_tracked_pair_on_static_candidates_yields_only_to_another_moving_pair() -> None:
    c = [(0.0, 0.0), (0.2, 0.0), (3.0, 0.0), (3.2, 0.0)]
    tracked = [(0.01, 0.0), (0.2, 0.01)]
    assert on_static_pair(tracked, c, [True, True, False, False])
    assert not on_static_pair(tracked, c, [True, True, False, True])       # no other moving pair
    assert not on_static_pair(tracked, c, [True, False, False, False])     # one tracked leg moves


@pytest.mark.parametrize("heading", [0.0, 1.0, -2.5])
def test_lateral_llr_closed_form(heading: float) -> None:
    """A leg w/2 to the left of the line gives +w^2/(2 var) in the one-leg form,
    a pair w apart laterally gives 2w^2/var; fore-aft offset inflates var by
    (sigma_d * along)^2; the clamp bounds it; mirrored offsets negate it."""
    d = (math.cos(heading), math.sin(heading))
    left = (-d[1], d[0])
    w, sway, sig = 0.10, 2 * 0.03 ** 2, 0.05
    one = (left[0] * w / 2, left[1] * w / 2)
    assert lateral_llr(d, sig, sway, one, w, 100.0) == pytest.approx(w * (w / 2) / sway)
    ahead = 0.4
    pair = (left[0] * w + d[0] * ahead, left[1] * w + d[1] * ahead)
    var = sway + (sig * ahead) ** 2
    assert lateral_llr(d, sig, sway, pair, 2 * w, 100.0) == pytest.approx(2 * w * w / var)
    assert lateral_llr(d, sig, sway, (-pair[0], -pair[1]), 2 * w, 100.0) == pytest.approx(-2 * w * w / var)
    assert lateral_llr(d, sig, sway, pair, 2 * w, 1.5) == 1.5
