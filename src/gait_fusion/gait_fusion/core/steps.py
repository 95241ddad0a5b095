"""Foot contacts from a smoothed leg trajectory: one record per stance.

The shin at scan height never stops during stance (it rotates over the foot),
so a zero-velocity threshold is wrong.  The contact record (``t``, ``x``, ``y``)
is the centre of the speed valley between two swing peaks at ``valley_level`` of
the way up to the lower peak (the paper's minimum-speed assumption, section
IV-B, made robust to a flat minimum), and the spline position then; the gait
events of the same stance come from the sharp transitions around it
(gait_fusion.core.events): ``fc_t`` at the end of the landing's deceleration,
``fo_t`` at the push-off's acceleration peak, the stance anchor (Hann-weighted
mean shin position over [FC, FO]), the shin at FC (from which
gait_parameters.footprints makes the footprint) and the speed minimum as a
feature with its prominence.

Swing peaks are local maxima of the speed above ``min_swing_speed`` with a
prominence of at least ``min_prominence`` and at least ``min_stride_time``
apart (one swing per stride of that leg).  A swing that moves the shin less
than ``min_swing_length`` (sway while standing, a side swap of the tracks) lands
no contact (events.py, progression).

The last stance of a walk has no swing after it: the leg comes to rest.  That
closing contact is where the leg rests (from the first instant after the last
swing peak with speed below ``rest_speed``, and below ``min_swing_speed`` from
then on, after which it moves less than ``rest_motion`` over ``rest_time``) at
the first instant it is within ``settle_distance`` of its position ``rest_time``
later, plus ``settle_delay``; its position is the mean rest position over
``REST_AVERAGE`` after it; its FC is the strongest deceleration after the last
swing peak, its FO undefined (the foot stays down).

Hidden landing.  Where the leg's slowing down falls in a gap of its
observations longer than MAX_STANCE_GAP (the far leg of the line layout behind
the near one), or the spline does not rest at its first slowdown (after
overshooting a hidden stop by up to ~25 cm it turns, swings back and rests
later; or it follows an outlier of the standing leg), the spline's stop is not
the leg's.  The closing contact is then the last swing mirrored about its peak: the
previous contact (``valley_before``) to the peak and the peak to the stop are
the two halves of that swing's stride,
bounded by the last observation before the gap (or the first slowdown) and by
the rule above evaluated from the first observation after the gap.  A swing
peak inside such a gap whose velocity points against the previous swing's is
the spline ringing back, not a swing (``forward_swings``).

Walk end.  A slow walker closes the walk with a half step below
``min_swing_speed`` after the other foot's last swing: the stance before it is a
closing contact at its own rest, and its landing a closing contact of its own
(``with_half_step``, core.initiation.stop_swing), FC where the creeping shin
comes to rest.

Walk start.  From standing, the leading foot's first swing is a half step that
at slow speeds never reaches ``min_swing_speed``: core.initiation finds it
(where the other leg then walks off) and its landing stance is decided as any
other, without the progression and standing tests its short, slow swing would
fail (``Contact.from_rest``).

Open ends.  A leg's data may begin or end in the middle of a swing: the far
leg of a one-sided layout (all LiDARs on one side, paper Fig. 15) comes out of
the near leg's shadow, or disappears into it, while it swings.  The stance
between that cut-off swing and the next (previous) complete swing is fully
observed, so its contact is found all the same: where the data's first (last)
speed is at least ``min_swing_speed`` and falls (rises) by ``min_prominence``
to the valley, that end counts as a swing peak (``open_start``, ``open_end``;
the batch default, since the trajectory's ends are the data's ends; the
sliding window sets them only where a leg's data really starts or ends, not at
a window's cut).

Live = batch.  A stance's contact and events are decided once the next swing
peak (after its push-off) has settled, a closing contact once its rest average
has; a sliding window that holds them settled decides them as the batch does.
A window whose cut lies in the next swing's rise past the landing swing's speed
(``rising_peak``) has the stance's time and place already: the cut counts as that
peak (``rising_end``), for the contact's message only (its events wait for the peak).
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from gait_fusion.core.events import (
    CLOSING_FC_LEVEL,
    FC_KNEE,
    FC_LEVEL,
    FO_LEVEL,
    IN_PLACE_RATIO,
    LOOKBACK,
    SLOW_SPEED,
    StanceEvents,
    StanceIndex,
    dwell_centre,
    level_crossing,
    position_at,
    speed_grid,
    speed_tops,
    stance_events,
    stance_indices,
    stance_minimum,
    swing_start,
    tangential_acceleration,
)
from gait_fusion.core.initiation import START_FALL, rested, start_swings, stop_swing
from gait_fusion.core.spline import SplineTrajectory

MAX_BRIDGE = 4.5
"""s: a leg unobserved for longer (out of every sensor's reach, a walker leaving and
coming back) has its contacts detected on either side of the gap apart, each side's
end a real end of its data: no stance spans it (the spline across it is a guess, and
a live window, 4.5 s, never holds both sides of it)"""
RING_REACH = 2.0
"""s: a swing peak inside a gap of observations can be the spline ringing back from the
previous swing's overshoot of a hidden stop only when the gap began at most this long after
that swing's peak (the stop it overshoots is hidden); where the leg was seen longer after it
(standing, turning), a peak pointing against it is judged against the next one, as a leg's
first is (a turn in place reverses the walk: passes slow's turn step after a 180 degree turn,
its gap beginning 4.5 s after the previous swing, points against that swing).  A live window that does not
hold the previous swing judges the peak as its first, against the next one: the batch's
decision wherever the gap began more than RING_REACH after that swing (bench_gait_events
--effects realistic --no-live: 1.0 s kept 5 more true stances on the line and 1 more false
one, FO RMSE 218 -> 255 ms; 2.0 s: 4 more true, no more false, FO 218.0 ms)."""
MAX_STANCE_GAP = 0.35
"""s: a contact inside a longer gap of observations is interpolated.  A stance
lasts ~0.4-0.7 s (fast-slow); one sensor at 10 Hz leaves 0.1 s gaps, a missed
scan or two 0.2-0.3 s; across 0.6 s of hidden stance the spline's position is
off by ~4 cm (line layout, far leg), far above the ~3 mm of an observed one."""


REST_AVERAGE = (0.1, 0.5)
"""s after the closing contact (after a hidden landing: after the first
observation of the rest, if later): its position is the mean of the smoothed
trajectory over this interval.  The spline of a sparsely seen leg rings after the
sudden stop; its position at one instant put closing contacts up to 15 mm off
(RMSE 3.8 mm, 76 closings, triangle + line, seeds 0-5); the mean: 2.4 mm, max 8.5."""


MIN_STANCE = 0.01
"""s: FC to FO of a stance at least: FC and FO closer together are two crossings of
one wobble of the speed (a small swing turning in place); a stance lasts 0.35-1 s,
and even a sinusoidal shin speed with no stance to speak of (testing.synthetic)
gives 0.03 s"""
STAND_DECIDED = 1.75
"""s after the landing swing's peak: a stance whose FO comes later stood (a closing
contact: FO undefined, the rest position; gait_parameters ends the walk there)
where the leg rests (closing_contact's rule).  The peak to FC takes 0.1-0.25 s and
a walking stance 0.35-1.0 s (0.4 m/s shuffle: 1.2 s), so a walking stance's FO
comes within ~1.45 s."""
PEAK_AFTER_FO = 0.5
"""s: the longest from a push-off's FO to the moment its swing peak is in the data (the
swing's acceleration to its peak, 0.15-0.4 s, then the fall by min_prominence that makes
it a peak): a live window that reaches STAND_DECIDED + this past a landing peak without
the next swing peak knows the stance's FO, if it has one, comes after STAND_DECIDED --
the batch's rule -- so it stood"""
STAND_SAMPLES = 1.6
"""s after the peak: the samples a standing contact is decided from (the rest and
its average, REST_AVERAGE, lie within: a fast walker's closing half step hovers
before its heel strike and rests 0.57 s after its peak, its average ending 1.22 s
after it; a stance that stood has its next push-off only after STAND_DECIDED)"""
HALF_STEP_SAMPLES = 1.6
"""s after a closing half step's peak: the samples its landing is decided from.  A slow
walker's last half step creeps to rest (0.2-0.4 m/s, at rest ~0.85 s after its peak on
the family's slow walks), and its rest average (REST_AVERAGE) needs 0.5 s more; decided,
like a standing contact, once the data reach STAND_DECIDED + PEAK_AFTER_FO after the
peak, these samples are then older than the live window's ``lag`` (0.6 s)"""


