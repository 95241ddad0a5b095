"""Left/right labels for the leg centres of one walking person (paper §III-B, after [24]).

The person's line of progression is the motion of the midpoint between the two
legs over the last ``progression_window`` seconds (least-squares velocity of
the midpoints).  A leg is left when it lies to the left of that line, i.e.
``cross(d, leg - centre) > 0`` with ``d`` the walking direction.

To cope with occlusion, standing still, turning and clutter, the labels are
not decided scan by scan but carried by two identity tracks A and B:

* association keeps each detection on its identity from scan to scan
  (continuity: a mixture of a stance component whose spread grows slowly --
  a standing pair keeps its identities at zero velocity -- and a swing
  component whose spread grows with the time since the track was seen,
  combined with the geometric evidence below), so a detection far from both
  legs (a chair leg, a second person) is ignored; a fixture (a place seen for
  ``fixture_time``: the robot's mount, furniture) is taken only from within
  ``clutter.FIXTURE_JUMP`` of a leg's last place, and a pair never confirmed that
  has stood still for ``progression_window`` yields to a moving pair elsewhere;
* the association's probability p carries into the belief, P(A left) <-
  p P + (1 - p)(1 - P): an association that is a guess (a detection gap
  during a turn in place, the first steps after it seen one leg at a time)
  leaves the sides in doubt instead of swapping them with full confidence;
* each scan's geometry adds its log-likelihood ratio that A is the left leg to
  one belief (clamped, so a few scans of bad evidence -- mid-turn, a lagging
  direction -- cannot flip a well-established label); while the person stands
  or turns in place the line of progression is stale and adds nothing (the
  belief is frozen, the identities carry on by continuity); a turn is also told
  by the legs themselves, when both move fast in opposite directions (the pair
  rotates about its middle: a body turning mid-stride, whose midpoint still
  drifts along the old line), which freezes the belief for that scan and clears
  the gait check's lateral order; when the walk
  resumes after ``restart_after`` s of standing the belief is clamped to
  ``restart_belief``, so the new walking direction's geometry re-establishes
  the sides and puts a swap through the turn right within a scan;
* the published confidence is the probability that the label is right; below
  ``min_confidence`` (no direction yet, ambiguous geometry) the side is
  'unknown' (published on its best-guess topic with that confidence); below
  ``publish_confidence`` there is no best guess and the leg is not published.

Geometry: two legs a, b seen together give the lateral difference
``cross(d, a - b)`` whose noise grows with their fore-aft separation times the
direction's uncertainty; one leg alone gives its lateral offset from the
centre line through the recent midpoints.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from leg_detector.sides.clutter import FIXTURE_JUMP, Fixtures, StaticClutter, on_static_pair
from leg_detector.sides.gait import GaitCheck
from leg_detector.sides.progression import Point, ProgressionLine, at_least

TURN_SPEED = 0.3
"""m/s: both legs moving faster than this in opposite directions mark a turn
(``SideClassifier._turning``); while walking, the standing leg's centre moves by its
fit noise."""


@dataclass(frozen=True)
class SideParams:
    """Parameters of the left/right classifier (lengths m, times s)."""

    progression_window: float = 1.0
    """Seconds of midpoints used for the line of progression."""
    min_progression: float = 0.15
    """Midpoint travel over the window below which the person stands still (m)."""
    max_leg_separation: float = 0.9
    """Largest distance between a person's two legs (m)."""
    gate: float = 0.25
    """Association gate at zero elapsed time (m); grows by max_leg_speed per second."""
    max_leg_speed: float = 6.0
    leg_speed: float = 1.5
    """Typical leg speed (m/s): growth of the swing spread of the continuity term."""
    stance_sigma: float = 0.02
    """Spread of a leg in stance or standing about its predicted place at zero elapsed time (m)."""
    stance_accel: float = 4.0
    """Acceleration of a shin in stance (m/s^2): growth of the stance spread."""
    stance_share: float = 0.5
    """Prior weight of the stance component of the continuity mixture."""
    lateral_separation: float = 0.10
    """Typical lateral distance between the legs' centres at shin height (m)."""
    lateral_sigma: float = 0.03
    """Std of a leg's lateral offset about its mean (gait sway, fit noise) (m)."""
    restart_after: float = 0.5
    """A walk that resumes after the line stood still this long (a stop, a turn in place)
    re-establishes the sides: the belief is clamped to ``restart_belief`` (s)."""
    restart_belief: float = 2.0
    """|log-odds| the belief keeps when a walk resumes (one scan's geometry can reverse it)."""
    publish_confidence: float = 0.6
    """A person's leg whose side is less likely than this to be right has no best guess
    and is not published (a coin flip on a side topic is worse than a gap)."""
    track_timeout: float = 1.0
    """A leg unseen this long is dropped; both dropped = person lost (s).  Time without
    scans (``scan_gap``) does not count."""
    scan_gap: float = 0.5
    """A pause longer than this between two scans is a gap in the data (a stalled,
    unplugged or reconnecting sensor), not time in which the legs went unseen: it does not
    count towards ``track_timeout``, so the person and the sides survive it (s)."""
    max_scan_gap: float = 3.0
    """A gap longer than this counts in full: the person may have left or changed (s)."""
    belief_limit: float = 6.0
    """Clamp of the accumulated left/right log-likelihood ratio."""
    scan_llr_limit: float = 4.0
    """Clamp of one scan's geometric log-likelihood ratio (model mismatch)."""
    min_confidence: float = 0.9
    static_time: float = 0.3
    """A candidate that has not moved for this long is background (a chair leg):
    it cannot start a person, and a never-moving pair on it yields at once to a
    moving pair; a place a candidate has held this long is taken by a tracked leg
    only within ``gate`` of its last place (a still scene) (s)."""
    fixture_time: float = 5.0
    """A candidate that has stood at one place (within ``clutter.FIXTURE_RADIUS``) this long
    is a fixture (the robot's own mount, furniture): a tracked leg takes it only from
    within ``clutter.FIXTURE_JUMP`` of its last place, so a pair cannot drift onto it
    from a leg that was elsewhere (s).  0 = off."""
    recent_window: float = 0.5
    """The midpoint must still be moving over this last part of the window, along
    the window's direction, for the geometry to count (a stop or a turn in place
    adds no evidence) (s)."""
    backfill_window: float = 2.0
    """Observations of the tracked pair from before it was confirmed (the standing
    legs and the first swing: the gait-initiation contact) younger than this are
    labelled retroactively and published once its sides are confident
    (LegDetector's backfill); it bounds their extra latency (s).  0 = off.  While the
    scene moves, ``gait_confirm`` longer.  As long as ``gait_window``: the pair the gait
    check confirms is published from the start of the window it judged (a walk from
    standing passes it once both legs have swung past each other, 1.5-2.2 s after the
    first push-off on the walker family; at 1.5 s the first step of a walk after a turn
    far from the sensors was gone)."""
    gait_check: bool = True
    """A pair is confirmed (published) only once it walks like a person (sides.gait):
    its legs alternate, each travels, their lateral order holds."""
    gait_window: float = 2.0
    """Seconds of the identities' positions the gait check judges."""
    gait_confirm: float = 0.8
    """While the scene moves (a sensor on a moving robot: ``scene_moving``), the gait check
    must pass without a fail for this long before the pair is confirmed: a person's gait
    passes it for seconds on end (1.3-5 s on the shared leg_tracker walks, whole passes in
    the simulator), identities drifting between pieces of furniture that move in the sensor
    frame for a few scans at a time (at most 0.53 s in the empty rooms of
    negative_2_three_lasers) (s).  A still sensor's furniture stands still and is clutter
    (``static_time``): there the first pass confirms."""
    gait_swing: float = 0.1
    """The fore-aft separation must reach +gait_swing / 2 and -gait_swing / 2 in the window (m)."""
    gait_travel: float = 0.2
    """Extent each leg must travel in the window (m)."""
    gait_lateral: float = 0.4
    """Largest lateral separation of a person's legs (m)."""
    gait_lateral_share: float = 0.8
    """Share of the window's pair scans whose lateral separation keeps the majority
    sign and stays within ``gait_lateral``."""
    count_people: bool = True
    """While the person is confirmed, a second classifier (without this) tracks a pair among
    the candidates left over; the scans in which it is confirmed too are counted
    (``several_scans``): a second walker in view."""
    gait_timeout: float = 2.0
    """A pair whose midpoint progresses while the gait check fails this long is not a
    person (furniture seen from a moving robot, identities drifted onto clutter):
    it is dropped, a new generation starts (s)."""

    def check(self) -> str | None:
        """The first invalid parameter with the reason, or None."""
        positive = ("progression_window", "gate", "max_leg_speed", "leg_speed", "stance_sigma", "stance_accel",
                    "lateral_separation",
                    "lateral_sigma", "track_timeout", "static_time", "belief_limit", "scan_llr_limit",
                    "max_leg_separation", "recent_window", "gait_window", "gait_swing", "gait_travel",
                    "gait_lateral", "gait_timeout", "scan_gap", "max_scan_gap")
        for name in positive:
            if not getattr(self, name) > 0:
                return f"{name} must be > 0"
        if not (0.0 < self.stance_share < 1.0 and self.restart_after >= 0 and self.restart_belief > 0):
            return "stance_share must be in (0, 1), restart_after >= 0 and restart_belief > 0"
        if not 0.5 <= self.publish_confidence <= 1.0:
            return "publish_confidence must be in [0.5, 1]"
        if not 0.5 <= self.min_confidence <= 1.0:
            return "min_confidence must be in [0.5, 1]"
        if not (self.backfill_window >= 0 and self.gait_confirm >= 0 and self.fixture_time >= 0):
            return "backfill_window, gait_confirm and fixture_time must be >= 0"
        if not 0.5 <= self.gait_lateral_share <= 1.0:
            return "gait_lateral_share must be in [0.5, 1]"
        return None


