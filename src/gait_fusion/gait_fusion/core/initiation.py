"""The half steps at a walk's ends: its first from standing (gait initiation) and
its last, closing beside the other foot (termination).

From standing, the first swing moves the shin by about half a step (0.2-0.4 m
on the walker family) and, at slow walking speeds, never reaches
``min_swing_speed`` (peaks of 0.3-0.5 m/s against 0.6): it is no swing peak, so
the stance it lands in had no contact.  That stance is the walk's first, and
a walkway counts it.

A start swing of leg A is accepted where all of these hold:

* it lies before one of A's swing peaks, after the previous one: the fastest
  sample in the ``LOOKBACK`` before the run of slow samples (below
  ``rest_speed``) that holds A's slowest one in the ``LOOKBACK`` before that
  peak (the stance it lands in), a local maximum of at least
  ``rest_speed``; or A's data really begin in it (the legs of a pair seen as
  one blob while standing are tracked from when they part, often in that
  swing);
* A's speed falls from it to below ``rest_speed`` by at least half of it
  (A lands and stands);
* both legs stood before it: the other leg B never reached ``min_swing_speed``
  in the ``LOOKBACK`` before it (over at least ``rest_time`` of its data; where
  A's data begin in the swing and B's in that ``LOOKBACK`` too, the pair parted
  there: from B's first sample to A's landing, ``PARTED_TIME`` of them), and A
  was slower than ``rest_speed`` for ``rest_time`` there, or its data begin there;
* B swings after it (at least ``min_swing_speed`` within the ``LOOKBACK``
  after A landed, before A's next swing peak): the person walks off, not sway or
  a shuffle of one foot;
* A was observed as it landed (no gap longer than ``MAX_START_GAP``);
* A moved at least ``min_start_length`` from the stance it left to the one it
  landed in, while B moved less than IN_PLACE_RATIO of that (a pivot turns
  both shins about their midpoint, a swap of the tracks moves both alike).

The first bout of a recording and every walk after a stand or a turn start so.
Every condition is decided from A's and B's data up to A's next swing peak,
so a live window that holds them decides as the batch does.

A walk's last step is a half step too: after A's last swing peak P, A lands and
stands while B makes its last swing, then A closes beside B with a swing that
at slow speeds stays below ``min_swing_speed`` (``stop_swing``): the first
local maximum of A's speed, at least ``rest_speed``, after A's first rest
following P and within ``STOP_REACH`` of P, after which the speed falls by
half to below ``rest_speed``, where A moved at least ``min_start_length`` from
its slowest instant since that rest to where it settles after, B stood from
the half step's peak on (below ``min_swing_speed``, moving less than
IN_PLACE_RATIO of A: B's last swing may overlap the half step's start, its
shin rotating forward before the foot lifts), A was observed as it landed and
the half step goes on along the swing before it (``HALF_STEP_ALIGNMENT``).  Its landing is the walk's
last stance (steps.detect_contacts: a closing contact).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from gait_fusion.core.events import IN_PLACE_RATIO, LOOKBACK, speed_grid, speed_tops
from gait_fusion.core.spline import SplineTrajectory

if TYPE_CHECKING:
    from gait_fusion.core.steps import StepConfig

START_FALL = 0.5
"""fraction of its speed a start swing's speed falls by into the stance it lands in"""
STOP_REACH = 2.5
"""s after A's last swing peak within which its closing half step begins (a slow
walker's: ~1.0-1.6 s, the stance A stands while B makes its last swing), so a
window that holds that peak decides it"""
HALF_STEP_ALIGNMENT = 0.7
"""cosine of the largest angle between a closing half step and the swing before it (45
deg): the feet close along the walk; a stepping turn's steps turn by 45-90 deg each"""
MAX_START_GAP = 0.3
"""s: the longest stretch of a start swing's landing (its speed peak to the stance,
0.15-0.5 s; a slow walker's creeps for up to 0.8 s) without an observation of its
leg, or ``START_COVER`` of the landing where that is longer: beyond, the spline's hump
there may be its interpolation across the gap (the far leg of a line layout hidden
behind the near one)"""
START_COVER = 0.5
"""fraction of a long landing a gap may span: observations on both sides of its middle
show the hump (a sensor's scan period quantises gaps, 0.1 s at 10 Hz, so a bound near
a multiple of it alone would flip with the scans' phase)"""


