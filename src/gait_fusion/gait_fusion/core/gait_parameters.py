"""Spatio-temporal gait parameters from foot contacts, with GAITRite's
definitions (../shared/reference/gait-background.md section 1.2), the contact
point (shin centre at the speed minimum) standing in for the heel centre.

Per contact i of one foot, with j the previous contact of the opposite foot
and p the previous contact of the same foot (previous by landing: FC where both
have one, ``_landed_before``):

* line of progression (LoP) of the step: the line through the opposite foot's
  contacts around i (j and the next opposite contact; j's predecessor and j at
  the end of a walk; the own stride p -> i when the opposite foot has one contact);
* step length: (c_i - c_j) projected on the LoP (negative if behind);
* stride length: |c_i - c_p| (along its own LoP);
* step time t_i - t_j, stride time t_i - t_p;
* step width: perpendicular distance of c_i from the LoP through the opposite contacts.

Undefined values are NaN; a length involving an interpolated contact (its
stance unseen, steps.Contact.interpolated) is NaN, its times are kept; in particular when the opposite foot has no contact
between p and i (a missed contact), the step is undefined rather than two steps long.
A pause of more than ``WALK_PAUSE`` between two contacts (of either foot) ends a
walk: nothing is measured across it (the first contacts after it have no step
or stride).  Over the walks: ambulation time (first to last contact of each
walk, summed), cadence (steps/min of walking), walking distance (first to last
contact of each walk, along the progression of each step), speed = distance /
ambulation time.
"""
from __future__ import annotations

import bisect
import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass

from gait_fusion.core.double_support import DoubleSupportHistory, reconcile_events
from gait_fusion.core.steps import Contact

NAN = float("nan")
WALK_PAUSE = 2.0
"""s between two contacts of either foot that end a walk: a step takes 0.4-1.0 s
at 0.4-1.6 m/s, and a missed contact makes at most a stride (~2 s at the slowest)"""


@dataclass(frozen=True)
class StepParameters:
    """The gait parameters of one contact (module docstring), with its stance's events."""

    side: str
    t: float
    x: float
    y: float
    step_length: float
    stride_length: float
    step_time: float
    stride_time: float
    step_width: float
    foot_contact_t: float = NAN
    """initial contact (FC) of this stance, absolute data time (s)"""
    foot_off_t: float = NAN
    """foot off (FO) of this stance, absolute data time (s)"""
    foot_x: float = NAN
    """footprint (heel at FC, where a walkway sees the foot), reference frame (m)"""
    foot_y: float = NAN
    bout: int = 0
    """walking bout (0, 1, ...): steps of one bout are measured against each other only"""
    turn: int = 0
    """1: a step of a turn (kept out of the walking statistics)"""
    unseen_time: float = NAN
    """longest stretch a leg went unobserved during the swing into this contact (s;
    steps.Contact.unseen): the trajectory bridged it"""
    peak_leg_speed: float = NAN
    """highest speed of either leg during that swing (m/s)"""
    peak_leg_acceleration: float = NAN
    """highest acceleration of either leg during that swing (m/s^2)"""
    foot_contact_inferred: int = 0
    """1: ``foot_contact_t`` was not seen in this leg's motion but inferred from the
    walk's other events (steps.Contact.fc_inferred: core.double_support, a hidden landing)"""
    foot_off_inferred: int = 0
    """1: ``foot_off_t`` likewise (steps.Contact.fo_inferred)"""

    def as_dict(self) -> dict[str, float | str | int]:
        """The fields by name."""
        return asdict(self)


FIELDS = tuple(StepParameters.__dataclass_fields__)
"""the step record's keys, in order (steps.csv columns, /gait/parameters values)"""
INT_FIELDS = ("bout", "turn", "foot_contact_inferred", "foot_off_inferred")
"""the integer ones"""


Point = tuple[float, float]


def _unit(vx: float, vy: float) -> Point | None:
    n = math.hypot(vx, vy)
    return (vx / n, vy / n) if n > 1e-9 else None


def _progression(c: Point, contra: list[Point], own_prev: Point | None,
                 j: int, lo: int = 0, hi: int | None = None) -> tuple[Point | None, Point | None]:
    """(direction, a point on the line) of the LoP of the opposite foot around index
    j, from its contacts lo..hi-1 (those of j's walk)."""
    hi = len(contra) if hi is None else hi
    if j + 1 < hi:
        a, b = contra[j], contra[j + 1]
    elif j - 1 >= lo:
        a, b = contra[j - 1], contra[j]
    else:
        a, b = None, None
    d = _unit(b[0] - a[0], b[1] - a[1]) if a is not None and b is not None else None
    if d is not None:
        return d, a
    if own_prev is not None:
        return _unit(c[0] - own_prev[0], c[1] - own_prev[1]), None
    return None, None


