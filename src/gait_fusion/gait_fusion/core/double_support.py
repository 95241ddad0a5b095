"""Foot contact and foot off reconciled across the two legs through the double support.

Walking has a double support after every contact: when foot A lands (FC_A) the
other foot B is still down, and B leaves the floor (FO_B) a double support DS
later; so along a walk the events alternate FC_A < FO_B < FC_B < FO_A < ...
Each leg's events come from its own trajectory (core.events), where a weak
transition can be missed by the rule:

* **Foot off before the other foot's contact.**  Where A's FO precedes (or
  nearly meets) the FC of B that follows it, the rule took a motion of the
  stance (the heel rise of a short closing step, a fast walker's pre-swing) for
  the push-off.  A's FO is then (``fo_inferred``) its mirrored FO (the next
  swing's start mirrored about its speed peak, events.mirrored_fo), where that
  comes at least MIN_DOUBLE_SUPPORT after B's FC; else B's FC plus the walk's
  double support, the median of the last ``HISTORY`` consistent ones before it;
  else (no consistent one yet: the first steps of a fast walk) B's FC plus
  MIN_DOUBLE_SUPPORT, the earliest foot off the alternation allows.  The
  mirrored FO comes first: at fast speed the level rule's FO is early for most
  stances and the consistent double supports are those where it came late by
  chance, so their median overstates the double support (docs/gait_fusion.md).
  Before a closing step the next swing is a short, slow one and the mirror
  comes before B's FC: the median stands in.
* **The first step from standing.**  The leading foot's first swing is hidden in
  its push-off: its shin moves forward while the heel rises and the foot is still
  down, and barely moves in the short swing that follows, so its deceleration
  marks the end of the push-off, not the landing.  The trailing foot's first
  swing is a full one, and its start (``Contact.lift_t``) is sharp: it leaves the
  floor one double support after the leading foot lands.  The first contact of a
  walk whose swing started from standing (``Contact.from_rest``) has its FC at that
  start less the double support that closes the same stance (its own FO less the
  trailing foot's FC; where that FC comes after the FO, a fast start whose trailing
  landing the rule puts late, ``MIN_DOUBLE_SUPPORT``) (``fc_inferred``), where the
  double support the rule's FC opens is not within ``START_DS_RATIO`` of that one:
  the trailing foot would otherwise have stayed down for over twice as long after
  the first contact as before the next one, or left the floor (nearly) as the
  leading one landed (a slow start, whose leading shin creeps from the push-off
  into the stance, with no deceleration to mark the landing; at a slow start the
  leading foot's first swing does not reach ``min_swing_speed``: core.initiation
  finds it).  A walk that starts again after a stop starts so too.
  The walk's first landing (the leading foot's: no contact of the other foot
  before it in the walk) is placed by the other foot's swing instead where its own
  foot off was seen (``_stance_mirrored``): that swing starts a double support after
  the landing and ends a double support before the foot off, and is near symmetric
  about its speed peak P_b, so the stance is symmetric about P_b:

      FC_a = 2 P_b - FO_a                                                  (s)

  where FO_a comes after P_b (the other foot swings in this stance) and FC_a before
  the other foot's FC: a sharp maximum (refined by a parabola, ``Contact.swing_top_t``)
  and a sharp foot off, where the double support's rule reads the trailing foot's lift-off (40-60 ms
  late on the walker family's fast starts: its shin already moves in the push-off)
  and, where the rule's FC is kept, the end of the leading foot's push-off.  An
  asymmetric walk's two double supports differ (its first FC 56-85 ms late on the
  family's hemiparetic walker).

* **The trailing foot's first landing.**  Its swing from standing peaks slower than a
  steady swing (2.9 against 3.8 m/s on the walker family at 1.7 m/s), so its
  deceleration is no stronger than the loading response's after FC and the level
  rule's FC falls at the end of both, after the leading foot's FO.  Where it comes
  after (or within MIN_DOUBLE_SUPPORT of) that FO, against the alternation, the FC is
  the swing's peak plus the peak-to-FC time of the leading foot's next stance, where
  that is earlier (``fc_inferred``): the swings decelerate into the floor alike (on
  the family's truth, from the fused swing peaks, the trailing foot's first
  peak-to-FC time is 5-12 ms shorter than the next stance's at fast speed).  The first
  contact's double support above is measured with the rule's FC: the next stance is
  not yet known when a live window releases the first step.

* **A landing hidden in a gap.**  Where the leg was not observed for longer than
  ``HIDDEN_EVENT_GAP`` around its FC (the landing leg behind the stance leg from one
  sensor while the others are far: the spline's FC across the gap comes 0.1-0.2 s
  late), the FC is placed between the other foot's landings before and after it at
  the walk's share of that step pair: the median ``(FC_j - FC_i) / (FC_k - FC_i)`` of
  the foot's last HISTORY landings seen with both neighbours seen, among the
  SHARE_REACH contacts before it (``fc_inferred``; the live fusion keeps STEP_CONTEXT
  contacts before an unreleased step, so it has the same ones).  Without such a share
  the rule's FC stays.  A double support with a hidden end is not measured.

* **The last walking landing hidden in a gap.**  A closing contact whose landing fell in
  a gap (steps.mirrored_landing: FC = 2 P - the swing's start, the FO rule's on the
  stance it left, which comes early where the push-off merges with the stance's own
  acceleration) lands its foot's previous peak-to-FC time after its swing peak, where
  that previous landing k was seen and the other foot's contact before it has a foot off
  (it is the walk's last walking stance, not the hovering closing step below):

      FC_j = P_j + (FC_k - P_k)                                            (s)

  (``_hidden_closing_landing``, ``fc_inferred``): a leg's consecutive swings are alike,
  as for the mirrored FO.  On the walker family's exact shins at fast speed, the leg
  unseen for 0.5 s around it: -41...+14 ms against +122...+221 ms by the mirror.

* **A foot off hidden in a gap.**  Where the leg was not observed for longer than
  ``HIDDEN_EVENT_GAP`` around its FO, the spline's acceleration across the gap is no
  push-off (the line layout's far leg: 0.1-0.3 s early); FO is then the mirrored FO,
  else the other foot's FC plus the walk's double support (as a foot off before the
  other foot's contact, ``fo_inferred``), except for the walk's first landing (its
  landing swing is the half step from standing: no mirror).

* **The closing step.**  The walk ends with two landings without a foot off: the last
  walking stance (foot A) and the other foot's closing step B beside it.  B's swing is a
  short hover whose shin speed peaks as the foot leaves the floor and eases into the
  landing (its landing has no sharp deceleration, and the level rule's FC is
  -0.14...+0.12 s off on the walker family); the gait's rhythm goes on through it: on the
  family's truth B lands one step time after A, within 14-26 ms RMSE of the walk's median
  step time.  B's FC is its foot's previous landing FC_k (a walking stance, with a foot
  off) plus twice the median of the walk's last STEP_HISTORY step times up to it, the FC
  differences of consecutive landings of alternate feet, none a turn step, an inferred FC
  too (a walk's start placed by the rules above: a short walk has no other) (``_closing_step``):

      FC_B = FC_k + 2 median(FC_m - FC_{m-1})                              (s)

  (``fc_inferred``), where that comes after A's FC and more than HOVER_RATIO times the
  walk's peak-to-FC time (FC less the landing swing's speed peak, median over the same
  landings) after B's swing peak: the hover (the family's closing steps land 2-2.2 times
  that after their peak; a shuffler's closing step is a full swing into the floor, 1.1-1.2
  times, whose deceleration marks its landing).  The step times end two landings before
  B, where the level rule's FCs are still a walking stance's (A's closing FC is late at
  fast speed).

Neither applies where the foot lands again before that next contact of the other
foot (a landing of the other foot between them was missed: its FC is no end of this
stance's double support).  Both use only the contact, its predecessors in the walk,
its own next contact and the next contact of the other foot, which a live window
has before it releases the step (live.sliding_window: it waits for the own next
contact where the other foot's landing is hidden, ``hidden_landing``), and the
walk's double supports, which it keeps across windows (``DoubleSupportHistory``), so
live and batch agree.
"""
from __future__ import annotations