REST_CHUNK = 16
"""Rest candidates tested per vectorised batch in rest_index."""


@dataclass(frozen=True)
class StepConfig:
    """Step detection settings (module docstring)."""

    rate_hz: float = 200.0
    min_swing_speed: float = 0.6
    min_prominence: float = 0.3
    min_stride_time: float = 0.6
    rest_speed: float = 0.2
    rest_time: float = 0.3
    rest_motion: float = 0.03
    settle_distance: float = 0.01
    settle_delay: float = 0.05
    """Closing contact = first instant within settle_distance of the rest position
    + settle_delay (the shin's last centimetre as it decelerates to rest).  The
    former 3 mm threshold alone: closing-contact time RMSE 77 / 87 ms, 3 / 6 of 50
    beyond the 0.15 s match (seeds 0-2 / 3-5, the sparse end of a one-LiDAR or a
    line walk where the spline overshoots the stop and swings back); 1 cm + 50 ms:
    47 / 51 ms, 1 / 1 beyond."""
    valley_level: float = 0.2
    """The previous stance's time seen from the closing swing alone (a hidden
    landing's mirrored swing, ``valley_before``): midpoint of the valley at this
    fraction of the way from the minimum up to the peak; 0: the refined argmin."""
    min_swing_length: float = 0.25
    """m the shin must move from the stance it leaves to FC for a swing to land a
    contact: a slow shuffle's swing moves it ~0.5 m, a side swap of the tracks
    ~0.15-0.2 m (a step width), sway a few cm."""
    min_step_in_place: float = 0.03
    """m: a shorter swing is a step in place (a stepping turn) when the other leg
    moved less than ``IN_PLACE_RATIO`` of it meanwhile (a side swap moves both tracks
    alike, a pivot both shins about their midpoint); below this, no contact."""
    min_start_length: float = 0.08
    """m the shin must move in the first step of a walk from standing, a half step
    slower than ``min_swing_speed`` (core.initiation): it moves 0.2-0.4 m, ~0.1 m where
    the leg's data begin in it; a standing person's weight shift a few cm."""

    def __post_init__(self) -> None:
        for name in ("rate_hz", "min_swing_speed", "min_prominence", "min_stride_time", "rest_speed",
                     "rest_time", "rest_motion", "settle_distance", "min_swing_length",
                     "min_step_in_place", "min_start_length"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"step detection {name} must be > 0, got {v}")
        if not (np.isfinite(self.settle_delay) and 0 <= self.settle_delay <= self.rest_time):
            raise ValueError(f"step detection settle_delay must be in [0, rest_time], got {self.settle_delay}")
        if not 0.0 <= self.valley_level < 1.0:
            raise ValueError(f"step detection valley_level must be in [0, 1), got {self.valley_level}")


NAN = float("nan")


@dataclass(frozen=True)
class Contact:
    """One stance of one leg (module docstring; events.py for the definitions)."""

    side: str
    t: float
    """contact time: centre of the speed valley (module docstring); a closing contact's settle time"""
    x: float
    y: float
    """the stance anchor (events.py: where the shin dwells between the swing peaks), the
    footprint; a closing contact: its rest position; without events: the spline at ``t``"""
    speed: float
    """Leg speed at the stance's speed minimum (m/s)."""
    gap: float = 0.0
    """Length of the gap in the leg's observations that holds the contact (s):
    above StepConfig.max_stance_gap the stance was not seen and the position is
    the spline's interpolation (time kept, lengths undefined, gait_parameters)."""
    fc_t: float = NAN
    """foot contact: strongest deceleration at the end of the landing swing (s)"""
    fo_t: float = NAN
    """foot off: strongest acceleration into the next swing (s); NaN for a closing contact"""
    fc_width: float = NAN
    """half width at half height of FC's deceleration peak (s): the event's resolution"""
    fo_width: float = NAN
    heading: tuple[float, float] = (NAN, NAN)
    """unit direction of the landing swing (stance it left -> FC)"""
    fc_x: float = NAN
    fc_y: float = NAN
    """shin position at FC (m; a feature: it carries the FC time error times the landing speed)"""
    in_place: bool = False
    """a step in place (a stepping turn: detect_contacts' ``other``)"""
    min_t: float = NAN
    """time of the speed minimum (feature, not an event)"""
    prominence: float = NAN
    """drop of the speed from the landing swing's peak to the minimum (m/s)"""
    lift_t: float = NAN
    """the landing swing's start: FO of the stance it left (s; events.StanceIndex.lift)"""
    from_rest: bool = False
    """the landing swing started from standing: both legs rested (``rested``) in the
    LOOKBACK before its peak (the first step of a walk)"""
    fc_inferred: bool = False
    """``fc_t`` comes from the other leg through the double support (core.double_support)"""
    fo_inferred: bool = False
    """``fo_t`` comes from the other leg through the double support (core.double_support)"""
    fc_gap: float = NAN
    """length of the gap in this leg's observations that holds FC (s; ``with_evidence``):
    above core.double_support.HIDDEN_EVENT_GAP the landing itself was not seen"""
    fo_gap: float = NAN
    """the same for FO"""
    unseen: float = NAN
    """longest stretch of the swing into this contact (``swing_window``) in which a leg was
    not observed (s): the spline bridged it (``with_evidence``)"""
    peak_speed: float = NAN
    """highest speed of either leg's trajectory during that swing (m/s)"""
    peak_acceleration: float = NAN
    """highest acceleration (magnitude) of either leg's trajectory during that swing (m/s^2)"""
    swing_peak_t: float = NAN
    """time of the landing swing's speed peak (s): a sharp maximum, so it orders two feet's
    landings where their FCs do not (gait_parameters._landed_before)"""
    fo_mirrored_t: float = NAN
    """FO as the next swing's start mirrored about its speed peak (s; events.mirrored_fo):
    core.double_support's estimate where the level rule's FO is not a foot off"""
    next_swing_t: float = NAN
    """time of the next swing's speed peak, which closes the stance (s; NaN: a closing contact)"""
    swing_top_t: float = NAN
    """``swing_peak_t`` refined by a parabola through the grid's speed samples (s;
    events.refine_extremum): it moves with the trajectory, not by whole grid samples, so
    an event computed from it is the same in a live window and the batch"""
    valley_t: tuple[float, float] = (NAN, NAN)
    """the two speed crossings whose midpoint is ``t`` (s; steps.valley_crossings), where ``t``
    is that midpoint (a walking stance; NaN else): what ``t`` depends on (live.settling)"""

    @property
    def interpolated(self) -> bool:
        """The stance fell in a gap longer than MAX_STANCE_GAP (position interpolated)."""
        return self.gap > MAX_STANCE_GAP