TURN_ANGLE = math.radians(30.0)
"""a landing swing whose heading differs from one of the two previous contacts' by more
is a turn step: a straight walk's swings scatter by a few degrees, a curved one by ~10 deg
per step, a 180 deg turn in four steps by ~45 deg"""


def footprints(ordered: Sequence[Contact]) -> list[Point]:
    """Footprint of each contact: its position (steps.Contact.x, y), the stance anchor
    (events.py: the dwell-weighted shin position between the swing peaks; a closing
    contact's rest).  The anchor follows the planted foot: on the walker family it
    lies a per-walker constant 0-30 mm from the heel with an SD of 1-3 mm along a walk
    (docs/gait_fusion.md), against 20-45 mm for the shin at FC (its FC time error
    times the landing speed), so steps and strides between anchors are the
    walkway's heel-to-heel ones."""
    return [(k.x, k.y) for k in ordered]


def _angle(a: tuple[float, float], b: tuple[float, float]) -> float:
    c = a[0] * b[0] + a[1] * b[1]
    return math.acos(max(-1.0, min(1.0, c))) if math.isfinite(c) else 0.0


STOOD = 1.5
"""s: a stance longer than this (FC to FO) is standing: the walk ended at its FC
(a slow walk's stance lasts ~1 s)"""


def _stood(k: Contact) -> bool:
    """The foot came to rest in this stance: a closing contact, or a stance longer than STOOD."""
    return math.isfinite(k.fc_t) and (math.isnan(k.fo_t) or k.fo_t - k.fc_t > STOOD)


def bouts_and_turns(ordered: Sequence[Contact], decided: Mapping[float, tuple[bool, int]] | None = None
                    ) -> tuple[list[int], list[int]]:
    """(walk index, turn flag) of each contact in time order; ``decided``: by contact time,
    (starts a walk, turn flag) of contacts decided before, with the contacts before them (a live
    window's, kept across calls: ``BoutNumbers.decided``).

    A walk ends at a pause of more than WALK_PAUSE between contacts, and at a
    standing stance (``_stood``): the next contact of that foot, or one of the
    other foot landing more than STOOD after it (not its own closing stance), starts
    the next walk.  Turn: a
    step in place (steps.Contact.in_place), or a landing heading more than TURN_ANGLE
    from that of one of the two previous progression contacts of the walk."""
    walk: list[int] = []
    turn: list[int] = []
    w = 0
    stood: dict[str, float] = {}   # per side: FC of its standing stance in the current walk
    known = decided if decided is not None else {}
    for i, k in enumerate(ordered):
        fc = k.fc_t if math.isfinite(k.fc_t) else k.t
        ended = k.side in stood or any(fc > t + STOOD for side, t in stood.items() if side != k.side)
        starts = known[k.t][0] if k.t in known else k.t - ordered[i - 1].t > WALK_PAUSE or ended
        if i and starts:
            w += 1
            stood = {}
        if _stood(k):
            stood.setdefault(k.side, fc)
        prev = [q for q, qw in zip(ordered[:i], walk) if qw == w and not q.in_place][-2:]
        walk.append(w)
        turn.append(known[k.t][1] if k.t in known else
                    int(k.in_place or any(_angle(k.heading, q.heading) > TURN_ANGLE for q in prev)))
    return walk, turn