import math
import statistics
from collections.abc import Sequence
from dataclasses import replace

from gait_fusion.core.steps import Contact

MIN_DOUBLE_SUPPORT = 0.02
"""s: a foot off less than this after the other foot's contact is not one (walking's
double support lasts 0.07-0.3 s: 10-12 % of the gait cycle at 1.2-1.7 m/s)"""
START_DS_RATIO = (0.5, 2.0)
"""the first contact's FC by the rule is kept where the double support it opens lies within
these multiples of the one that closes its stance; outside, the trailing foot would have
left the floor (nearly) with the landing, or stayed down twice as long as at the stance's
end: the rule's FC is no landing"""
HISTORY = 3
"""consistent double supports of the walk (the latest) whose median stands in for a missing one"""
HIDDEN_EVENT_GAP = 0.15
"""s: an event inside a longer gap of its leg's observations was not seen (one sensor at 10 Hz
leaves 0.1 s gaps; a hidden landing leaves 0.3-0.6 s).  The gaps are bimodal: 0.12 and
0.25 give the same events on the walker family (bench_gait_events, paper noise)."""
STEP_HISTORY = 4
"""step times of the walk (the latest) whose median, twice, is its stride before a closing step:
an even count holds as many steps of each foot, so the median is the mean of one of each where
the two feet's step times differ (an asymmetric walk); it reads STEP_HISTORY + 2 contacts before the
closing step (at most live.sliding_window.STEP_CONTEXT - 1, test_gait_fusion_double_support)"""
HOVER_RATIO = 1.5
"""a closing swing hovers where its landing by the walk's rhythm comes more than this many times the
walk's peak-to-FC time after its speed peak (the walker family: 2-2.2 times; a shuffler's closing
step, a full swing into the floor, 1.1-1.2 times)"""
SHARE_REACH = 5
"""contacts before a hidden landing searched for its foot's seen landings (at most
live.sliding_window.STEP_CONTEXT - 1, test_gait_fusion_double_support)"""