def start_swings(traj: SplineTrajectory, other: SplineTrajectory | None, t: np.ndarray, speed: np.ndarray,
                 peaks: np.ndarray, cfg: StepConfig, data_start: bool) -> list[int]:
    """Grid indices of leg A's start swings (module docstring), one at most
    before each of its swing peaks (and before the data's end where no peak
    follows); ``t``, ``speed``: A's speed grid, ``peaks`` its swing peaks (with
    the data's first sample where they begin in a swing faster than
    ``min_swing_speed``, steps.open_end_peaks), ``data_start``: the grid's first
    sample is where A's data really begin.  Where that first sample is one, it is
    returned as such."""
    if other is None or len(t) < 3:
        return []
    opened = bool(data_start and len(peaks) and peaks[0] == 0)
    ends = [int(p) for p in peaks if p > 0] or [len(t) - 1]
    out = []
    for k, first in enumerate(ends):
        after = ends[k - 1] if k else 0
        s = _start_before(traj, other, t, speed, after, first, cfg, data_start and k == 0, opened and k == 0)
        if s is not None:
            out.append(s)
    return out


def _start_before(traj: SplineTrajectory, other: SplineTrajectory, t: np.ndarray, speed: np.ndarray,
                  after: int, first: int, cfg: StepConfig, data_start: bool, opened: bool) -> int | None:
    """The start swing after grid index ``after`` (the previous swing peak, or the
    grid's first sample) whose landing stance lasts into the ``LOOKBACK`` before
    ``first`` (A's next swing peak); ``opened``: the first sample is an open-start
    peak (returned for the swing the data begin in)."""
    back = int(round(LOOKBACK * cfg.rate_hz))
    lo = max(first - back, after)
    landed = lo + int(np.argmin(speed[lo:first + 1]))   # A's stance before that peak
    b = _calm_since(speed, landed, cfg.rest_speed)
    if b is None or b <= after:
        return None
    lo = max(b - back, after)
    s = lo + int(np.argmax(speed[lo:b + 1]))
    peak = float(speed[s])
    if peak < cfg.rest_speed or peak - speed[landed] < START_FALL * peak:
        return None
    began = data_start and s <= back                    # A's data begin in it, or in the LOOKBACK before it
    if not (began or (s > after and _calm_before(speed, s, back, cfg))) \
            or not _other_stood(other, float(t[s]), cfg, float(t[b]) if began else None):
        return None
    if began and opened and bool(np.all(speed[:s + 1] >= cfg.rest_speed)):
        s = 0                                           # the swing the data begin in: its open-start peak
    t_s = float(t[s])
    n, top = _top_speed(other, max(t_s, other.t_start), min(float(t[b]) + LOOKBACK, float(t[first]), other.t_end),
                        cfg.rate_hz)
    if n < 3 or top < cfg.min_swing_speed:
        return None   # B does not walk off
    left = lo + int(np.argmin(speed[lo:s + 1]))
    if not _observed(traj, t_s, float(t[b])):
        return None   # the spline bridged it: its hump may be no swing
    a0, a1 = traj.position(np.array([t[left], t[landed]]))
    moved = float(np.hypot(*(a1 - a0)))
    if moved < cfg.min_start_length:
        return None
    b_lo, b_hi = max(float(t[left]), other.t_start), min(t_s, other.t_end)
    if b_hi > b_lo:
        b0, b1 = other.position(np.array([b_lo, b_hi]))
        if np.hypot(*(b1 - b0)) >= IN_PLACE_RATIO * moved:
            return None
    return s