class BoutNumbers:
    """Walking bouts numbered over a session (0, 1, ...), kept across the calls of a
    live window (step_parameters' ``numbers``): a walk with a progression (not turn)
    contact is a bout, numbered in time order; turn steps have bout -1."""

    def __init__(self) -> None:
        self.next = 0
        self.of_contact: dict[float, int] = {}
        """bout of the contacts numbered so far, by contact time"""
        self.decided: dict[float, tuple[bool, int]] = {}
        """(starts a walk, turn flag) of each released contact, by contact time, as decided
        with its predecessors (``bouts_and_turns``' ``decided``): a window's first kept
        contacts lack the earlier ones a walk's end is read from (a standing stance)"""
        self._last: dict[float, tuple[bool, int]] = {}
        """the same for every contact of the last call but its first"""

    def forget_before(self, t: float) -> None:
        """Drop the contacts before ``t`` (a live window's released context)."""
        self.of_contact = {k: v for k, v in self.of_contact.items() if k >= t}
        self.decided = {k: v for k, v in self.decided.items() if k >= t}

    def note(self, ordered: Sequence[Contact], walk: Sequence[int], turn: Sequence[int]) -> None:
        """The walk decisions of this call's contacts (all but the first, which starts its walk in
        any case), kept by ``settle``."""
        self._last = {ordered[i].t: (walk[i] != walk[i - 1], turn[i]) for i in range(1, len(ordered))}

    def settle(self, upto: float) -> None:
        """Keep the last call's walk decisions of the contacts up to ``upto`` (the released steps':
        no contact comes before them any more)."""
        for t, v in self._last.items():
            if t <= upto:
                self.decided.setdefault(t, v)

    def number(self, ordered: Sequence[Contact], walk: Sequence[int], turn: Sequence[int]) -> list[int]:
        """Bout of each contact (-1: a turn step)."""
        bout_of_walk: dict[int, int] = {}
        for k, w in zip(ordered, walk):
            if k.t in self.of_contact and self.of_contact[k.t] >= 0:
                bout_of_walk.setdefault(w, self.of_contact[k.t])
        out = []
        for k, w, tr in zip(ordered, walk, turn):
            if tr:
                out.append(-1)
                continue
            if w not in bout_of_walk:
                bout_of_walk[w] = self.next
                self.next += 1
            out.append(bout_of_walk[w])
            self.of_contact[k.t] = bout_of_walk[w]
        return out


def step_parameters(contacts: Sequence[Contact], numbers: BoutNumbers | None = None,
                    supports: DoubleSupportHistory | None = None) -> list[StepParameters]:
    """Parameters of every contact (both feet), in time order, footprint to footprint
    (``footprints``), within each walk (``bouts_and_turns``); ``numbers``: the
    session's bout numbering, ``supports``: its walks' double supports (a live
    window's, kept across calls; default: new ones)."""
    ordered = sorted(contacts, key=lambda k: k.t)
    numbers = numbers if numbers is not None else BoutNumbers()
    walk_list, turn_list = bouts_and_turns(ordered, numbers.decided)
    numbers.note(ordered, walk_list, turn_list)
    ordered = reconcile_events(ordered, walk_list, turn_list, supports)
    bout_list = numbers.number(ordered, walk_list, turn_list)
    feet = footprints(ordered)
    walk_of = dict(zip(map(id, ordered), walk_list))
    foot_of = dict(zip(map(id, ordered), feet))
    by_side: dict[str, list[Contact]] = {}
    for k in ordered:
        by_side.setdefault(k.side, []).append(k)
    walks = {side: [walk_of[id(m)] for m in cs] for side, cs in by_side.items()}
    xy = {side: [foot_of[id(m)] for m in cs] for side, cs in by_side.items()}
    seen = dict.fromkeys(by_side, 0)
    out = []
    for k, walk, is_turn, bout in zip(ordered, walk_list, turn_list, bout_list):
        i_own = seen[k.side]
        seen[k.side] += 1
        own = by_side[k.side]
        other = next((s for s in by_side if s != k.side), None)
        contra = by_side[other] if other else []
        c, prev = xy[k.side][i_own], own[i_own - 1] if i_own > 0 and walks[k.side][i_own - 1] == walk else None
        prev_xy = xy[k.side][i_own - 1] if prev is not None else None
        stride_length = math.hypot(c[0] - prev_xy[0], c[1] - prev_xy[1]) if (
            prev is not None and prev_xy is not None and not (k.interpolated or prev.interpolated)) else NAN
        stride_time = _event_interval(k, prev) if prev is not None else NAN
        step_length = step_time = step_width = NAN
        j = _last_landed_before(contra, k) if other else -1   # the opposite foot's contact before
        if other and j >= 0 and walks[other][j] == walk and (prev is None or _landed_before(prev, contra[j])):
            lo, hi = bisect.bisect_left(walks[other], walk), bisect.bisect_right(walks[other], walk)
            d, a = _progression(c, xy[other], prev_xy, j, lo, hi)
            if d is not None and not (k.interpolated or contra[j].interpolated):
                cj = xy[other][j]
                step_length = (c[0] - cj[0]) * d[0] + (c[1] - cj[1]) * d[1]
                if a is not None:
                    step_width = abs((c[0] - a[0]) * d[1] - (c[1] - a[1]) * d[0])
            step_time = _event_interval(k, contra[j])
        out.append(StepParameters(k.side, k.t, k.x, k.y, step_length, stride_length,
                                  step_time, stride_time, step_width, k.fc_t, k.fo_t, *foot_of[id(k)],
                                  bout, is_turn, k.unseen, k.peak_speed, k.peak_acceleration,
                                  int(k.fc_inferred), int(k.fo_inferred)))
    return out