def _next_of_foot(ordered: Sequence[Contact], walk: Sequence[int], i: int, own: bool, step: int = 1) -> int | None:
    """Index of the first contact after ``i`` (``step`` -1: before it) in the same walk of
    ``i``'s foot (``own``) or of the other foot."""
    for j in range(i + step, len(ordered) if step > 0 else -1, step):
        if walk[j] != walk[i]:
            return None
        if (ordered[j].side == ordered[i].side) == own:
            return j
    return None


def _landed_again_first(ordered: Sequence[Contact], walk: Sequence[int], i: int, j: int) -> bool:
    """The foot of contact ``i`` lands again (its next contact in the walk, by FC) no later
    than the other foot's contact ``j``: ``j`` is not the landing that follows ``i``'s foot
    off (the other foot's landing between them was missed)."""
    k = _next_of_foot(ordered, walk, i, own=True)
    return k is not None and math.isfinite(ordered[k].fc_t) and ordered[k].fc_t <= ordered[j].fc_t


def _observed_fc(c: Contact) -> bool:
    """A landing placed from the leg's own motion, or a walk's first from standing (its FC is
    inferred in any case, the push-off hides it), outside a gap of the leg's observations."""
    return math.isfinite(c.fc_t) and (not c.fc_inferred or c.from_rest) and not c.fc_gap > HIDDEN_EVENT_GAP