Track = tuple[Point, float, Point]
"""One identity's last position, the time it was seen there and its velocity."""
_CLUTTER = ("unknown", 0.0, None)
_PAIR_IDS, _SWAPPED_IDS, _A, _B = (0, 1), (1, 0), (0,), (1,)


def _dist(a: Point, b: Point) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


def _sigmoid(x: float) -> float:
    return 0.5 * (1.0 + math.tanh(0.5 * x))


def _clamp(x: float, lim: float) -> float:
    """``min(max(x, -lim), lim)``, the same value (NaN included) without two builtin calls."""
    x = -lim if -lim > x else x
    return lim if lim < x else x


def _cross(d: tuple[float, float], v: tuple[float, float]) -> float:
    return d[0] * v[1] - d[1] * v[0]


def lateral_llr(d: tuple[float, float], direction_sigma: float, sway_var: float, offset: Point,
                weight: float, limit: float) -> float:
    """Log-likelihood ratio that ``offset`` points to the left of walking direction ``d``.

    ``clamp(weight * cross(d, offset) / var, limit)`` with
    ``var = sway_var + (direction_sigma * along)^2``, ``along`` the offset's
    fore-aft part: the lateral offset's noise grows with its fore-aft length
    times the direction's uncertainty.  Two legs a, b: ``offset = a - b``,
    ``weight = 2 w`` (their lateral difference is +-w); one leg: its offset
    from the centre line, ``weight = w`` (+-w/2).
    """
    along = d[0] * offset[0] + d[1] * offset[1]
    var = sway_var + (direction_sigma * along) ** 2
    return _clamp(weight * _cross(d, offset) / var, limit)