LANDING_APART = 0.2
"""s: two feet's FCs closer than this are not an order of landings (one foot swings
between the other's landing and its own, 0.3-0.5 s; a closing contact's FC, put at
its swing's first deceleration before a slow creep to rest, can come that close)."""


def _landed_before(a: Contact, b: Contact) -> bool:
    """Contact ``a`` landed before ``b``: by FC where both have one, LANDING_APART apart;
    else by their landing swings' peaks (sharp maxima a step time apart) where both have
    one; else by contact time.  A closing contact's ``t`` is its settle time, which can
    come after the other foot's last contact (both feet come to rest at the end of a
    walk), and its FC can come within a few ms of the other foot's; the swings order
    them.  A contact time against an FC would not: ``t`` lies ~40 % into its stance."""
    if math.isfinite(a.fc_t) and math.isfinite(b.fc_t) and abs(a.fc_t - b.fc_t) >= LANDING_APART:
        return a.fc_t < b.fc_t
    if math.isfinite(a.swing_peak_t) and math.isfinite(b.swing_peak_t):
        return a.swing_peak_t < b.swing_peak_t
    if math.isfinite(a.fc_t) and math.isfinite(b.fc_t):
        return a.fc_t < b.fc_t
    return a.t < b.t


def _last_landed_before(contacts: Sequence[Contact], k: Contact) -> int:
    """Index of the last of one foot's ``contacts`` (in time order) that landed before ``k``
    (``_landed_before``), -1 if none: a binary search, one foot's contacts follow each other."""
    lo, hi = 0, len(contacts)
    while lo < hi:
        mid = (lo + hi) // 2
        if _landed_before(contacts[mid], k):
            lo = mid + 1
        else:
            hi = mid
    return lo - 1


def _event_interval(k: Contact, before: Contact) -> float:
    """FC to FC where both are known (the walkway's step and stride time), else record time to record time."""
    if math.isfinite(k.fc_t) and math.isfinite(before.fc_t):
        return k.fc_t - before.fc_t
    return k.t - before.t


@dataclass(frozen=True)
class WalkSummary:
    """Totals and means over the walks (module docstring)."""

    steps: int
    ambulation_time: float
    cadence: float
    """steps per minute"""
    walking_distance: float
    speed: float
    mean_step_length: float
    mean_stride_length: float
    mean_step_time: float
    mean_step_width: float

    def as_dict(self) -> dict[str, float | int]:
        """The fields by name."""
        return asdict(self)


MEANS = ("step_length", "stride_length", "step_time", "step_width")


class ProgressedDistance:
    """First to last contact, contacts added in time order: the sum of each
    step's advance along the local progression, the chord over two steps (one
    stride) around it (equals the straight first-to-last distance along a
    straight walk, and does not need the feet to alternate); ``along_path``:
    the polyline through the contacts instead (one foot's strides)."""

    def __init__(self, along_path: bool = False) -> None:
        self.along_path = along_path
        self.n = 0
        self._xy: deque[Point] = deque(maxlen=3)
        self._settled = 0.0
        """distance of the steps whose progression chord is final"""

    def add(self, x: float, y: float) -> None:
        """The next contact's position."""
        xy = (x, y)
        if self.along_path:
            self._settled += math.hypot(x - self._xy[-1][0], y - self._xy[-1][1]) if self._xy else 0.0
        elif len(self._xy) >= 2:  # the step before this one now has its chord over two steps
            self._settled += _advance(self._xy[-2], self._xy[-1], xy)
        self._xy.append(xy)
        self.n += 1

    @property
    def value(self) -> float:
        """The distance so far (NaN below two contacts)."""
        if self.n < 2:
            return NAN
        if self.along_path:
            return self._settled
        a = self._xy[0] if len(self._xy) == 3 else self._xy[-2]
        return self._settled + _advance(self._xy[-2], self._xy[-1], self._xy[-1], a)