def _landing_share(ordered: Sequence[Contact], walk: Sequence[int], turn: Sequence[int], j: int) -> float | None:
    """Where contact ``j`` landed between the other foot's landings before and after it,
    ``(FC_j - FC_i) / (FC_k - FC_i)``, where all three were seen; else None."""
    i = _next_of_foot(ordered, walk, j, own=False, step=-1)
    if i is None or turn[i]:
        return None
    k = _next_of_foot(ordered, walk, i, own=True)
    if k is None or k <= j or turn[k] or not all(_observed_fc(ordered[m]) for m in (i, j, k)):
        return None
    a, c, b = ordered[i].fc_t, ordered[j].fc_t, ordered[k].fc_t
    return (c - a) / (b - a) if a < c < b else None


def hidden_landing(c: Contact) -> bool:
    """The landing of ``c`` fell in a gap of its leg's observations (HIDDEN_EVENT_GAP) and is not
    placed yet: ``_between_landings`` places it once the other foot's next landing is known."""
    return bool(c.fc_gap > HIDDEN_EVENT_GAP) and not c.fc_inferred


def _between_landings(ordered: Sequence[Contact], walk: Sequence[int], turn: Sequence[int], i: int, j: int) -> Contact:
    """Contact ``j``, landing between the landings ``i`` and ``k`` (``i``'s foot's next
    contact) of the other foot, with its FC at the median share of that step pair of its
    foot's last HISTORY seen landings among the SHARE_REACH contacts before it where its own
    landing fell in a gap of its observations (HIDDEN_EVENT_GAP); else as it is."""
    c, a = ordered[j], ordered[i]
    k = _next_of_foot(ordered, walk, i, own=True)
    if (not hidden_landing(c) or k is None or turn[k]
            or not (_observed_fc(a) and _observed_fc(ordered[k])) or ordered[k].fc_t <= a.fc_t):
        return c
    shares = [s for m in range(max(j - SHARE_REACH, 0), j)
              if walk[m] == walk[j] and ordered[m].side == c.side and not turn[m]
              and (s := _landing_share(ordered, walk, turn, m)) is not None]
    if not shares:
        return c
    return replace(c, fc_t=a.fc_t + statistics.median(shares[-HISTORY:]) * (ordered[k].fc_t - a.fc_t),
                   fc_inferred=True)


def _hidden_closing_landing(ordered: Sequence[Contact], walk: Sequence[int], turn: Sequence[int], j: int) -> Contact:
    """Contact ``j`` with its FC at its swing peak plus its foot's previous landing's time
    from peak to FC, FC_j = P_j + (FC_k - P_k) (``fc_inferred``), where j is a closing
    contact whose landing was hidden (in a gap over HIDDEN_EVENT_GAP: steps.mirrored_landing
    mirrored its swing's start about P_j) and k, its foot's previous contact in the walk, a
    landing seen from the leg's own motion: a leg's consecutive swings are alike (as
    events.mirrored_fo), where the swing's start is the FO rule's, early where the push-off
    merges with the stance's own acceleration (fast walking).  Not for the walk's closing
    step (the other foot's contact before it, the last walking stance, has no foot off):
    that swing hovers into its landing (``_closing_step``); else as it is."""
    c = ordered[j]
    if math.isfinite(c.fo_t) or not c.fc_inferred or turn[j] or not c.fc_gap > HIDDEN_EVENT_GAP:
        return c
    k = _next_of_foot(ordered, walk, j, own=True, step=-1)
    i = _next_of_foot(ordered, walk, j, own=False, step=-1)
    if (k is None or i is None or turn[k] or ordered[k].fc_inferred or not _observed_fc(ordered[k])
            or not math.isfinite(ordered[i].fo_t)):
        return c
    fc = c.swing_peak_t + (ordered[k].fc_t - ordered[k].swing_peak_t)
    return replace(c, fc_t=fc) if math.isfinite(fc) else c