def prominent_peaks(x: np.ndarray, height: float, prominence: float) -> np.ndarray:
    """Indices of the local maxima of ``x`` at least ``height`` high and
    ``prominence`` prominent, as scipy.signal.find_peaks(x, height=...,
    prominence=...) gives them (scipy.signal costs ~2 s to import, a node's
    whole start-up): a maximum is a sample, or the middle of a run of equal
    samples (the earlier of two middles), with lower neighbours on both sides,
    not at either end; its prominence is its height above the higher of the
    lowest samples on each side before a higher one (or the end).  The runs of
    equal samples are reduced to one value each and those to the turning points
    (where the lowest samples lie), and the lowest back to the nearest higher
    one is kept on a monotonic stack: linear in the turning points, a few per
    swing on a spline's speed."""
    x = np.asarray(x, dtype=np.float64)
    if len(x) < 3:
        return np.zeros(0, dtype=np.intp)
    change = np.flatnonzero(x[1:] != x[:-1])
    start = np.concatenate(([0], change + 1))
    v = x[start]
    k = np.flatnonzero((v[1:-1] > v[:-2]) & (v[1:-1] > v[2:])) + 1
    k = k[v[k] >= height]
    if not len(k):
        return np.zeros(0, dtype=np.intp)
    d = np.diff(v)
    turns = np.concatenate(([0], np.flatnonzero(d[:-1] * d[1:] < 0) + 1, [len(v) - 1]))   # ends and extrema
    values = v[turns].tolist()
    left, right = _lowest_back(values), _lowest_back(values[::-1])[::-1]
    at = np.searchsorted(turns, k)
    base = np.maximum(np.take(left, at), np.take(right, at))
    k = k[v[k] - base >= prominence]
    end = np.concatenate((change, [len(x) - 1]))
    return ((start[k] + end[k]) // 2).astype(np.intp)


def _lowest_back(values: list[float]) -> list[float]:
    """For each value, the lowest of it and the values before it back to the
    nearest one that is higher (exclusive; to the start when there is none)."""
    tops: list[float] = []      # the stack's values
    lows: list[float] = []      # of each, the lowest since the entry below it
    out = []
    for value in values:
        low = value
        while tops and tops[-1] <= value:
            tops.pop()
            below = lows.pop()
            if below < low:         # min(low, below)
                low = below
        out.append(low)
        tops.append(value)
        lows.append(low)
    return out


def swing_peaks(t: np.ndarray, speed: np.ndarray, cfg: StepConfig) -> np.ndarray:
    """Indices of swing-speed peaks on a regular grid."""
    if len(t) < 3:
        return np.zeros(0, dtype=int)
    distance = max(1, int(round(cfg.min_stride_time / (t[1] - t[0]))))
    peaks = prominent_peaks(speed, cfg.min_swing_speed, cfg.min_prominence)
    keep: list[int] = []
    for p in peaks:   # in time order, the earlier of two peaks closer than min_stride_time (causal: a
        if not keep or p - keep[-1] >= distance:   # later peak cannot undo a decided one, live or batch)
            keep.append(int(p))
    return np.asarray(keep, dtype=int)


def forward_swings(traj: SplineTrajectory, t: np.ndarray, peaks: np.ndarray) -> np.ndarray:
    """``peaks`` without those of the spline ringing back after overshooting a
    hidden stop: a peak inside a gap of the leg's observations (> MAX_STANCE_GAP)
    whose velocity points against the previous swing's (a shin swings forward;
    a turn, seen, changes the direction by less than a right angle per step), when
    the gap began within RING_REACH of that swing's peak, else against the next one
    too; the first peak has none, and is judged against the next (the spline bridging
    a standing leg's gap to its first swing bulges backwards)."""
    if len(peaks) < 2:
        return peaks
    tp = t[peaks]
    v = traj.velocity(tp)
    hidden = traj.data_gap(tp) > MAX_STANCE_GAP
    first = 1 if hidden[0] and v[0] @ v[1] < 0 else 0
    keep = [first]
    for k in range(first + 1, len(peaks)):
        against = hidden[k] and v[k] @ v[keep[-1]] < 0
        if against and _hidden_after(traj, tp[k]) - tp[keep[-1]] > RING_REACH:
            against = k + 1 >= len(peaks) or v[k] @ v[k + 1] < 0   # no overshoot to ring from: as a first one
        if not against:
            keep.append(k)
    return peaks[keep]


def _hidden_after(traj: SplineTrajectory, at: float) -> float:
    """The last observation of the leg before ``at`` (where the gap holding ``at`` begins)."""
    assert traj.data_t is not None   # data_gap found ``at`` inside a gap
    return float(traj.data_t[max(int(np.searchsorted(traj.data_t, at)) - 1, 0)])


def open_end_peaks(speed: np.ndarray, peaks: np.ndarray, cfg: StepConfig, open_start: bool,
                   open_end: bool) -> np.ndarray:
    """``peaks`` plus the first / last sample where the data start / end in a swing:
    speed there >= min_swing_speed, and a valley at least min_prominence deeper
    between it and the neighbouring peak (or the other end)."""
    n = len(speed)
    out = peaks
    if open_start and n >= 3 and speed[0] >= cfg.min_swing_speed:
        stop = int(peaks[0]) if len(peaks) else n - 1
        valley = speed[:stop + 1]
        if int(np.argmin(valley)) > 0 and speed[0] - valley.min() >= cfg.min_prominence:
            out = np.concatenate([[0], out])
    if open_end and n >= 3 and speed[-1] >= cfg.min_swing_speed:
        begin = int(peaks[-1]) if len(peaks) else 0
        valley = speed[begin:]
        if int(np.argmin(valley)) < len(valley) - 1 and speed[-1] - valley.min() >= cfg.min_prominence:
            out = np.concatenate([out, [n - 1]])
    return out.astype(int)


def rising_peak(traj: SplineTrajectory, t: np.ndarray, speed: np.ndarray, peaks: np.ndarray,
                cfg: StepConfig) -> bool:
    """Whether the last sample of ``speed`` (a live window's cut, times ``t``) lies in a
    swing that will be a swing peak after the last of ``peaks`` (P, speed v_P), with the
    valley between them, its level and the stance anchor what that peak's confirmation
    gives: the speed there is at least v_P (so min(v_P, v_next) = v_P, valley_crossings'
    level), at least SLOW_SPEED + min_prominence (a dip of the rise before its top that
    is not a peak of its own stays above SLOW_SPEED: no weight in the anchor) and
    min_prominence above the valley since P; the cut is at least min_stride_time after P
    (the peak after it is not dropped for P) and the velocity there points as P's does (a
    forward swing, not the spline ringing back: forward_swings).  A shin that has risen
    this far is in a swing that lands: the fall by min_prominence that confirms its peak."""
    n = len(speed)
    if not len(peaks) or n < 3:
        return False
    p = int(peaks[-1])
    end = float(speed[-1])
    if t[-1] - t[p] < cfg.min_stride_time or end < max(float(speed[p]), SLOW_SPEED + cfg.min_prominence):
        return False
    if end - float(np.min(speed[p:])) < cfg.min_prominence:
        return False
    v = traj.velocity(np.array([t[p], t[-1]]))
    return bool(v[0] @ v[1] > 0)


def contact_indices(speed: np.ndarray, peaks: np.ndarray) -> np.ndarray:
    """Index of the speed minimum between every two consecutive peaks (vectorised
    with a masked argmin over the padded intervals)."""
    if len(peaks) < 2:
        return np.zeros(0, dtype=int)
    starts, ends = peaks[:-1], peaks[1:]
    width = int(np.max(ends - starts)) + 1
    idx = starts[:, None] + np.arange(width)[None, :]
    valid = idx <= ends[:, None]
    vals = np.where(valid, speed[np.minimum(idx, len(speed) - 1)], np.inf)
    return starts + np.argmin(vals, axis=1)


def refine_minimum(t: np.ndarray, speed: np.ndarray, i: np.ndarray) -> np.ndarray:
    """Vertex of the parabola through samples i-1, i, i+1 (grid spacing dt)."""
    i = np.clip(i, 1, len(t) - 2)
    y0, y1, y2 = speed[i - 1], speed[i], speed[i + 1]
    denom = y0 - 2 * y1 + y2
    shift = np.where(denom > 0, 0.5 * (y0 - y2) / np.where(denom > 0, denom, 1.0), 0.0)
    return t[i] + np.clip(shift, -1.0, 1.0) * (t[1] - t[0])


def valley_centre(t: np.ndarray, speed: np.ndarray, peaks: np.ndarray, idx: np.ndarray,
                  level: float) -> np.ndarray:
    """Midpoint of the two crossings of ``v_min + level (v_peak - v_min)`` around
    each minimum (``valley_crossings``)."""
    edges = valley_crossings(t, speed, peaks, idx, level)
    return 0.5 * (edges[:, 0] + edges[:, 1])


def valley_crossings(t: np.ndarray, speed: np.ndarray, peaks: np.ndarray, idx: np.ndarray,
                     level: float) -> np.ndarray:
    """(n, 2) times where the speed, going back and forth from each minimum ``idx``
    between consecutive ``peaks``, crosses ``v_min + level (min(v_peak) - v_min)``
    (linearly interpolated between samples; a peak no higher than the level: its sample)."""
    out = np.empty((len(idx), 2))
    for k, (i, a, b) in enumerate(zip(idx, peaks[:-1], peaks[1:])):
        v_min = speed[i]
        thr = v_min + level * (min(speed[a], speed[b]) - v_min)
        above_l, above_r = np.flatnonzero(speed[a:i + 1][::-1] > thr), np.flatnonzero(speed[i:b + 1] > thr)
        if not (len(above_l) and len(above_r)):   # a peak no higher than the level: its end is the crossing
            out[k] = (t[i - int(above_l[0])] if len(above_l) else t[a],
                      t[i + int(above_r[0])] if len(above_r) else t[b])
            continue
        left = i - int(above_l[0])  # first sample above thr going back
        right = i + int(above_r[0])
        tl = t[left] + (thr - speed[left]) / (speed[left + 1] - speed[left]) * (t[left + 1] - t[left])
        tr = t[right - 1] + (thr - speed[right - 1]) / (speed[right] - speed[right - 1]) * (t[right] - t[right - 1])
        out[k] = (tl, tr)
    return out



def detect_contacts(traj: SplineTrajectory, side: str, cfg: StepConfig = StepConfig(),
                    t_from: float | None = None, t_to: float | None = None,
                    open_start: bool = True, open_end: bool = True,
                    other: SplineTrajectory | None = None, rising_end: bool = False) -> list[Contact]:
    """Foot contacts of one leg inside [t_from, t_to] (default: the whole spline).

    ``other``: the other leg's trajectory; with it, a swing shorter than
    ``min_swing_length`` but longer than ``min_step_in_place`` while the other leg
    stayed (IN_PLACE_RATIO) is a step in place (``Contact.in_place``); without it,
    or where the other leg moved alike, it lands no contact.

    ``open_start`` / ``open_end``: the spline's first / last instant is where
    the leg's data really begin / end, so a swing cut off there counts as a
    peak (module docstring); they apply only where [t_from, t_to] reaches that end.
    A gap of the leg's observations longer than MAX_BRIDGE is such an end on either
    side (observed_spans).

    ``rising_end`` (a live window's cut, never the batch): where the cut falls in the
    next swing's rise past the landing swing's speed (``rising_peak``), the cut counts
    as that swing's peak, so the stance before it is found with the time and place
    the peak's confirmation gives it (its events may still change)."""
    lo = traj.t_start if t_from is None else max(t_from, traj.t_start)
    hi = traj.t_end if t_to is None else min(t_to, traj.t_end)
    spans = observed_spans(traj, lo, hi)
    out = []
    for k, (a, b) in enumerate(spans):
        real_end = k + 1 < len(spans) or (open_end and hi >= traj.t_end)
        out += _span_contacts(traj, side, cfg, a, b, k > 0 or (open_start and lo <= traj.t_start),
                              real_end, other, rising_end and not real_end and k + 1 == len(spans))
    return out


def observed_spans(traj: SplineTrajectory, lo: float, hi: float) -> list[tuple[float, float]]:
    """[lo, hi] cut at the leg's gaps of observations longer than MAX_BRIDGE: the
    stretches its contacts are detected in, each end at a gap a real end of the data."""
    if traj.data_t is None or len(traj.data_t) < 2:
        return [(lo, hi)]
    inside = traj.observed_between(lo, hi)
    k = np.flatnonzero(np.diff(inside) > MAX_BRIDGE)
    cuts = [lo, *(x for i in k for x in (float(inside[i]), float(inside[i + 1]))), hi]
    return [(cuts[i], cuts[i + 1]) for i in range(0, len(cuts), 2)]


def _span_contacts(traj: SplineTrajectory, side: str, cfg: StepConfig, lo: float, hi: float, real_start: bool,
                   real_end: bool, other: SplineTrajectory | None, rising_end: bool = False) -> list[Contact]:
    """detect_contacts on [lo, hi]; ``real_start`` / ``real_end``: the leg's data really begin / end there;
    ``rising_end``: hi is a live window's cut, a peak where ``rising_peak`` says so."""
    t = speed_grid(lo, hi, cfg.rate_hz)
    if len(t) < 3:
        return []
    v = traj.on_grid(t, cfg.rate_hz, 1)
    speed = np.linalg.norm(v, axis=1)
    acc = traj.on_grid(t, cfg.rate_hz, 2)
    a_t = tangential_acceleration(speed, v, acc)
    interior = forward_swings(traj, t, swing_peaks(t, speed, cfg))
    peaks = open_end_peaks(speed, interior, cfg, real_start, real_end)
    if rising_end and rising_peak(traj, t, speed, interior, cfg):
        peaks = np.append(peaks, len(speed) - 1).astype(int)
    starts = start_swings(traj, other, t, speed, peaks, cfg, real_start)
    if starts:
        peaks = np.union1d(peaks, starts).astype(int)
    start_at = {int(np.searchsorted(peaks, s)): START_FALL * float(speed[s]) for s in starts}
    idx = contact_indices(speed, peaks)
    if cfg.valley_level <= 0:
        tc = refine_minimum(t, speed, idx)
        edges = np.stack([tc, tc], axis=1)
    else:
        edges = valley_crossings(t, speed, peaks, idx, cfg.valley_level)
        tc = 0.5 * (edges[:, 0] + edges[:, 1])
    pos = traj.position(tc) if len(tc) else np.zeros((0, 2))
    sp = np.linalg.norm(traj.velocity(tc), axis=1) if len(tc) else np.zeros(0)
    gap = traj.data_gap(tc)
    found = stance_indices(t, speed, a_t, peaks, cfg.min_swing_speed, cfg.min_prominence, start_at)
    stances = [(k, f) for k, f in enumerate(found[:len(tc)]) if isinstance(f, StanceIndex)]
    f_idx = dict(stances)
    grid_p = traj.on_grid(t, cfg.rate_hz)
    events = dict(zip((k for k, _ in stances), stance_events(t, grid_p, speed, a_t, [f for _, f in stances])))
    prev = valley_before(t, speed, peaks, cfg) if len(peaks) else None
    out = []
    for k, (a, p, s_, g) in enumerate(zip(tc, pos, sp, gap)):
        e = events.get(k)
        if e is None:
            out.append(Contact(side, float(a), float(p[0]), float(p[1]), float(s_), float(g)))
            continue
        if e.fo_t - e.fc_t < MIN_STANCE:
            continue   # FC and FO together: a wobble of one swing (turning in place), not a stance
        if e.fo_t > t[peaks[k]] + STAND_DECIDED and k not in start_at:   # the foot stood: a closing contact
            if not real_end and t[-1] < t[peaks[k]] + STAND_DECIDED + PEAK_AFTER_FO:
                continue   # a live window: decided once it holds what standing_contact decides from
            stood = standing_contact(traj, side, t, speed, a_t, int(peaks[k]), cfg,
                                     valley_before(t, speed, peaks[:k + 1], cfg), False, other)
            if stood is not None:
                out += with_half_step(stood, traj, t, speed, a_t, int(peaks[k]), cfg, False, other, peaks)
                continue
            half = stop_swing(traj, other, t, speed, int(peaks[k]), cfg)
            if half is not None and not np.any((peaks > peaks[k]) & (peaks <= half[1])):
                e = until_half_step(e, f_idx[k], half[0], t, grid_p, speed, a_t)
                i_min = int(np.searchsorted(t, e.min_t))
                a = valley_centre(t, speed, np.array([peaks[k], half[0]]), np.array([i_min]), cfg.valley_level)[0]
                out += with_half_step(_stance_contact(side, a, s_, g, e, f_idx[k], t, traj, other, cfg, False),
                                      traj, t, speed, a_t, int(peaks[k]), cfg, False, other, peaks)
                continue
            two = step_in_gap(e, f_idx[k], traj, t, grid_p, speed, a_t, float(a), cfg)
            if two is not None:
                seen, hidden = (_stance_contact(side, tk, float(np.linalg.norm(traj.velocity(np.array([tk]))[0])),
                                                float(traj.data_gap(np.array([tk]))[0]), ek, fk, t, traj, other, cfg,
                                                False) for tk, ek, fk in two)
                out += [seen, replace(hidden, from_rest=False)]   # its start from standing is in the gap
                continue
        in_place = e.swing_length < cfg.min_swing_length and k not in start_at
        if in_place and not (e.swing_length >= cfg.min_step_in_place and other is not None
                             and _other_stayed(other, e, 2 * t[f_idx[k].peak] - e.fc_t, e.swing_length)):
            continue   # not progression: sway, a side swap, a pivot
        out.append(_stance_contact(side, a, s_, g, e, f_idx[k], t, traj, other, cfg, k in start_at, in_place,
                                   valley_t=(float(edges[k, 0]), float(edges[k, 1]))))
    if len(interior) and peaks[-1] == interior[-1] and isinstance(found[-1], int):
        closing = standing_contact(traj, side, t, speed, a_t, int(peaks[-1]), cfg, prev, real_end, other)
        if closing is not None:
            out += with_half_step(closing, traj, t, speed, a_t, int(peaks[-1]), cfg, real_end, other, peaks)
    out = once_per_landing(out)
    if not out:
        return out
    legs = [traj] if other is None else [traj, other]
    grid = GridEvidence.of_legs(t, speed, np.linalg.norm(acc, axis=1), other, cfg.rate_hz)
    return [with_evidence(c, legs, cfg.rate_hz, grid) for c in out]


def _stance_contact(side: str, tc: float, speed: float, gap: float, e: StanceEvents, f: StanceIndex,
                    t: np.ndarray, traj: SplineTrajectory, other: SplineTrajectory | None, cfg: StepConfig,
                    start: bool, in_place: bool = False, valley_t: tuple[float, float] = (NAN, NAN)) -> Contact:
    """The contact of a stance with its events ``e`` (``f``: its grid indices; ``start``: a
    walk's start swing landed it; ``valley_t``: the crossings its time ``tc`` is the midpoint of)."""
    return Contact(side, float(tc), e.anchor[0], e.anchor[1], float(speed), float(gap), fc_t=e.fc_t, fo_t=e.fo_t,
                   fc_width=e.fc_width, fo_width=e.fo_width, heading=e.heading, min_t=e.min_t,
                   prominence=e.prominence, fc_x=e.fc_position[0], fc_y=e.fc_position[1],
                   in_place=in_place, lift_t=e.lift_t,
                   from_rest=start or rested(traj, other, t[f.peak], cfg), swing_peak_t=float(t[f.peak]),
                   fo_mirrored_t=e.fo_mirrored, next_swing_t=float(t[f.next_peak]), valley_t=valley_t,
                   swing_top_t=e.peak_t)


def until_half_step(e: StanceEvents, f: StanceIndex, top: int, t: np.ndarray, p: np.ndarray, speed: np.ndarray,
                    a_t: np.ndarray) -> StanceEvents:
    """``e`` of a stance that ends in a closing half step (core.initiation.stop_swing: its
    speed top ``top``) instead of the next swing seconds later (a slow walker's last
    stance whose shin rolls on into the half step without resting, then a stand or a
    turn): FO where the half step's acceleration before its top was at FO_LEVEL of it
    (or its knee), the anchor and the speed minimum from the stance up to it."""
    lo = int(np.ceil(f.fc))
    if top <= lo + 1:
        return e
    grid = np.arange(len(t), dtype=float)
    acc = lo + int(np.argmax(a_t[lo:top + 1]))
    fo = float(np.interp(level_crossing(a_t, acc, lo, FO_LEVEL, forward=False, knee=True),
                         grid, t)) if a_t[acc] > 0 else float(t[acc])
    i_min = stance_minimum(speed, lo, float(np.interp(fo, t, grid)))
    return replace(with_minimum(e, t, speed, i_min, f.peak), fo_t=max(fo, e.fc_t), fo_mirrored=NAN,
                   anchor=dwell_centre(p, speed, f.peak, top, SLOW_SPEED))


def with_minimum(e: StanceEvents, t: np.ndarray, speed: np.ndarray, i_min: int, top: int) -> StanceEvents:
    """``e`` with its speed minimum at grid index ``i_min`` and its prominence below the
    landing swing's speed top ``top``."""
    return replace(e, min_t=float(t[i_min]), min_speed=float(speed[i_min]),
                   prominence=float(speed[top] - speed[i_min]))


def step_in_gap(e: StanceEvents, f: StanceIndex, traj: SplineTrajectory, t: np.ndarray, p: np.ndarray,
                speed: np.ndarray, a_t: np.ndarray, tc: float, cfg: StepConfig
                ) -> tuple[tuple[float, StanceEvents, StanceIndex], tuple[float, StanceEvents, StanceIndex]] | None:
    """A standing stance (FO more than STAND_DECIDED after its swing peak) that is two: its
    shin, observed from its FC, moved by ``min_start_length`` or more across a later gap
    of its observations (hidden_gap, before its contact ``tc``) and by ``min_swing_length``
    or more to a landing after it (a walk's first step after a turn, hidden while the
    legs' sides were in doubt).  ((t, events, index) of the stance up to the gap: FO
    unknown; (t, events, index) of the stance after it: FC at the deceleration after
    the fastest sample between the gap's end and ``tc`` (FC_LEVEL or its knee), unknown
    (NaN) where the leg only slowed after the gap), or None."""
    gap = hidden_gap(traj, e.fc_t, tc)
    if gap is None or gap[0] < e.fc_t:
        return None
    ends = traj.position(np.array(gap))
    if float(np.hypot(*(ends[1] - ends[0]))) < cfg.min_start_length:
        return None
    grid = np.arange(len(t), dtype=float)
    lo, m = int(np.searchsorted(t, gap[1])), int(np.searchsorted(t, tc))
    top = lo + int(np.argmax(speed[lo:m + 1])) if m > lo else lo
    if top <= lo or top >= m:
        at_fc, fc_t, fc_i = traj.position(np.array([tc]))[0], NAN, float(m)
    else:
        dec = top + int(np.argmin(a_t[top:m + 1]))
        fc_i = level_crossing(a_t, dec, m, FC_LEVEL, forward=True, knee=FC_KNEE)
        at_fc, fc_t = position_at(p, fc_i), float(np.interp(fc_i, grid, t))
    swing = at_fc - ends[0]
    length = float(np.hypot(*swing))
    if length < cfg.min_swing_length:
        return None
    seen_to = max(int(np.searchsorted(t, gap[0], side="right")) - 1, int(np.ceil(f.fc)))
    i0 = stance_minimum(speed, f.fc, seen_to)
    before = replace(with_minimum(e, t, speed, i0, f.peak), fo_t=NAN, fo_width=NAN, fo_mirrored=NAN,
                     anchor=dwell_centre(p, speed, f.peak, seen_to, SLOW_SPEED))
    unit = swing / max(length, 1e-9)
    after = replace(with_minimum(e, t, speed, stance_minimum(speed, fc_i, float(np.interp(e.fo_t, t, grid))), top),
                    fc_t=fc_t, fc_width=NAN, fc_position=(float(at_fc[0]), float(at_fc[1])),
                    heading=(float(unit[0]), float(unit[1])), swing_length=length, lift_t=NAN, fo_mirrored=NAN, peak_t=NAN,
                    anchor=dwell_centre(p, speed, int(np.ceil(fc_i)), f.next_peak, SLOW_SPEED))
    return (float(t[i0]), before, f), (tc, after, replace(f, peak=top))


def once_per_landing(contacts: list[Contact]) -> list[Contact]:
    """``contacts`` (one leg's) without a later one at the FC of an earlier one: one landing is
    one contact (a closing half step's landing is found both as the landing after the stance
    it left, steps.with_half_step, and as the closing contact of its own swing peak)."""
    out: list[Contact] = []
    for c in contacts:
        if not (np.isfinite(c.fc_t) and any(abs(c.fc_t - k.fc_t) < SAME_LANDING for k in out)):
            out.append(c)
    return out



def standing_contact(traj: SplineTrajectory, side: str, t: np.ndarray, speed: np.ndarray, a_t: np.ndarray,
                     peak: int, cfg: StepConfig, previous: float | None, real_end: bool,
                     other: SplineTrajectory | None = None) -> Contact | None:
    """The closing contact after the swing peak ``peak`` (closing_contact) from the
    samples up to STAND_SAMPLES after the peak, once the data reach STAND_DECIDED +
    PEAK_AFTER_FO after it without the next swing peak (or the data really end: then
    all of them); a stance whose FO comes later than STAND_DECIDED is standing, in the
    batch as in a live window, which decide it from the same samples.
    A swing shorter than ``min_swing_length`` is a step in place or nothing, as in
    detect_contacts."""
    if t[-1] < t[peak] + STAND_DECIDED + PEAK_AFTER_FO and not real_end:
        return None
    if not real_end:
        end = int(np.searchsorted(t, t[peak] + STAND_SAMPLES, side="right"))
        t, speed, a_t = t[:end], speed[:end], a_t[:end]
    c = closing_contact(traj, side, t, speed, peak, cfg, previous, a_t)
    if c is None:
        return None
    back = int(round(LOOKBACK * cfg.rate_hz))
    lo = max(peak - back, 0)
    left = traj.position(t[lo + int(np.argmin(speed[lo:peak + 1]))][None])[0]
    land_xy = (c.fc_x, c.fc_y) if np.isfinite(c.fc_x) else (c.x, c.y)   # as detect_contacts: to FC
    length = float(np.hypot(land_xy[0] - left[0], land_xy[1] - left[1]))
    if length >= cfg.min_swing_length:
        return mirrored_landing(c, t, speed, a_t, peak, lo)
    land = c.fc_t if np.isfinite(c.fc_t) else c.t
    if length < cfg.min_step_in_place or other is None or not (
            other.t_start <= 2 * t[peak] - land and land <= other.t_end
            and np.hypot(*np.subtract(*other.position(np.array([land, 2 * t[peak] - land])))) < IN_PLACE_RATIO * length):
        return None   # not progression: sway, a side swap, a pivot
    return mirrored_landing(replace(c, in_place=True), t, speed, a_t, peak, lo)


def mirrored_landing(c: Contact, t: np.ndarray, speed: np.ndarray, a_t: np.ndarray, peak: int, lo: int) -> Contact:
    """``c`` (a closing contact after the swing peak ``peak``) with, where its landing is
    hidden (no FC), FC mirrored about the peak from the swing's observed start (the FO
    rule on the acceleration from the slowest sample since ``lo`` up to the peak, as
    events.stance_indices' ``lift``): a swing is near symmetric about its speed peak;
    ``fc_inferred``, its position unknown.  Unchanged where that start is not a push-off
    (no acceleration) or the mirrored FC is not between the peak and the contact."""
    if np.isfinite(c.fc_t):
        return c
    _, lift = swing_start(speed, a_t, lo, peak)
    if lift is None:
        return c
    fc = 2.0 * float(t[peak]) - float(np.interp(lift, np.arange(len(t), dtype=float), t))
    return replace(c, fc_t=fc, fc_inferred=True) if t[peak] < fc <= c.t else c


def _other_stayed(other: SplineTrajectory, e: StanceEvents, t_left: float, length: float) -> bool:
    """The other leg moved less than IN_PLACE_RATIO x ``length`` over this swing, from
    ``t_left`` (its peak mirrored from FC) to its FC (where the other trajectory covers both)."""
    if not (other.t_start <= t_left and e.fc_t <= other.t_end):
        return False
    a, b = other.position(np.array([t_left, e.fc_t]))
    return bool(np.hypot(*(b - a)) < IN_PLACE_RATIO * length)


def rest_index(p: np.ndarray, speed: np.ndarray, cfg: StepConfig) -> int | None:
    """First index from which the leg rests, on samples from the last swing peak
    on (positions ``p``, ``speed``): speed below ``rest_speed`` there and below
    ``min_swing_speed`` from there on (a leg that swings again did not stop: a
    creeping stance of a sparsely seen leg, in a live window that ends in its
    next swing), and within ``rest_motion`` of its position ``rest_time`` later.
    Not only the first slowdown: a spline that overshoots a hidden stop slows at
    the turn of its overshoot, swings back and rests later."""
    n_rest = int(round(cfg.rest_time * cfg.rate_hz))
    calm = np.maximum.accumulate(speed[::-1])[::-1] < cfg.min_swing_speed
    cand = np.flatnonzero((speed < cfg.rest_speed) & calm)
    cand = cand[cand + n_rest < len(speed)]
    if len(cand) == 0:
        return None  # not settled yet (live), the data end too early, or it kept walking
    windows = sliding_window_view(p, n_rest + 1, axis=0)
    for chunk in np.array_split(cand, -(-len(cand) // REST_CHUNK)):  # the first rest is usually the first candidate
        w = windows[chunk]
        ok = np.flatnonzero(np.max(np.linalg.norm(w - w[:, :, -1:], axis=1), axis=1) <= cfg.rest_motion)
        if len(ok):
            return int(chunk[ok[0]])
    return None  # slowed down but kept walking


def valley_before(t: np.ndarray, speed: np.ndarray, peaks: np.ndarray, cfg: StepConfig) -> float | None:
    """Time of the speed valley before the last swing peak (the contact before
    the closing swing), from that peak alone: the midpoint of the valley at
    ``valley_level`` of the way from its minimum up to the peak (so a window cut
    before the previous peak gives the same time); None where the data begin
    inside the valley."""
    lo, hi = (int(peaks[-2]) if len(peaks) > 1 else 0), int(peaks[-1])
    i = lo + int(np.argmin(speed[lo:hi + 1]))
    if cfg.valley_level <= 0:
        return float(refine_minimum(t, speed, np.array([i]))[0]) if lo < i < hi else None
    thr = speed[i] + cfg.valley_level * (speed[hi] - speed[i])
    above = np.flatnonzero(speed[lo:i] > thr)
    if len(above) == 0:
        return None
    left = lo + int(above[-1])
    right = i + int(np.flatnonzero(speed[i:hi + 1] > thr)[0])
    tl = np.interp(thr, speed[left:left + 2][::-1], t[left:left + 2][::-1])
    tr = np.interp(thr, speed[right - 1:right + 1], t[right - 1:right + 1])
    return float(0.5 * (tl + tr))


def settle_index(p: np.ndarray, i_rest: int, i_from: int, cfg: StepConfig) -> int:
    """First index >= ``i_from`` within ``settle_distance`` of the rest position
    (``p`` ``rest_time`` after ``i_rest``), plus ``settle_delay``."""
    end = i_rest + int(round(cfg.rest_time * cfg.rate_hz))
    i_from = min(i_from, end)
    near = np.flatnonzero(np.linalg.norm(p[i_from:end + 1] - p[end], axis=1) < cfg.settle_distance)
    return min(i_from + int(near[0]) + int(round(cfg.settle_delay * cfg.rate_hz)), end)


def hidden_gap(traj: SplineTrajectory, t0: float, t1: float) -> tuple[float, float] | None:
    """The longest gap of the leg's observations, if longer than MAX_STANCE_GAP,
    that overlaps [t0, t1]: the observations either side of it."""
    d = traj.data_t
    if d is None or len(d) < 2:
        return None
    seg = d[max(int(np.searchsorted(d, t0, side="right")) - 1, 0):int(np.searchsorted(d, t1)) + 1]
    if len(seg) < 2:
        return None
    k = int(np.argmax(np.diff(seg)))
    return (float(seg[k]), float(seg[k + 1])) if seg[k + 1] - seg[k] > MAX_STANCE_GAP else None


def mirrored_swing(t: np.ndarray, p: np.ndarray, i_rest: int, first_slow: int,
                   gap: tuple[float, float] | None, previous: float | None, cfg: StepConfig) -> float:
    """Closing contact time where the spline's stop is not the leg's (samples
    from the last swing peak on): the peak mirrored about the contact before it
    (``previous``), no earlier than the gap's start (or the first slowdown) and
    no later than the settle rule from the first observation after the gap."""
    lower = gap[0] if gap is not None else float(t[first_slow])
    seen = max(i_rest, int(np.searchsorted(t, gap[1]))) if gap is not None else i_rest
    latest = float(t[settle_index(p, i_rest, seen, cfg)])
    peak = float(t[0])
    return float(np.clip(2.0 * peak - previous, lower, latest)) if previous is not None else latest


def with_half_step(stood: Contact, traj: SplineTrajectory, t: np.ndarray, speed: np.ndarray, a_t: np.ndarray,
                   peak: int, cfg: StepConfig, real_end: bool, other: SplineTrajectory | None,
                   peaks: np.ndarray) -> list[Contact]:
    """[``stood``] (the closing contact of the stance after the swing peak ``peak``), and
    the landing of the leg's closing half step after it (core.initiation.stop_swing) as
    a closing contact of its own, decided as a standing contact is: from the samples up
    to HALF_STEP_SAMPLES after the half step, once the data reach STAND_DECIDED +
    PEAK_AFTER_FO after it (or really end).  A half step whose swing is one of ``peaks``
    (detect_contacts' swing peaks: a start swing, core.initiation.start_swings) lands
    that stance's contact, not a closing one."""
    half = stop_swing(traj, other, t, speed, peak, cfg)
    if half is None or np.any((peaks > peak) & (peaks <= half[1])):
        return [stood]
    s = half[0]
    if not real_end:
        if t[-1] < t[s] + STAND_DECIDED + PEAK_AFTER_FO:
            return [stood]
        end = int(np.searchsorted(t, t[s] + HALF_STEP_SAMPLES, side="right"))
        t, speed, a_t = t[:end], speed[:end], a_t[:end]
    rest = rest_index(traj.on_grid(t[s:], cfg.rate_hz), speed[s:], cfg)
    if rest is None:
        return [stood]
    landed = half[1]
    bump = landed + int(np.argmax(speed[landed:s + rest + 1])) if s + rest >= landed else landed
    last = bump if speed[bump] >= cfg.rest_speed else s   # a landing in two humps: from the last
    landing = closing_contact(traj, stood.side, t, speed, last, cfg, stood.t, a_t, slow=True)
    if landing is None or landing.t <= stood.t:
        return [stood]
    return [stood, replace(landing, swing_peak_t=float(t[s]))]


def closing_contact(traj: SplineTrajectory, side: str, t: np.ndarray, speed: np.ndarray,
                    last_peak: int, cfg: StepConfig, previous: float | None = None,
                    a_t: np.ndarray | None = None, slow: bool = False) -> Contact | None:
    """The contact after the last swing peak when the leg then comes to rest.

    Where the spline's stop is not the leg's (its first slowdown falls in a
    gap of the leg's observations, a hidden landing, or the spline does not
    rest there: it rings after overshooting a hidden stop, or follows an outlier
    of the standing leg), the contact is the mirrored swing (``previous`` = the
    contact before the peak; module docstring).  FC, wherever the landing was observed
    (no gap: also where the shin rests only after it first slowed, a slow walker's
    stance shin rolling over its foot before the closing half step): CLOSING_FC_LEVEL after
    the strongest deceleration (``a_t``, the tangential acceleration) from the peak to the
    rest, or from a hover's last speed maximum where the shin creeps on to the rest
    (``creep_landing``).

    A leg that comes to rest ``min_swing_length`` beyond where it first slowed down,
    onwards (not back, as a spline ringing after an overshoot), made a slow step in
    between (a slow walker's last half step, its shin below ``min_swing_speed``):
    None, its rest is not this stance's; one that is leaving the rest by the end of
    REST_AVERAGE has its rest position averaged over the samples still within
    ``rest_motion`` of the rest.

    ``slow``: the swing stays below ``min_swing_speed`` (a closing half step): it
    creeps to rest, so a rest that begins after its first slow sample is still its
    own (no overshoot to mirror), unless it falls in a gap; its FC is where it
    comes to rest (its weak deceleration is no sharp mark)."""
    t, speed = t[last_peak:], speed[last_peak:]
    p = traj.on_grid(t, cfg.rate_hz)
    i = rest_index(p, speed, cfg)
    if i is None:
        return None
    j = settle_index(p, i, i, cfg)
    first_slow = int(np.flatnonzero(speed < cfg.rest_speed)[0])
    gap = hidden_gap(traj, float(t[first_slow]), float(t[j]))
    on = p[i] - p[first_slow]
    if gap is None and np.hypot(*on) >= cfg.min_swing_length and on @ traj.velocity(t[:1])[0] > 0:
        return None   # it slowed down, then stepped on below min_swing_speed: that rest is another stance's
    hidden = gap is not None or (i > first_slow and not slow)
    tc = mirrored_swing(t, p, i, first_slow, gap, previous, cfg) if hidden else float(t[j])
    anchor = max(tc, float(t[i]), gap[1] if gap is not None else -np.inf)  # the rest as seen
    if t[-1] < anchor + REST_AVERAGE[1] - 1.0 / cfg.rate_hz:
        return None  # the rest not yet seen long enough (live) or the data end too early
    near = (t >= anchor + REST_AVERAGE[0]) & (t <= anchor + REST_AVERAGE[1])
    if not near.any():
        return None
    ref = p[min(i + int(round(cfg.rest_time * cfg.rate_hz)), len(p) - 1)]
    if np.hypot(*(p[np.flatnonzero(near)[-1]] - ref)) > cfg.rest_motion:   # leaving by the average's end
        near &= np.linalg.norm(p - ref, axis=1) <= cfg.rest_motion          # (a slow step on): the rest before
    rest = p[near].mean(axis=0) if near.any() else ref
    fc, at_fc = np.nan, (np.nan, np.nan)
    if a_t is not None and gap is None:     # an observed landing: FC at its deceleration
        seg = a_t[last_peak:last_peak + i + 1]
        if slow:   # a creeping landing's deceleration is no sharp mark: FC where the shin comes to rest
            k = float(i)
        else:
            k = creep_landing(seg, speed, p, level_crossing(seg, int(np.argmin(seg)), i, CLOSING_FC_LEVEL, forward=True),
                              i, cfg)
        fc = float(np.interp(k, np.arange(len(t)), t))
        at = traj.position(np.array([fc]))[0]
        at_fc = (float(at[0]), float(at[1]))
    heading = _unit(p[i] - traj.position(np.array([max(float(t[0]) - 0.3, traj.t_start)]))[0])
    return Contact(side, tc, float(rest[0]), float(rest[1]), float(np.interp(tc, t, speed)), fc_t=fc,
                   heading=heading, fc_x=at_fc[0], fc_y=at_fc[1], swing_peak_t=float(t[0]))


SAME_LANDING = 1e-3
"""s: two contacts of one leg with FCs this close are one landing (once_per_landing)"""

CREEP = 0.1
"""m: a closing swing's shin that still travels this far from its first deceleration's FC
to its rest was still in the air there (a planted foot's shin moves on only by the
shank's rotation to vertical, 0.06 m on the walker family): its FC is the last
deceleration into the rest (``creep_landing``)"""


HOVER_EASE = 0.2
"""a closing swing's hover without a speed maximum: its speed levels off where the
deceleration has eased to this fraction of the landing's deceleration after it or less
(``hover_end``; the 20 m line's closing step of sharp normal 0.06, a walking landing's
loading-response knee 0.7 (double normal, triangle); on the family bench 0.2-0.4 give
the same events, 0.1 two fewer hovers)"""


def creep_landing(a_t: np.ndarray, speed: np.ndarray, p: np.ndarray, fc: float, rest: int,
                  cfg: StepConfig) -> float:
    """FC (fractional index) of a closing swing from its first deceleration's ``fc``: where
    the shin then creeps on ``CREEP`` or more to its ``rest``, the CLOSING_FC_LEVEL crossing after
    the strongest deceleration from the hover's end (``hover_end``) before the rest (a
    termination swing's slow hover ends in the heel strike)."""
    j = int(np.ceil(fc))
    if j >= rest or np.hypot(*(p[rest] - p[j])) < CREEP:
        return fc
    m = hover_end(a_t, speed, j, rest, cfg)
    if m is None:
        return fc
    return max(fc, level_crossing(a_t, m + int(np.argmin(a_t[m:rest + 1])), rest, CLOSING_FC_LEVEL, forward=True))


def hover_end(a_t: np.ndarray, speed: np.ndarray, j: int, rest: int, cfg: StepConfig) -> int | None:
    """Index of a closing swing's hover end in [j, rest]: its last speed maximum above
    ``rest_speed``; where the speed only levels off (no maximum), the last local maximum of
    a_t there above ``rest_speed`` with a_t >= HOVER_EASE min(a_t) (the deceleration eased
    to near zero, a_t <= 0: the speed's shoulder); None where neither."""
    top = speed_tops(speed[j:rest + 1], cfg.rest_speed)
    if not len(top):
        landing = np.minimum.accumulate(a_t[j:rest + 1][::-1])[::-1]   # the strongest deceleration from each sample on
        eased = (speed[j:rest + 1] >= cfg.rest_speed) & (a_t[j:rest + 1] >= HOVER_EASE * landing)
        top = speed_tops(np.where(eased, a_t[j:rest + 1], -np.inf), -np.inf)
    return j + int(top[-1]) if len(top) else None


SWING_WINDOW = 0.6
"""s before a contact judged as its swing when the stance it left has no FO (a closing
contact, an event-less record): a swing lasts 0.3-0.5 s"""


def swing_window(c: Contact) -> tuple[float, float]:
    """[start, end] of the swing into ``c`` and its landing: from FO of the stance it left
    (``lift_t``) to the contact time; without ``lift_t``, SWING_WINDOW before FC (else before
    the contact time)."""
    if np.isfinite(c.lift_t):
        return c.lift_t, c.t
    land = c.fc_t if np.isfinite(c.fc_t) else c.t
    return min(land, c.t) - SWING_WINDOW, c.t


def with_evidence(c: Contact, legs: Sequence[SplineTrajectory], rate_hz: float,
                  grid: GridEvidence | None = None) -> Contact:
    """``c`` with what its swing window shows of both ``legs`` (this leg's trajectory and
    the other's): the longest stretch either went unobserved, and the highest speed and
    acceleration of either on the global grid (speed_grid) inside the window
    (validity.step_problems judges them), from ``grid`` where it covers the window; and the
    gaps of this leg's observations that hold its FC and FO."""
    a, b = swing_window(c)
    peaks = grid.peaks(a, b, rate_hz) if grid is not None else None
    if peaks is None:
        peaks = (0.0, 0.0)
        for tr in legs:
            t = speed_grid(max(a, tr.t_start), min(b, tr.t_end), rate_hz)
            if len(t):
                peaks = (max(peaks[0], float(np.max(np.linalg.norm(tr.on_grid(t, rate_hz, 1), axis=1)))),
                         max(peaks[1], float(np.max(np.linalg.norm(tr.on_grid(t, rate_hz, 2), axis=1)))))
    events = (c.fc_t, c.fo_t)
    fc_gap, fo_gap = (float(g) if np.isfinite(e) else NAN for g, e in zip(legs[0].data_gap(np.array(events)), events))
    return replace(c, unseen=max(tr.longest_gap(a, b) for tr in legs), peak_speed=peaks[0],
                   peak_acceleration=peaks[1], fc_gap=fc_gap, fo_gap=fo_gap)


@dataclass(frozen=True)
class GridEvidence:
    """Both legs' speed and acceleration magnitude on one leg's grid of detect_contacts,
    the larger of the two per instant: with_evidence for every contact whose window the
    grid covers, by a slice (the same instants, so the same values)."""

    t: np.ndarray
    speed: np.ndarray
    acceleration: np.ndarray

    @classmethod
    def of_legs(cls, t: np.ndarray, speed: np.ndarray, acceleration: np.ndarray,
                other: SplineTrajectory | None, rate_hz: float) -> "GridEvidence":
        """The grid ``t`` (speed_grid at ``rate_hz``) with this leg's ``speed`` and
        ``acceleration`` and, where its span holds them, the other leg's."""
        if other is not None:
            inside = (t >= other.t_start) & (t <= other.t_end)
            if inside.any():
                ti = t[inside]
                speed, acceleration = speed.copy(), acceleration.copy()
                speed[inside] = np.maximum(speed[inside], np.linalg.norm(other.on_grid(ti, rate_hz, 1), axis=1))
                acceleration[inside] = np.maximum(acceleration[inside],
                                                  np.linalg.norm(other.on_grid(ti, rate_hz, 2), axis=1))
        return cls(t, speed, acceleration)

    def peaks(self, a: float, b: float, rate_hz: float) -> tuple[float, float] | None:
        """(highest speed, highest acceleration) at the grid's instants in [a, b] (0, 0
        when there are none); None when the grid does not cover [a, b]."""
        t = self.t
        if not len(t) or a < t[0] - 0.5 / rate_hz or b > t[-1] + 0.5 / rate_hz:
            return None
        first = int(round(t[0] * rate_hz))
        lo = max(int(np.ceil(a * rate_hz)) - first, 0)
        hi = int(np.floor(b * rate_hz)) - first + 1
        if hi <= lo:
            return 0.0, 0.0
        return float(np.max(self.speed[lo:hi])), float(np.max(self.acceleration[lo:hi]))


def _unit(d: np.ndarray) -> tuple[float, float]:
    n = float(np.hypot(d[0], d[1]))
    return (float(d[0] / n), float(d[1] / n)) if n > 1e-9 else (NAN, NAN)