def _observed(traj: SplineTrajectory, a: float, b: float) -> bool:
    """A landing on [a, b] was observed: no gap between observations longer than
    ``MAX_START_GAP`` or ``START_COVER`` of it."""
    return traj.longest_gap(a, b) <= max(MAX_START_GAP, START_COVER * (b - a))


def _calm_since(speed: np.ndarray, i: int, rest_speed: float) -> int | None:
    """First index of the run of samples slower than ``rest_speed`` that holds ``i``;
    None where ``i`` is not slow or the run begins at the first sample."""
    if speed[i] >= rest_speed:
        return None
    moving = np.flatnonzero(speed[:i + 1] >= rest_speed)
    return int(moving[-1]) + 1 if len(moving) else None


def _slow_for(speed: np.ndarray, cfg: StepConfig) -> bool:
    """``speed`` has a run of ``rest_time`` slower than ``rest_speed``."""
    need = int(round(cfg.rest_time * cfg.rate_hz))
    calm = (speed < cfg.rest_speed).astype(np.int64)
    return len(calm) >= need and int(np.max(np.convolve(calm, np.ones(need, dtype=np.int64), mode="valid"))) >= need


def _calm_before(speed: np.ndarray, s: int, back: int, cfg: StepConfig) -> bool:
    """A local maximum at ``s`` after A was slower than ``rest_speed`` for ``rest_time``
    within the ``back`` samples before it."""
    return s > 0 and speed[s] >= speed[s + 1] and _slow_for(speed[max(s - back, 0):s + 1], cfg)


def _top_speed(traj: SplineTrajectory, lo: float, hi: float, rate_hz: float) -> tuple[int, float]:
    """(grid samples in [lo, hi], the trajectory's highest speed there; -inf for none)."""
    t = speed_grid(lo, hi, rate_hz)
    return len(t), float(np.max(np.linalg.norm(traj.on_grid(t, rate_hz, 1), axis=1))) if len(t) else -np.inf


PARTED_TIME = 0.1
"""s of B's data that show B stood where both legs' data begin in the LOOKBACK before A's
start swing (the pair seen as one blob parts in it: both tracks start there, often in the
same scan): B below ``min_swing_speed`` from its first sample to A's landing."""


def _other_stood(other: SplineTrajectory, t_s: float, cfg: StepConfig, landed: float | None = None) -> bool:
    """B stayed below ``min_swing_speed`` over its data in the LOOKBACK before ``t_s``,
    at least ``rest_time`` of them; ``landed`` (A's data begin in its start swing: the
    time A lands): where B's data begin in that LOOKBACK too, over its data up to A's
    landing, at least PARTED_TIME of them."""
    if landed is not None and other.t_start > t_s - LOOKBACK:
        n, top = _top_speed(other, other.t_start, min(landed, other.t_end), cfg.rate_hz)
        return n >= int(round(PARTED_TIME * cfg.rate_hz)) and top < cfg.min_swing_speed
    n, top = _top_speed(other, max(t_s - LOOKBACK, other.t_start), min(t_s, other.t_end), cfg.rate_hz)
    return n >= int(round(cfg.rest_time * cfg.rate_hz)) and top < cfg.min_swing_speed


