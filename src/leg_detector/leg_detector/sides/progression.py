"""The person's line of progression: the least-squares velocity of the midpoints
between the two legs over the last ``window`` seconds (paper §III-B, after [24]).

With u = t - t_ref, dx = x - x_ref, dy = y - y_ref about a reference midpoint,
the window's velocity is

    v = (S_ux - S_u S_x / n, S_uy - S_u S_y / n) / (S_uu - S_u^2 / n)

(the slope of ``np.polyfit(t, x, 1)`` and of ``np.polyfit(t, y, 1)``), kept by
running sums so that a midpoint costs O(1).  The direction's 1-sigma (rad) is
the residual spread about the fitted line over ``sqrt(S_tt) |v|``.
"""
from __future__ import annotations

import math
from collections import deque
from operator import mul

Point = tuple[float, float]


def at_least(x: float, floor: float) -> float:
    """``max(x, floor)``, the same value (NaN included) without a builtin call."""
    return floor if floor > x else x


class ProgressionLine:
    """The walking direction from the legs' midpoints over a sliding window.

    ``moving`` is true while the midpoints travel at least ``min_progression``
    over the window and still advance along the direction over its last
    ``recent_window`` seconds; while it is false the last direction is kept.
    """

    def __init__(self, window: float, recent_window: float, min_progression: float, spread_floor: float) -> None:
        self.window = window
        self.recent_window = recent_window
        self.min_progression = min_progression
        self.spread_floor = spread_floor
        self.times: deque[float] = deque()
        self.xs: deque[float] = deque()
        self.ys: deque[float] = deque()
        self._ref = (0.0, 0.0, 0.0)
        """(t, x, y) the running sums are taken about (a midpoint of the window)."""
        self._sums = [0.0] * 7
        """Sums of u, u^2, dx, dy, u dx, u dy, dx^2 + dy^2 over the window."""
        self.direction: tuple[float, float] | None = None
        self.direction_sigma = math.inf
        self.moving = False
        self.velocity: Point = (0.0, 0.0)
        """The midpoints' least-squares velocity while ``moving`` (m/s), else zero."""

    def centre(self) -> Point:
        """Mean of the window's midpoints (the centre line passes through it)."""
        n = len(self.xs)
        return sum(self.xs) / n, sum(self.ys) / n

    def expire(self, t: float) -> None:
        """Drop the midpoints older than ``window`` at time ``t``."""
        ts, window = self.times, self.window
        while ts and t - ts[0] > window:
            self._drop_oldest()

    def add(self, t: float, mid_x: float, mid_y: float) -> None:
        """One midpoint: the window's velocity, direction, its sigma and ``moving``."""
        ts, xs, ys = self.times, self.xs, self.ys
        ts.append(t)
        xs.append(mid_x)
        ys.append(mid_y)
        t0, x0, y0 = self._ref
        if len(ts) == 1 or t - t0 > 2.0 * self.window:
            self._rebase()
        else:
            u, dx, dy = t - t0, mid_x - x0, mid_y - y0
            m = self._sums
            m[0] += u
            m[1] += u * u
            m[2] += dx
            m[3] += dy
            m[4] += u * dx
            m[5] += u * dy
            m[6] += dx * dx + dy * dy
        n = len(ts)
        if n < 3:
            return
        su, suu, sx, sy, sux, suy, sqq = self._sums
        s = suu - su * su / n                     # sum of (t - t_mean)^2
        if s <= 0.0:
            return
        mx, my = sx / n, sy / n
        v = ((sux - su * mx) / s, (suy - su * my) / s)
        speed = math.hypot(*v)
        norm = at_least(speed, 1e-12)
        unit = (v[0] / norm, v[1] / norm)
        self.moving = (speed * (ts[-1] - ts[0]) >= self.min_progression
                       and self._still_progressing(unit))
        self.velocity = v if self.moving else (0.0, 0.0)
        if not self.moving:
            return  # standing still: keep the last direction
        vx, vy = v
        # sum of |(x, y) - mean - (t - t_mean) v|^2 = centred sum of squares - s |v|^2
        resid = (sqq - sx * mx - sy * my) - s * (vx * vx + vy * vy)
        rms, floor = (math.sqrt(resid / n) if resid > 0.0 else 0.0), self.spread_floor
        spread = rms if rms > floor else floor     # max(floor, rms)
        self.direction = (v[0] / speed, v[1] / speed)
        self.direction_sigma = spread / (math.sqrt(s) * speed)

    def _still_progressing(self, direction: tuple[float, float]) -> bool:
        """The last ``recent_window`` of midpoints advances along ``direction`` at
        at least the minimum progression rate: false while the person stops or
        turns in place, when the window's direction is stale."""
        ts, xs, ys = self.times, self.xs, self.ys
        since = ts[-1] - self.recent_window
        first = None
        for k, tk in enumerate(ts):               # the first recent midpoint (the last always is)
            if tk >= since:
                first = k
                break
        if first is None or first == len(ts) - 1:
            return False
        span = ts[-1] - ts[first]
        advance = (xs[-1] - xs[first]) * direction[0] + (ys[-1] - ys[first]) * direction[1]
        return span > 0 and advance >= self.min_progression * span / self.window

    def _drop_oldest(self) -> None:
        t0, x0, y0 = self._ref
        u, dx, dy = self.times.popleft() - t0, self.xs.popleft() - x0, self.ys.popleft() - y0
        m = self._sums
        m[0] -= u
        m[1] -= u * u
        m[2] -= dx
        m[3] -= dy
        m[4] -= u * dx
        m[5] -= u * dy
        m[6] -= dx * dx + dy * dy

    def _rebase(self) -> None:
        """The running sums recomputed about the window's first midpoint (bounds
        their rounding: every value stays within a few windows of the reference)."""
        ts, xs, ys = self.times, self.xs, self.ys
        t0, x0, y0 = self._ref = ts[0], xs[0], ys[0]
        u = [t - t0 for t in ts]
        dx = [x - x0 for x in xs]
        dy = [y - y0 for y in ys]
        self._sums = [sum(u), sum(map(mul, u, u)), sum(dx), sum(dy), sum(map(mul, u, dx)),
                      sum(map(mul, u, dy)), sum(map(mul, dx, dx)) + sum(map(mul, dy, dy))]