def _first_trailing_landing(ordered: Sequence[Contact], walk: Sequence[int], turn: Sequence[int], i: int,
                            j: int) -> Contact:
    """Contact ``j``, the trailing foot's first landing after the walk's first contact ``i``,
    with its FC at its swing peak plus the peak-to-FC time of the leading foot's next
    stance ``k`` where the rule's FC comes after (or within MIN_DOUBLE_SUPPORT of) ``i``'s
    FO, against the alternation FC_j < FO_i: a swing from standing peaks slower, its
    deceleration is no stronger than the loading response's after FC, and the level
    crossing falls at the end of both (``fc_inferred``); else as it is."""
    a, b = ordered[i], ordered[j]
    k = _next_of_foot(ordered, walk, i, own=True)
    if (not a.fo_t - b.fc_t < MIN_DOUBLE_SUPPORT or k is None or k <= j or turn[k]
            or not (_observed_fc(b) and _observed_fc(ordered[k]))):
        return b
    c = ordered[k]
    fc = b.swing_peak_t + (c.fc_t - c.swing_peak_t)
    return replace(b, fc_t=fc, fc_inferred=True) if fc < b.fc_t else b


def _stance_mirrored(a: Contact, b: Contact) -> float:
    """FC of ``a`` as its foot off mirrored about the speed peak of the other foot's swing into
    ``b`` (module docstring, (s)): 2 P_b - FO_a; NaN where a's foot off was not seen (inferred,
    or in a gap over HIDDEN_EVENT_GAP)."""
    if a.fo_inferred or not a.fo_gap <= HIDDEN_EVENT_GAP:
        return math.nan
    return 2.0 * b.swing_top_t - a.fo_t


def _first_landing(a: Contact, b: Contact, ds: float, leads: bool) -> Contact:
    """``a`` (a contact from standing; ``b`` the other foot's next contact, ``ds`` the double
    support that closes a's stance by the rules; ``leads``: a is the walk's first landing) with
    its FC mirrored about b's swing (``_stance_mirrored``) where a leads, its foot off was seen
    after b's swing peak and the mirror lands before b; else at b's lift-off less the double support where the rule's FC
    cannot be a landing (START_DS_RATIO, module docstring)."""
    fc = _stance_mirrored(a, b) if leads else math.nan
    if math.isfinite(fc) and fc < b.fc_t and a.fo_t > b.swing_top_t:   # b swings in a's stance
        return replace(a, fc_t=fc, fc_inferred=True)
    ds = max(ds, MIN_DOUBLE_SUPPORT)   # a trailing FC after this FO (a fast start) leaves it unmeasured
    fc = b.lift_t - ds
    initial = b.lift_t - a.fc_t    # the double support that opens the stance, by the rule
    if fc < b.fc_t and not START_DS_RATIO[0] * ds <= initial <= START_DS_RATIO[1] * ds:
        return replace(a, fc_t=fc, fc_inferred=True)
    return a


def _foot_off(a: Contact, b: Contact, past: Sequence[float]) -> float:
    """A's FO where its own comes before (or with) B's FC (module docstring): the mirrored
    FO where it is at least MIN_DOUBLE_SUPPORT after B's FC; else B's FC plus the median of
    the walk's last HISTORY consistent double supports ``past``; else plus MIN_DOUBLE_SUPPORT."""
    if a.fo_mirrored_t - b.fc_t >= MIN_DOUBLE_SUPPORT:
        return a.fo_mirrored_t
    return b.fc_t + (statistics.median(past[-HISTORY:]) if past else MIN_DOUBLE_SUPPORT)