SEVERAL_GAP = 1.0
"""s: walker scans with a second walker in view this close together form one stretch"""
SEVERAL_KEEP = 1000
"""stretches of several people kept (bounded memory on a long session)"""


@dataclass
class SideClassifier:
    """Stateful: feed every scan's leg centres in time order."""

    params: SideParams = field(default_factory=SideParams)

    def __post_init__(self) -> None:
        self.generation = -1
        """Counts resets: identities of different generations are different people."""
        self.walker_scans = 0
        """Scans classified while a person was confirmed."""
        self.several_scans = 0
        """Of ``walker_scans``, those in which a second pair among the other candidates was
        confirmed too (``count_people``)."""
        self.several_spans: list[list[float]] = []
        """[first, last] scan times of the stretches of those scans (scans less than
        SEVERAL_GAP apart joined; the last SEVERAL_KEEP stretches)."""
        # the second walker publishes nothing, it is counted: confirmed at the gait check's first pass
        self._others = SideClassifier(replace(self.params, count_people=False, gait_confirm=0.0)) \
            if self.params.count_people else None
        self._last_scan_t = -math.inf
        self._gaps: list[tuple[float, float]] = []
        """(end, length) of the recent gaps between scans (``scan_gap``), oldest first"""
        self.scene_moving = False
        """The sensor's scene moves (detection.scene_motion, set per scan by LegDetector): a
        pair is confirmed after ``gait_confirm`` of passes, not at the first."""
        self._fixtures = Fixtures(self.params.fixture_time)
        """The scene's fixtures (``fixture_time``): kept through a reset, they are not the person's."""
        self._stands = Fixtures(self.params.static_time)
        """Places a candidate has held for ``static_time`` (the fixtures' rule over that time)."""
        self.reset()

    def reset(self) -> None:
        """Forget the person: a new generation of identities."""
        self.generation += 1
        self.last_identities: list[tuple[int, int, float]] = []
        """(candidate index, identity, association probability) of the last classify call."""
        self.moving_candidates = 0
        """Candidates of the last classify call that were not static clutter (all of them
        while a walking person is tracked): what may start a person."""
        self._tracks: list[Track | None] = [None, None]
        self._belief = 0.0
        """log-odds that identity 0 (A) is the left leg."""
        p = self.params
        self._line = ProgressionLine(p.progression_window, p.recent_window, p.min_progression, p.lateral_sigma)
        self._still_since = -math.inf
        """When the line of progression last stopped moving."""
        self._confirmed = False
        """The tracked pair has walked once: a person, not two pieces of furniture."""
        self._clutter = StaticClutter(p.static_time)
        self._sway_var = 2 * self.params.lateral_sigma ** 2
        """Variance of two legs' lateral difference about its mean (``var``'s constant term)."""
        self._gait = GaitCheck(p.gait_window, p.gait_swing, p.gait_travel, p.gait_lateral, p.gait_lateral_share)
        self._not_walking_since: float | None = None
        """Since when the progressing pair has failed the gait check without a pass."""
        self._passing_since: float | None = None
        """Since when the gait check has passed without a fail (``gait_confirm``)."""

    @property
    def confirmed(self) -> bool:
        """The tracked pair has walked (its legs are published)."""
        return self._confirmed

    @property
    def confident(self) -> bool:
        """Confirmed, and the identities' sides reach ``min_confidence``."""
        return self._confirmed and _sigmoid(abs(self._belief)) >= self.params.min_confidence

    def pair_near_person(self, a: Point, b: Point, t: float) -> bool:
        """``a`` and ``b`` lie each within ``gate`` of where one of the tracked pair's two
        legs is predicted at ``t`` (its last position moved on by its velocity), one leg
        each: the pair pressed together, not one leg merged with furniture.  Confirmed or
        not: a pair seen from behind or ahead presses together as its first swing passes
        the standing leg, and dropping those scans swapped the identities across them (the
        gait check then failed until its window had passed them: the walk's first landing
        was no longer in the backfill)."""
        at = self._predicted_pair(t)
        if at is None:
            return False
        reach = self.params.gate
        straight = _dist(a, at[0]) <= reach and _dist(b, at[1]) <= reach
        return straight or (_dist(a, at[1]) <= reach and _dist(b, at[0]) <= reach)

    def near_tracked_leg(self, a: Point, t: float) -> bool:
        """``a`` lies within ``gate`` of where one of the tracked pair's two legs is
        predicted at ``t`` (confirmed or not, as :meth:`pair_near_person`)."""
        at = self._predicted_pair(t)
        return at is not None and min(_dist(a, at[0]), _dist(a, at[1])) <= self.params.gate

    def _predicted_pair(self, t: float) -> tuple[Point, Point] | None:
        """Where the tracked pair's two legs are predicted at ``t`` (each last position
        moved on by its velocity), None while either is not tracked."""
        tracks = self._tracks
        if tracks[0] is None or tracks[1] is None:
            return None
        at = []
        for (x, y), seen, (vx, vy) in (tracks[0], tracks[1]):
            dt = at_least(t - seen, 0.0)
            at.append((x + vx * dt, y + vy * dt))
        return at[0], at[1]

    def label(self, ident: int, p_assoc: float) -> tuple[str, float, str | None]:
        """(side, confidence, guess) of a detection given identity ``ident`` with
        association probability ``p_assoc``, by the current belief (classify's rule;
        used to label a confirmed pair's earlier detections retroactively)."""
        return self._label(ident, p_assoc, _sigmoid(self._belief))

    def _label(self, ident: int, p_assoc: float, p_a_left: float) -> tuple[str, float, str | None]:
        """:meth:`label` given ``p_a_left`` = the probability that identity A is the left leg."""
        p_left = p_a_left if ident == 0 else 1.0 - p_a_left
        p_left = p_assoc * p_left + (1.0 - p_assoc) * (1.0 - p_left)
        side, conf = ("left", p_left) if p_left >= 0.5 else ("right", 1.0 - p_left)
        guess = side if self._confirmed and conf >= self.params.publish_confidence else None
        return (side if conf >= self.params.min_confidence else "unknown", conf if self._confirmed else 0.0, guess)

    def label_past(self, centres: np.ndarray | list[Point]) -> list[tuple[str, float, str | None]]:
        """(side, confidence, guess) of the person's legs seen together in one
        earlier scan (before the pair was confirmed), by that scan's geometry
        about the current line of progression (the lateral order of two legs, or
        one leg's offset from the centre line; the identity chain is not trusted
        that far back: a swing past the other leg can swap it unnoticed).  For
        the legs held before the first steps revealed the walking direction.
        ``centres``: (k, 2), or a list of (x, y) floats (used as it is)."""
        c = centres if isinstance(centres, list) else \
            [(x, y) for x, y in np.asarray(centres, dtype=np.float64).reshape(-1, 2).tolist()]
        line = self._line
        if not c or not self._confirmed or line.direction is None or not line.times:
            return [("unknown", 0.5, None)] * len(c)
        p = self.params
        d, lim, w = line.direction, p.scan_llr_limit, p.lateral_separation
        if len(c) >= 2:
            ab = (c[0][0] - c[1][0], c[0][1] - c[1][1])
            llr = lateral_llr(d, line.direction_sigma, self._sway_var, ab, 2.0 * w, lim)   # first is left
            llrs = [llr, -llr]
        else:
            centre = line.centre()
            xc = (c[0][0] - centre[0], c[0][1] - centre[1])
            llrs = [lateral_llr(d, line.direction_sigma, self._sway_var, xc, w, lim)]
        out: list[tuple[str, float, str | None]] = []
        for llr in llrs[:len(c)]:
            side, conf = ("left", _sigmoid(llr)) if llr >= 0 else ("right", _sigmoid(-llr))
            out.append((side if conf >= p.min_confidence else "unknown", conf, side))
        return out

    @property
    def direction(self) -> np.ndarray | None:
        """Unit walking direction in the sensor frame, None before the person has moved."""
        d = self._line.direction
        return None if d is None else np.array(d)

    # -- public -------------------------------------------------------------
    def classify(self, points: np.ndarray | list[Point], t: float) -> list[tuple[str, float, str | None]]:
        """(side, confidence, best guess) for each of ``centres`` (k, 2) seen at time ``t``.

        The person's legs (once the pair has walked: a pair that never moved is
        furniture as far as anyone can tell) get their best-guess side ('left' | 'right') with the
        probability that it is right (0.5 = no idea); ``side`` is that guess when
        the confidence reaches ``min_confidence``, else 'unknown'.  Other
        candidates (clutter) get ('unknown', 0.0, None).
        """
        centres = points if isinstance(points, list) else \
            [(x, y) for x, y in np.asarray(points, dtype=np.float64).reshape(-1, 2).tolist()]
        out = self._classify(centres, t)
        if self._others is not None and self._confirmed:
            chosen = {k for k, _, _ in self.last_identities}
            self._others.classify([c for k, c in enumerate(centres) if k not in chosen], t)
            self.walker_scans += 1
            self.several_scans += self._others.confirmed
            if self._others.confirmed:
                self._note_several(t)
        return out

    def _note_several(self, t: float) -> None:
        """A walker scan at ``t`` with a second walker in view: extends the last span of
        :attr:`several_spans` when it ended less than SEVERAL_GAP before, else starts one."""
        spans = self.several_spans
        if spans and t - spans[-1][1] <= SEVERAL_GAP:
            spans[-1][1] = max(spans[-1][1], t)
        else:
            spans.append([t, t])
            if len(spans) > SEVERAL_KEEP:
                del spans[0]

    def _classify(self, centres: list[Point], t: float) -> list[tuple[str, float, str | None]]:
        """:meth:`classify` of this person alone."""
        out: list[tuple[str, float, str | None]] = [_CLUTTER] * len(centres)
        self.last_identities = []
        self._expire(t)
        if not centres:                       # nothing to select (_select would only remember the scan)
            self._clutter.remember(centres, t)
            self.moving_candidates = 0
            return out
        chosen = self._select(centres, t)
        if not chosen:
            return out
        ids, p_assoc, g = self._associate(centres, chosen, t)
        turning = self._confirmed and self._turning(centres, chosen, t)
        if turning:
            g = 0.0
        lim = self.params.belief_limit
        if p_assoc < 1.0:
            # the identities are right with p_assoc: P(A left) becomes p P + (1 - p) (1 - P)
            q = _sigmoid(self._belief)
            q = p_assoc * q + (1.0 - p_assoc) * (1.0 - q)
            q = min(max(q, 1e-9), 1.0 - 1e-9)
            self._belief = math.log(q / (1.0 - q))
        self._belief = belief = _clamp(self._belief + g, lim)
        p_a_left = _sigmoid(belief)
        for k, ident in zip(chosen, ids):
            out[k] = self._label(ident, p_assoc, p_a_left)
            self._update_track(ident, centres[k], t)
        self.last_identities = [(k, ident, p_assoc) for k, ident in zip(chosen, ids)]
        params = self.params
        if params.gait_check:
            seen: list[Point | None] = [None, None]
            for k, ident in zip(chosen, ids):
                seen[ident] = centres[k]
            self._gait.add(t, seen[0], seen[1], turning=turning)
        if len(chosen) == 2:
            a, b = centres[chosen[0]], centres[chosen[1]]
            line = self._line
            was_moving = line.moving
            line.add(t, (a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0)
            if params.gait_check:
                verdict = self._gait.walking(line.direction) if line.moving else None
                if self._not_person(t, verdict):
                    return [_CLUTTER] * len(centres)
                self._confirmed |= line.moving and self._walked(t, verdict)
            else:
                self._confirmed |= line.moving
            if was_moving and not line.moving:
                self._still_since = t
            elif line.moving and not was_moving and t - self._still_since >= self.params.restart_after:
                # the walk resumes after a stop or a turn: the identities came through it by
                # continuity alone, so the new direction's geometry may put a swap right at once
                self._belief = _clamp(self._belief, self.params.restart_belief)
        return out

    # -- steps ---------------------------------------------------------------
    def _not_person(self, t: float, verdict: bool | None) -> bool:
        """The gait check's record of the progressing pair (``verdict``: this scan's
        GaitCheck.walking): a pass clears it, a fail starts its clock; failing
        ``gait_timeout`` without a pass resets (True)."""
        if verdict is True:
            self._not_walking_since = None
        elif verdict is False and self._not_walking_since is None:
            self._not_walking_since = t
        since = self._not_walking_since
        if since is not None and t - since >= self.params.gait_timeout:
            self.reset()
            return True
        return False

    def _walked(self, t: float, verdict: bool | None) -> bool:
        """The gait check has passed, without a fail, for ``gait_confirm`` up to this scan
        (``verdict``: its GaitCheck.walking; None, too few scans to judge, neither
        breaks nor extends the run)."""
        if verdict is False:
            self._passing_since = None
        elif verdict is True and self._passing_since is None:
            self._passing_since = t
        since = self._passing_since
        confirm = self.params.gait_confirm if self.scene_moving else 0.0
        return verdict is True and since is not None and t - since >= confirm

    def _turning(self, c: list[Point], chosen: list[int], t: float) -> bool:
        """Both legs of this scan moved from their tracks' last places faster than
        TURN_SPEED and in opposite directions, under either association of the two
        candidates with the identities: the pair rotates about its middle, a turn (in
        place, or pivoting mid-stride while the midpoint still drifts); the line's
        direction is stale and the lateral order is no evidence.  While walking one leg
        stands while the other swings; a wrong association alone makes the two moves
        opposite, so both associations must."""
        if len(chosen) != 2:
            return False
        return self._rotates(c, chosen, _PAIR_IDS, t) and self._rotates(c, chosen, _SWAPPED_IDS, t)

    def _rotates(self, c: list[Point], chosen: list[int], ids: tuple[int, ...], t: float) -> bool:
        """Under the association ``ids``, both legs moved faster than TURN_SPEED in opposite directions."""
        moves = []
        for k, ident in zip(chosen, ids):
            track = self._tracks[ident]
            if track is None:
                return False
            (x0, y0), t0, _ = track
            dt = t - t0
            if not 0.0 < dt <= 0.25:
                return False
            dx, dy = c[k][0] - x0, c[k][1] - y0
            if dx * dx + dy * dy <= (TURN_SPEED * dt) ** 2:
                return False
            moves.append((dx, dy))
        (ax, ay), (bx, by) = moves
        return ax * bx + ay * by < 0.0

    def _update_track(self, ident: int, x: Point, t: float) -> None:
        old = self._tracks[ident]
        vel = (0.0, 0.0)
        if old is not None and 0.0 < t - old[1] <= 0.25:
            (ox, oy), dt = old[0], t - old[1]
            vel = ((x[0] - ox) / dt, (x[1] - oy) / dt)
        self._tracks[ident] = (x, t, vel)

    def _note_gap(self, t: float) -> None:
        """Record the pause since the previous scan when it is a gap in the data (``scan_gap``);
        the tracks of a walking person move on with the line of progression's velocity
        through it (the association's gate then finds the legs where the walk took them)."""
        p, dt = self.params, t - self._last_scan_t
        if p.scan_gap < dt <= p.max_scan_gap:
            self._gaps.append((t, dt))
            vx, vy = self._line.velocity
            self._tracks = [None if tr is None else ((tr[0][0] + vx * dt, tr[0][1] + vy * dt), tr[1], (0.0, 0.0))
                            for tr in self._tracks]   # the body's motion replaces the leg's own
        if t > self._last_scan_t:
            self._last_scan_t = t
        gaps = self._gaps
        if gaps:
            horizon = t - p.track_timeout - p.max_scan_gap
            while gaps and gaps[0][0] < horizon:
                gaps.pop(0)

    def _unseen(self, seen: float, t: float) -> float:
        """Time from ``seen`` to ``t`` in which scans arrived (the gaps after ``seen`` left out)."""
        gaps = self._gaps
        return t - seen - sum(length for end, length in gaps if end > seen) if gaps else t - seen

    def _expire(self, t: float) -> None:
        p, tracks = self.params, self._tracks
        self._note_gap(t)
        a, b = tracks
        if a is not None and self._unseen(a[1], t) > p.track_timeout:
            tracks[0] = a = None
        if b is not None and self._unseen(b[1], t) > p.track_timeout:
            tracks[1] = b = None
        if a is None and b is None:
            if self._line.times or self._belief:
                self.reset()
        self._line.expire(t)

    def _select(self, c: list[Point], t: float) -> list[int]:
        """Indices (at most two) of the candidates that are this person's legs."""
        p = self.params
        fixed = self._fixtures.flags(c, t) if p.fixture_time > 0 else None
        held = self._stands.flags(c, t) if p.static_time > 0 and not self.scene_moving else None
        alive = [tr for tr in self._tracks if tr is not None]
        if alive and self._line.moving:       # the flags are not used: keep the history only
            self._clutter.remember(c, t)
            self.moving_candidates = len(c)
            return self._nearest(c, t, alive, fixed, held)
        static = self._clutter.flags(c, t)
        self.moving_candidates = static.count(False)
        if fixed is not None:                 # a fixture cannot start a person either
            static = [s or f for s, f in zip(static, fixed)]
        if alive and on_static_pair([tr[0] for tr in alive], c, static):
            self.reset()                      # it was clutter all along
            self._clutter.restart(t, c)
            alive = []
        elif alive and not self._confirmed and self._gait.stood_still(p.progression_window, p.min_progression):
            # a pair that never walked and has stood still yields to a moving pair elsewhere
            pair = self._closest_pair(c, [st or any(_dist(x, tr[0]) <= p.gate for tr in alive)
                                          for x, st in zip(c, static)])
            if pair:
                self.reset()
                self._clutter.restart(t, c)
                return pair
        if not alive:
            return self._closest_pair(c, static)
        return self._nearest(c, t, alive, fixed, held)

    def _closest_pair(self, c: list[Point], excluded: list[bool]) -> list[int]:
        """Indices of the closest two of the candidates not ``excluded``, if at most a leg
        separation apart (else none)."""
        best, pair = math.inf, []
        for i in range(len(c)):
            for j in range(i + 1, len(c)):
                if not (excluded[i] or excluded[j]):
                    d = _dist(c[i], c[j])
                    if d < best:
                        best, pair = d, [i, j]
        return pair if best <= self.params.max_leg_separation else []

    def _nearest(self, c: list[Point], t: float, alive: list[Track], fixed: list[bool] | None = None,
                 held: list[bool] | None = None) -> list[int]:
        """Indices (at most two) of the candidates within a live track's gate (``gate``
        growing by ``max_leg_speed`` per second unseen, at most a leg separation; or,
        with one track, within a leg separation of it), nearest first; a fixture
        (``fixed``, ``fixture_time``) only within FIXTURE_JUMP of a track's last place,
        a place held for ``static_time`` (``held``; a still scene only) only within
        ``gate`` of it: a leg that has stood there that long was seen there, its track
        with it, so a track that was elsewhere reaching it jumps onto clutter
        (furniture, the robot's mount) while the leg it followed is hidden."""
        p = self.params
        hypot, max_sep = math.hypot, p.max_leg_separation
        gate0, max_speed = p.gate, p.max_leg_speed
        reaches = []
        for (tx, ty), tt, _ in alive:
            gate = gate0 + max_speed * at_least(t - tt, 0.0)
            gate = max_sep if max_sep < gate else gate
            # d <= gate or (alone and d <= max_sep): the gate never exceeds max_sep (a NaN gate admits nothing)
            reaches.append((tx, ty, max_sep if len(alive) == 1 else gate))
        idx, score = [], []                   # the candidates within reach, their nearest track's distance
        for i, (x, y) in enumerate(c):
            if fixed is not None and fixed[i] and \
                    all(hypot(x - tx, y - ty) > FIXTURE_JUMP for (tx, ty), _, _ in alive):
                continue
            if held is not None and held[i] and all(hypot(x - tx, y - ty) > gate0 for (tx, ty), _, _ in alive):
                continue
            best, near = math.inf, False
            for tx, ty, reach in reaches:
                d = hypot(x - tx, y - ty)
                if d <= reach:
                    near = True
                if d < best:
                    best = d
            if near:
                idx.append(i)
                score.append(best)
        if len(idx) == 2:                     # the usual case: sorted() of two, stable
            return idx if score[0] <= score[1] else [idx[1], idx[0]]
        order = sorted(range(len(idx)), key=score.__getitem__)[:2]
        return [idx[k] for k in order]

    def _continuity_costs(self, xs: list[Point], t: float) -> tuple[list[float], list[float]]:
        """Continuity cost ``-2 log p(x | identity)`` of each of ``xs`` under identity A
        and under B: a mixture of "the leg keeps its velocity" with a spread that
        grows slowly (stance, standing: ``stance_sigma`` + ``stance_accel`` dt^2 / 2)
        and the same with a spread that grows by ``leg_speed`` per second (swing,
        and the stance leg's push-off), weights ``stance_share`` and the rest.  A
        track not alive gives the uniform density over a leg separation's disc."""
        out = []
        p = self.params
        leg_speed, s0, acc, w_st = p.leg_speed, p.stance_sigma, p.stance_accel, p.stance_share
        uniform = 2.0 * math.log(math.pi * p.max_leg_separation ** 2)
        exp, log = math.exp, math.log
        for tr in self._tracks:
            if tr is None:
                out.append([uniform] * len(xs))
                continue
            (tx, ty), tt, (vx, vy) = tr
            dt = at_least(t - tt, 0.0)
            sw = 0.02 + leg_speed * dt
            st = s0 + 0.5 * acc * dt * dt
            v_sw, v_st = sw * sw, st * st
            k_sw, k_st = (1.0 - w_st) / (2.0 * math.pi * v_sw), w_st / (2.0 * math.pi * v_st)
            costs = []
            for x in xs:
                dx, dy = x[0] - tx, x[1] - ty
                still = dx * dx + dy * dy
                mx, my = dx - vx * dt, dy - vy * dt
                moved = mx * mx + my * my
                d2 = moved if moved < still else still
                like = k_st * exp(-0.5 * d2 / v_st) + k_sw * exp(-0.5 * d2 / v_sw)
                costs.append(-2.0 * log(like) if like > 1e-300 else 1380.0)
            out.append(costs)
        return out[0], out[1]

    def _associate(self, c: list[Point], chosen: list[int], t: float) -> tuple[tuple[int, ...], float, float]:
        """Identities for the chosen candidates, the probability the association is
        right and this scan's geometric log-likelihood ratio under those identities."""
        if self._tracks[0] is None and self._tracks[1] is None:
            ids = _PAIR_IDS[:len(chosen)]
            return ids, 1.0, self._geometry_llr(c, chosen, ids, t)
        pair = len(chosen) == 2
        hyps = (_PAIR_IDS, _SWAPPED_IDS) if pair else (_A, _B)
        g_a_left = self._geometry_llr(c, chosen, hyps[0], t)
        to_a, to_b = self._continuity_costs([c[k] for k in chosen], t)
        if pair:
            llr0, llr1 = -0.5 * (to_a[0] + to_b[1]), -0.5 * (to_b[0] + to_a[1])
        else:
            llr0, llr1 = -0.5 * to_a[0], -0.5 * to_b[0]
        # geometry: under hyps[0] evidence g says "A left"; under hyps[1] it says "A right"
        b = _sigmoid(self._belief)
        g = _sigmoid(g_a_left)
        like0 = b * g + (1 - b) * (1 - g)
        like1 = (1 - b) * g + b * (1 - g)
        llr0, llr1 = llr0 + math.log(at_least(like0, 1e-12)), llr1 + math.log(at_least(like1, 1e-12))
        # swapping the identities negates the geometry exactly (a - b -> b - a)
        if llr0 >= llr1:
            return hyps[0], _sigmoid(llr0 - llr1), g_a_left
        return hyps[1], _sigmoid(llr1 - llr0), -g_a_left

    def _geometry_llr(self, c: list[Point], chosen: list[int], ids: tuple[int, ...], t: float) -> float:
        """Log-likelihood ratio that identity A is the left leg, from this scan's
        geometry; none while the direction is stale (no midpoint for progression_window)."""
        line = self._line
        d = line.direction
        if d is None or not line.moving or not line.times or t - line.times[-1] > self.params.progression_window:
            return 0.0
        p = self.params
        lim = p.scan_llr_limit
        w = p.lateral_separation
        if len(chosen) == 2:
            a = c[chosen[ids.index(0)]]
            b = c[chosen[ids.index(1)]]
            return lateral_llr(d, line.direction_sigma, self._sway_var, (a[0] - b[0], a[1] - b[1]), 2.0 * w, lim)
        x = c[chosen[0]]
        centre = line.centre()
        xc = (x[0] - centre[0], x[1] - centre[1])
        llr_x_left = lateral_llr(d, line.direction_sigma, self._sway_var, xc, w, lim)
        return llr_x_left if ids[0] == 0 else -llr_x_left
