"""Gait check: whether the tracked pair of leg candidates walks like a person.

A person's two legs alternate: one stands while the other swings past it, so
over a few steps each leg travels and their fore-aft separation
``f = (a - b) . d`` (``d`` the walking direction) changes sign at every step,
while their lateral separation ``cross(d, a - b)`` keeps its sign and stays
within a hip width.  Furniture seen from a moving robot moves rigidly as a
pair (``a - b`` constant: ``f`` keeps its sign); a walker's leg paired with a
still object has one member that never travels; a pair whose identities jump
between unrelated objects has no consistent lateral order.

Over the last ``window`` seconds of the identities' positions the check is

* at least ``MIN_PAIRS`` scans with both legs, ``MIN_LEG_SCANS`` with each;
* each leg's extent (the larger side of its positions' bounding box) >= ``min_travel``;
* ``max f >= swing / 2`` and ``min f <= -swing / 2`` (the legs pass each other);
  where the pair scans show one sign only, ``MIN_HIDDEN_PASSES`` of each leg's
  sightings since the last turn may show the other, against the other leg's
  position interpolated between its sightings on either side where that puts it
  in the seen leg's shadow (``interpolated_separations``): a sensor looking along
  the walk sees the rear leg only while it is laterally clear of the front one,
  often for one of the two orders only;
* in at least ``lateral_share`` of the pair scans the lateral separation has
  the majority sign, and in as many it is at most ``max_lateral``.

A turn (``add`` with ``turning``: the classifier saw the pair rotate) clears the
pair scans: their lateral order is that of a direction the person no longer walks
in, and judged against the new one they would fail a person who turned and walks
back.

``walking`` is None while the window holds too few scans to judge.
"""
from __future__ import annotations

from collections import deque

import numpy as np

Point = tuple[float, float]
_Positions = tuple[deque[float], deque[float], deque[float]]
MIN_PAIRS = 4
"""Scans with both legs the check needs in its window."""
MIN_LEG_SCANS = 3
"""Scans of each leg the check needs in its window."""
MIN_HIDDEN_PASSES = 2
"""Sightings against a hidden leg's interpolated place that must show the order the
pair scans do not (one can be the interpolation's corner cut across a swing)."""
SHADOW_WIDTH = 0.2
"""m: an unseen leg lies in the seen one's shadow when its interpolated centre is
within this of the seen leg's line of sight (two shins touch at a leg diameter,
0.11-0.17 m on the walkers measured, plus the interpolation's error)."""