def rested(traj: SplineTrajectory, other: SplineTrajectory | None, t_peak: float, cfg: StepConfig) -> bool:
    """The person stood before the swing that peaks at ``t_peak``: in the LOOKBACK before
    it, this leg was slower than ``rest_speed`` for ``rest_time`` (or from the start of its
    data there, or it did not move by ``rest_motion`` from there to the swing's start -- the
    spline's first samples can be faster: a standing pair seen as one blob is tracked from
    when its legs part) and
    the other leg never reached ``min_swing_speed`` (over at least ``rest_time`` of it that
    its trajectory covers).  In walking the other leg swings in this leg's stance, within a
    step time (0.4-0.8 s; a 0.3 m/s shuffle: 1.1 s, beyond the LOOKBACK, but its own
    stance moves)."""
    if other is None:
        return False
    lo = max(t_peak - LOOKBACK, traj.t_start)
    t = speed_grid(lo, t_peak, cfg.rate_hz)
    need = int(round(cfg.rest_time * cfg.rate_hz))
    seen = t[(t >= other.t_start) & (t <= other.t_end)]
    if len(t) < 2 or len(seen) < need:
        return False
    speed = np.linalg.norm(traj.on_grid(t, cfg.rate_hz, 1), axis=1)
    began = traj.t_start > t_peak - LOOKBACK and (   # calm, or unmoved, from its first sample on
        speed[0] < cfg.rest_speed or _unmoved(traj, float(t[0]), float(t[int(np.argmin(speed))]), cfg.rest_motion))
    if not began and not _slow_for(speed, cfg):
        return False
    return bool(np.max(np.linalg.norm(other.on_grid(seen, cfg.rate_hz, 1), axis=1)) < cfg.min_swing_speed)


def _unmoved(traj: SplineTrajectory, a: float, b: float, tolerance: float) -> bool:
    """The trajectory's positions at ``a`` and ``b`` lie within ``tolerance`` of each other."""
    pa, pb = traj.position(np.array([a, b]))
    return bool(np.hypot(*(pb - pa)) <= tolerance)


def stop_swing(traj: SplineTrajectory, other: SplineTrajectory | None, t: np.ndarray, speed: np.ndarray,
               peak: int, cfg: StepConfig) -> tuple[int, int] | None:
    """(grid index of A's closing half step after its swing peak ``peak``, the index
    where it has landed) or None (module docstring)."""
    if other is None:
        return None
    back = int(round(LOOKBACK * cfg.rate_hz))
    slow = np.flatnonzero(speed[peak:] < cfg.rest_speed)
    if not len(slow):
        return None
    rest = peak + int(slow[0])
    reach = min(int(np.searchsorted(t, t[peak] + STOP_REACH, side="right")), len(t) - 2)
    seg = speed[rest:reach + 1]
    if len(seg) < 3:
        return None
    tops = rest + speed_tops(seg, cfg.rest_speed)
    for s in tops.tolist():
        top = float(speed[s])
        if top >= cfg.min_swing_speed:
            return None   # a swing: no half step
        low = np.flatnonzero(speed[s:] < min(cfg.rest_speed, (1.0 - START_FALL) * top))
        if not len(low):
            continue
        landed = s + int(low[0])
        lo = max(s - back, rest)
        left = lo + int(np.argmin(speed[lo:s + 1]))
        end = min(landed + int(round(cfg.rest_time * cfg.rate_hz)), len(t) - 1)
        settled = landed + int(np.argmin(speed[landed:end + 1]))
        a0, a1 = traj.position(np.array([t[left], t[settled]]))
        moved = float(np.hypot(*(a1 - a0)))
        if moved < cfg.min_start_length or not _observed(traj, float(t[s]), float(t[landed])):
            continue
        along = traj.velocity(t[peak:peak + 1])[0]
        if (a1 - a0) @ along < HALF_STEP_ALIGNMENT * moved * float(np.hypot(*along)):
            return None   # not along the walk: a step of a turn
        b_lo, b_hi = max(float(t[s]), other.t_start), min(float(t[settled]), other.t_end)
        if b_hi <= b_lo:
            return None
        b0, b1 = other.position(np.array([b_lo, b_hi]))
        if _top_speed(other, b_lo, b_hi, cfg.rate_hz)[1] >= cfg.min_swing_speed \
                or np.hypot(*(b1 - b0)) >= IN_PLACE_RATIO * moved:
            return None   # B moved too: a turn, a swap of the tracks, walking on
        return s, landed
    return None