class DoubleSupportHistory:
    """The walks' consistent double supports, kept across the calls of a live window
    (``reconcile_events``' ``history``): the live fusion keeps only STEP_CONTEXT contacts
    before an unreleased step, and a walk's median double support (HISTORY of them) may
    lie further back where its recent foot offs were inferred (the line layout's far
    legs).  A walk is known by the contact time of its first contact; a walk that
    begins a call continues the one its first contact belonged to before."""

    def __init__(self) -> None:
        self.walk_of: dict[float, float] = {}
        """walk key (its first contact's time) of each contact seen, by contact time"""
        self.supports: dict[float, tuple[float, float]] = {}
        """contact time -> (walk key, its consistent double support), the latest computed"""
        self.released_fc: dict[float, tuple[float, bool]] = {}
        """(FC, fc_inferred) of the contacts whose steps were released, by contact time: the closing step's
        rhythm reads its predecessors' landings as they were released (a window's first kept
        contacts lack the context that placed them)"""
        self._last_fc: dict[float, tuple[float, bool]] = {}
        """the same for every contact of the last call"""

    def note_landings(self, contacts: Sequence[Contact]) -> None:
        """This call's landings (``reconcile_events``' result), kept by ``settle``."""
        self._last_fc = {c.t: (c.fc_t, c.fc_inferred) for c in contacts}

    def settle(self, upto: float) -> None:
        """Keep the last call's FCs of the contacts up to ``upto`` (the released steps')."""
        for t, fc in self._last_fc.items():
            if t <= upto:
                self.released_fc.setdefault(t, fc)

    def keys(self, ordered: Sequence[Contact], walk: Sequence[int]) -> list[float]:
        """The walk key of each contact of ``ordered`` (``walk``: its walk index in this call)."""
        first: dict[int, float] = {}
        for k, w in zip(ordered, walk):
            first.setdefault(w, self.walk_of.get(k.t, k.t))
        keys = [first[w] for w in walk]
        self.walk_of.update((k.t, key) for k, key in zip(ordered, keys))
        return keys

    def before(self, key: float, t: float) -> list[float]:
        """The walk ``key``'s double supports of the contacts before ``t``, in time order."""
        return [ds for tc, (k, ds) in sorted(self.supports.items()) if k == key and tc < t]

    def forget_before(self, t: float) -> None:
        """Drop what the contacts before ``t`` no longer need: their walk keys, and all but
        each walk's last HISTORY double supports before ``t``."""
        self.walk_of = {tc: k for tc, k in self.walk_of.items() if tc >= t}
        kept: dict[float, list[float]] = {}
        for tc, (k, _) in sorted(self.supports.items()):
            if tc < t:
                kept.setdefault(k, []).append(tc)
        old = {tc for times in kept.values() for tc in times[:-HISTORY]}
        self.supports = {tc: v for tc, v in self.supports.items() if tc not in old}
        self.released_fc = {tc: fc for tc, fc in self.released_fc.items() if tc >= t}