class GaitCheck:
    """The tracked identities' recent positions and the gait test over them."""

    def __init__(self, window: float, swing: float, min_travel: float, max_lateral: float,
                 lateral_share: float) -> None:
        self.window, self.swing, self.min_travel = window, swing, min_travel
        self.max_lateral, self.lateral_share = max_lateral, lateral_share
        self.legs: tuple[_Positions, _Positions] = ((deque(), deque(), deque()), (deque(), deque(), deque()))
        """(times, xs, ys) of each identity's positions in the window."""
        self.pairs: deque[tuple[float, float, float]] = deque()
        """(t, a - b) of the scans with both identities since the last turn."""

    def add(self, t: float, a: Point | None, b: Point | None, turning: bool = False) -> None:
        """This scan's positions of identity A and B (None = not seen); ``turning``: the
        pair turns in this scan, and the lateral order seen before is forgotten."""
        for (ts, xs, ys), x in zip(self.legs, (a, b)):
            if x is not None:
                ts.append(t)
                xs.append(x[0])
                ys.append(x[1])
        if turning:
            self.pairs.clear()
        elif a is not None and b is not None:
            self.pairs.append((t, a[0] - b[0], a[1] - b[1]))
        self.expire(t)

    def expire(self, t: float) -> None:
        """Drop what is older than ``window`` at time ``t``."""
        window = self.window
        for ts, xs, ys in self.legs:
            while ts and t - ts[0] > window:
                ts.popleft()
                xs.popleft()
                ys.popleft()
        pairs = self.pairs
        while pairs and t - pairs[0][0] > window:
            pairs.popleft()

    def stood_still(self, duration: float, extent: float) -> bool:
        """Each identity's positions in the window span at least ``duration`` (s) and
        stay within ``extent`` (m; the larger side of their bounding box): the pair
        has stood still (a standing person or a piece of furniture)."""
        for ts, xs, ys in self.legs:
            if len(ts) < MIN_LEG_SCANS or ts[-1] - ts[0] < duration:
                return False
            if _extent(xs, ys) >= extent:
                return False
        return True

    def walking(self, d: tuple[float, float] | None) -> bool | None:
        """The window's verdict for walking direction ``d``: True (a person's gait),
        False (a rigid pair, a still member, no lateral order), None (too few scans)."""
        (a, _, _), (b, _, _) = self.legs
        if d is None or len(self.pairs) < MIN_PAIRS or len(a) < MIN_LEG_SCANS or len(b) < MIN_LEG_SCANS:
            return None
        # plain Python over the window's few dozen points: numpy's per-call overhead is ~10x the work
        for _, xs, ys in self.legs:
            if _extent(xs, ys) < self.min_travel:
                return False
        dx, dy = d
        f = [rx * dx + ry * dy for _, rx, ry in self.pairs]
        half = 0.5 * self.swing
        if not (max(f) >= half and min(f) <= -half) and not _passed_hidden(f, self.interpolated_separations(d), half):
            return False
        left = right = near = 0
        limit = self.max_lateral
        for _, rx, ry in self.pairs:
            lateral = dx * ry - dy * rx
            if lateral > 0:
                left += 1
            elif lateral < 0:
                right += 1
            if abs(lateral) <= limit:
                near += 1
        n = len(self.pairs)
        return max(left, right) / n >= self.lateral_share and near / n >= self.lateral_share


    def interpolated_separations(self, d: tuple[float, float]) -> list[float]:
        """Fore-aft separations ``(a - b) . d`` at the sightings of one leg since the
        pairs' first scan (the last turn) where the other leg was not seen and lies in
        its shadow: the other's position linearly interpolated between its own
        sightings before and after, farther from the sensor (the positions' origin)
        and within ``SHADOW_WIDTH`` of the seen leg's line of sight."""
        if not self.pairs:
            return []
        since = self.pairs[0][0]
        tracks = []
        for ts, xs, ys in self.legs:
            t = np.fromiter(ts, float, len(ts))
            keep = t >= since
            tracks.append((t[keep], np.fromiter(xs, float, len(xs))[keep], np.fromiter(ys, float, len(ys))[keep]))
        out: list[float] = []
        for own, other, sign in ((tracks[0], tracks[1], 1.0), (tracks[1], tracks[0], -1.0)):
            t, x, y = own
            to, xo, yo = other
            if len(to) < 2:
                continue
            hidden = (t > to[0]) & (t < to[-1]) & ~np.isin(t, to)
            t, x, y = t[hidden], x[hidden], y[hidden]
            qx, qy = np.interp(t, to, xo), np.interp(t, to, yo)
            rng = np.hypot(x, y)
            along = (qx * x + qy * y) / rng
            across = np.abs(qy * x - qx * y) / rng
            shadow = (along > rng) & (across <= SHADOW_WIDTH)
            out.extend((sign * ((x - qx) * d[0] + (y - qy) * d[1]))[shadow].tolist())
        return out


def _passed_hidden(seen: list[float], hidden: list[float], half: float) -> bool:
    """The pair scans ``seen`` show one fore-aft order beyond ``half`` and at least
    ``MIN_HIDDEN_PASSES`` of the ``hidden`` separations (interpolated_separations) the other."""
    if max(seen) >= half:
        return sum(h <= -half for h in hidden) >= MIN_HIDDEN_PASSES
    if min(seen) <= -half:
        return sum(h >= half for h in hidden) >= MIN_HIDDEN_PASSES
    return False


def _extent(xs: deque[float], ys: deque[float]) -> float:
    """The larger side of the positions' bounding box (m)."""
    return max(max(xs) - min(xs), max(ys) - min(ys))
