"""Static clutter: candidates that have not moved for ``static_time`` (a chair
leg, a table) can neither start a person nor keep a never-moving pair tracked
while a moving pair exists; fixtures, places a candidate has been seen at for
``SideParams.fixture_time`` (the robot's own mount, furniture), cannot take
over a tracked leg that was elsewhere."""
from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence

Point = tuple[float, float]
STILL_RADIUS = 0.03
"""m: a candidate within this distance of a candidate ``static_time`` earlier has stayed put."""
FIXTURE_RADIUS = 0.05
"""m: a candidate within this distance of a place is seen there (the seconds-long drift of a
fitted centre on a still object: 2-5 cm on the leg_tracker bags)."""
FIXTURE_GRACE = 1.0
"""s: a place not seen for longer than this is forgotten, one that has been a fixture after
``fixture_time`` unseen (a mount hidden for a moment stays a fixture; a walker's footprint
is gone before the walk comes back to it)."""
FIXTURE_JUMP = 0.06
"""m: a tracked leg takes a fixture only within this distance of its last place (a walker
standing still becomes a fixture and keeps its tracks)."""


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


class Fixtures:
    """Places where a candidate has been seen, without a pause longer than FIXTURE_GRACE,
    for at least ``fixture_time``: a fixture stands there (the robot's mount, furniture),
    or a walker has stood there that long."""

    def __init__(self, fixture_time: float) -> None:
        self.fixture_time = fixture_time
        self.places: list[list[float]] = []
        """[x, y, first seen, last seen] of each place (x, y: its first sighting)."""

    def flags(self, c: list[Point], t: float) -> list[bool]:
        """Take in this scan's candidates; per candidate, whether the place it is seen at
        (the nearest within FIXTURE_RADIUS; a new place otherwise) is a fixture."""
        long = self.fixture_time
        places = [pl for pl in self.places
                  if t - pl[3] <= FIXTURE_GRACE or (pl[3] - pl[2] >= long and t - pl[3] <= long)]
        out, new = [], []
        for x, y in c:
            best, near = FIXTURE_RADIUS * FIXTURE_RADIUS, None
            for pl in places:                 # squared distances: no call per place
                dx, dy = x - pl[0], y - pl[1]
                d2 = dx * dx + dy * dy
                if d2 < best:
                    best, near = d2, pl
            if near is None:
                new.append([x, y, t, t])
                out.append(False)
            else:
                near[3] = t
                out.append(t - near[2] >= long)
        self.places = places + new
        return out
