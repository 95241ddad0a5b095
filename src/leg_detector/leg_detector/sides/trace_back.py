"""A new person's legs followed back through the scans before its track began.

A walker who starts from standing is acquired only once both legs move (a leg
that stood ``static_time`` is clutter until it moves, sides.clutter): its first
swing leaves the standing leg while that one still stands, so the first
scans of the walk -- and with them the first step -- would never be
published.  When the side classifier picks a new person, the detector follows
its legs back through the candidates of the scans it held no person in
(:func:`trace_back`) and holds those detections too (LegDetector._backfill:
released, labelled by their own geometry, once the person's sides are known).

Each leg is followed from scan to earlier scan to the candidate nearest to it
within ``TRACE_GATE`` + ``MAX_SHIN_SPEED`` x the time between the two scans; the
two legs never take one candidate (two legs pressed together are one cluster:
the nearer leg takes it), and a leg without a candidate in its gate ends its
trace there, so the trace never bridges a scan in which the leg was not seen.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

Point = tuple[float, float]

TRACE_GATE = 0.05
"""m: a candidate's reach from a leg's position in the next scan at zero elapsed time
(the centre's scatter between scans: a few mm, 2-3 cm for a sparsely seen leg)."""
MAX_SHIN_SPEED = 4.5
"""m/s: the fastest a shin moves (the swing's peak: 3-4 m/s at fast walking)."""


def trace_back(legs: Sequence[Point], t: float, earlier: Sequence[tuple[float, Sequence[Point]]],
               gate: float = TRACE_GATE, max_speed: float = MAX_SHIN_SPEED) -> list[list[int | None]]:
    """Per scan of ``earlier`` ((time, candidate centres), newest first, all before ``t``),
    the index of each leg's candidate (None: the leg's trace has ended), the legs at
    ``legs`` at time ``t``.  Stops at the first scan where no leg is followed."""
    pos: list[Point | None] = list(legs)
    seen = [t] * len(legs)
    out: list[list[int | None]] = []
    for ts, cands in earlier:
        pick: list[int | None] = [None] * len(legs)
        pairs = sorted((math.hypot(c[0] - p[0], c[1] - p[1]), k, i)
                       for k, p in enumerate(pos) if p is not None for i, c in enumerate(cands))
        taken: set[int] = set()
        for d, k, i in pairs:
            if pick[k] is None and i not in taken and d <= gate + max_speed * (seen[k] - ts):
                pick[k] = i
                taken.add(i)
        for k, chosen in enumerate(pick):
            if chosen is None:
                pos[k] = None
            else:
                pos[k], seen[k] = cands[chosen], ts
        if all(p is None for p in pos):
            break
        out.append(pick)
    return out