def _advance(a: Point, b: Point, lead_to: Point, lead_from: Point | None = None) -> float:
    """The step a -> b projected on the progression chord lead_from -> lead_to
    (lead_from defaults to a); 0 for a degenerate chord."""
    start = a if lead_from is None else lead_from
    d = _unit(lead_to[0] - start[0], lead_to[1] - start[1])
    return (b[0] - a[0]) * d[0] + (b[1] - a[1]) * d[1] if d is not None else 0.0


class WalkTally:
    """The walk summary (``summarise``) of steps added in time order, in constant
    memory and time per step: a live session's "so far" summary does not grow
    with its length.  A pause of more than ``WALK_PAUSE`` (a stride for one
    side) ends a walk: time and distance are summed over the walks, the pauses
    left out; so does a change of ``bout``; turn steps are counted (``steps``) but
    left out of the times, distances and means.  One side (``side``): cadence = 2 x
    that side's strides/min, distance along its own contacts; both feet:
    ``ProgressedDistance``."""

    def __init__(self, side: str | None = None) -> None:
        self.side = side
        self.n = 0
        self.first_t = self.last_t = NAN
        self._sum = dict.fromkeys(MEANS, 0.0)
        self._count = dict.fromkeys(MEANS, 0)
        self._pause = WALK_PAUSE * (1 if side is None else 2)
        self._done = (0.0, 0, 0.0)
        """ambulation time, step intervals and distance of the walks before the current one"""
        self._walk_first, self._walk_last, self._walk_n = NAN, NAN, 0
        self._bout = 0
        self._distance = ProgressedDistance(along_path=side is not None)

    def add(self, step: StepParameters) -> None:
        """The next step (time order); turn steps are left out (counted in ``n`` only)."""
        if self.side is not None and step.side != self.side:
            return
        if self.n and step.t < self.last_t:
            raise ValueError(f"steps must come in time order: {step.t} after {self.last_t}")
        if self.n and (step.t - self.last_t > self._pause or step.bout != self._bout):
            self._done = self._totals()
            self._walk_n, self._distance = 0, ProgressedDistance(along_path=self.side is not None)
        self._bout = step.bout
        self.n += 1
        self.first_t = step.t if self.n == 1 else self.first_t
        self.last_t = step.t
        if step.turn:
            return
        self._walk_n += 1
        self.first_t = step.t if self.n == 1 else self.first_t
        self._walk_first = step.t if self._walk_n == 1 else self._walk_first
        self._walk_last = step.t
        for k in MEANS:
            v = getattr(step, k)
            if math.isfinite(v):
                self._sum[k] += v
                self._count[k] += 1
        self._distance.add(step.x, step.y)

    def _totals(self) -> tuple[float, int, float]:
        """(ambulation time, step intervals, distance) over every walk so far."""
        span, intervals, dist = self._done
        if self._walk_n >= 2:
            span, intervals = span + self._walk_last - self._walk_first, intervals + self._walk_n - 1
            dist += self._distance.value
        return span, intervals, dist

    def summary(self) -> WalkSummary:
        """The summary of the steps added so far."""
        if self.n == 0:
            return WalkSummary(0, NAN, NAN, NAN, NAN, NAN, NAN, NAN, NAN)
        span, intervals, dist = self._totals()
        per_step = 1 if self.side is None else 2
        walking = intervals > 0 and span > 0
        cadence = 60.0 * per_step * intervals / span if walking else NAN
        mean = {k: self._sum[k] / self._count[k] if self._count[k] else NAN for k in MEANS}
        return WalkSummary(self.n, span if intervals else NAN, cadence, dist if intervals else NAN,
                           dist / span if walking else NAN, mean["step_length"], mean["stride_length"],
                           mean["step_time"], mean["step_width"])


def walking_distance(contacts: Sequence) -> float:
    """``ProgressedDistance`` over contacts or steps (anything with t, x, y)."""
    d = ProgressedDistance()
    for c in sorted(contacts, key=lambda c: c.t):
        d.add(c.x, c.y)
    return d.value


def summarise(steps: Sequence[StepParameters], side: str | None = None) -> WalkSummary:
    """Summary over both feet, or over one side (``side``; cadence counted as
    steps/min of both feet = 2 x that side's strides/min)."""
    tally = WalkTally(side)
    for s in sorted(steps, key=lambda s: s.t):
        tally.add(s)
    return tally.summary()
