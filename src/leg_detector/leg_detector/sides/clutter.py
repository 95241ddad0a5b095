"""Static clutter: candidates that have not moved for ``static_time`` (a chair
leg, a table) can neither start a person nor keep a never-moving pair tracked
while a moving pair exists."""
from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence

Point = tuple[float, float]
STILL_RADIUS = 0.03
"""m: a candidate within this distance of a candidate ``static_time`` earlier has stayed put."""


class StaticClutter:
    """Remembers the recent scans' candidates and flags those that stayed put."""

    def __init__(self, static_time: float) -> None:
        self.static_time = static_time
        self.history: deque[tuple[float, list[Point]]] = deque()

    def restart(self, t: float, c: list[Point]) -> None:
        """Forget everything but this scan."""
        self.history = deque([(t, c)])

    def remember(self, c: list[Point], t: float) -> None:
        """This scan's candidates into the history :meth:`flags` looks back into."""
        history, horizon = self.history, self.static_time + 0.5
        history.append((t, c))
        while history and t - history[0][0] > horizon:
            history.popleft()

    def flags(self, c: list[Point], t: float) -> list[bool]:
        """Remember this scan; per candidate, whether it lies within STILL_RADIUS of
        a candidate of the latest scan at least ``static_time`` old."""
        self.remember(c, t)
        past, static_time = None, self.static_time
        for ht, h in reversed(self.history):
            if t - ht >= static_time:
                past = h
                break
        if not past or not c:
            return [False] * len(c)
        hypot, out = math.hypot, []
        for x0, x1 in c:                      # the nearest of the past candidates (past is not empty)
            nearest: float | None = None
            for y0, y1 in past:
                d = hypot(x0 - y0, x1 - y1)
                if nearest is None or d < nearest:     # min(): the first unless a later one is smaller
                    nearest = d
            out.append(nearest is not None and nearest < STILL_RADIUS)
        return out


def on_static_pair(tracked: Sequence[Point], c: list[Point], static: list[bool]) -> bool:
    """The tracked legs all sit on static candidates while another, moving pair exists."""
    if static.count(False) < 2:          # no other moving pair (tested first: it is cheaper)
        return False
    return all(any(st and math.hypot(x[0] - p[0], x[1] - p[1]) < STILL_RADIUS for x, st in zip(c, static))
               for p in tracked)