def reconcile_events(ordered: Sequence[Contact], walk: Sequence[int], turn: Sequence[int],
                     history: DoubleSupportHistory | None = None) -> list[Contact]:
    """``ordered`` (contacts in time order, their walk and turn flags from
    gait_parameters.bouts_and_turns) with the events the double support corrects
    (module docstring); ``history``: the double supports of the contacts before
    ``ordered`` (a live window's, kept across calls; default: none before)."""
    out = [_hidden_closing_landing(ordered, walk, turn, j) for j in range(len(ordered))]
    memory = history if history is not None else DoubleSupportHistory()
    keys = memory.keys(out, walk)
    for c in out:   # computed again below, from what this call holds
        memory.supports.pop(c.t, None)
    history_of: dict[float, list[float]] = {}
    for i, a in enumerate(out):
        j = _next_of_foot(out, walk, i, own=False)
        if turn[i] or j is None or turn[j] or not math.isfinite(out[j].fc_t) or _landed_again_first(out, walk, i, j):
            continue
        out[j] = _between_landings(out, walk, turn, i, j)
        b = out[j]
        if keys[i] not in history_of:
            history_of[keys[i]] = memory.before(keys[i], a.t)
        past = history_of[keys[i]]
        if math.isfinite(a.fo_t):
            first = a.from_rest and math.isfinite(b.lift_t)   # a start from standing, also after a stop
            leads = first and _next_of_foot(out, walk, i, own=False, step=-1) is None   # the walk's first foot
            hidden_fo, hidden_fc = a.fo_gap > HIDDEN_EVENT_GAP, b.fc_gap > HIDDEN_EVENT_GAP
            if hidden_fo and not leads and not a.fo_inferred:   # a lift-off not seen: the spline's is no event
                out[i] = a = replace(a, fo_t=_foot_off(a, b, past), fo_inferred=True)
            ds = a.fo_t - b.fc_t
            if ds >= MIN_DOUBLE_SUPPORT:
                if not (hidden_fo or hidden_fc):
                    past.append(ds)
                    memory.supports[a.t] = (keys[i], ds)
            elif not first:
                out[i] = replace(a, fo_t=_foot_off(a, b, past), fo_inferred=True)
            if first:
                out[i] = a = _first_landing(a, b, ds, leads)
                out[j] = _first_trailing_landing(out, walk, turn, i, j)
    landed = [replace(c, fc_t=memory.released_fc[c.t][0], fc_inferred=memory.released_fc[c.t][1])
              if c.t in memory.released_fc else c for c in out]
    done = [landed[j] if out[j].t in memory.released_fc else _closing_step(landed, walk, turn, j)
            for j in range(len(out))]
    memory.note_landings(done)
    return done


def _step_times(ordered: Sequence[Contact], walk: Sequence[int], turn: Sequence[int], k: int) -> list[float]:
    """The walk's last STEP_HISTORY step times up to contact ``k``: FC differences of consecutive
    landings of alternate feet with an FC (seen or inferred), neither a turn step, latest first."""
    times: list[float] = []
    m = k
    while len(times) < STEP_HISTORY:
        p = _next_of_foot(ordered, walk, m, own=False, step=-1)
        if (p is None or p != m - 1 or turn[p] or turn[m]
                or not (math.isfinite(ordered[p].fc_t) and math.isfinite(ordered[m].fc_t))):
            break
        times.append(ordered[m].fc_t - ordered[p].fc_t)
        m = p
    return times


def _closing_step(ordered: Sequence[Contact], walk: Sequence[int], turn: Sequence[int], j: int) -> Contact:
    """Contact ``j`` with its FC one stride of the walk's rhythm after its foot's previous
    landing ``k`` (module docstring, the closing step) where it is a closing step that hovers:
    no foot off, its landing seen, right after the other foot's last landing ``i`` (no foot off
    either), ``k`` right before ``i`` a walking stance (with a foot off) seen, and the landing
    by the rhythm over HOVER_RATIO times the walk's peak-to-FC time after its swing peak; else
    as it is."""
    b = ordered[j]
    if math.isfinite(b.fo_t) or turn[j] or b.fc_inferred or not _observed_fc(b) or j < 2:
        return b
    i, k = j - 1, j - 2
    a, c = ordered[i], ordered[k]
    if (walk[i] != walk[j] or walk[k] != walk[j] or turn[i] or turn[k] or a.side == b.side
            or c.side != b.side or math.isfinite(a.fo_t) or not math.isfinite(c.fo_t) or not _observed_fc(c)):
        return b
    steps = _step_times(ordered, walk, turn, k)
    tails = [t for m in range(k - len(steps), k + 1) if math.isfinite(t := ordered[m].fc_t - ordered[m].swing_peak_t)]
    if not steps or not tails:
        return b
    fc = c.fc_t + 2.0 * statistics.median(steps)
    if not fc - b.swing_peak_t > HOVER_RATIO * statistics.median(tails):
        return b   # a full swing into the floor (a shuffler's closing step): its deceleration marks it
    return replace(b, fc_t=fc, fc_inferred=True) if fc > a.fc_t else b
