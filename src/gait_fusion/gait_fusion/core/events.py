"""Gait events of each stance from a leg's smoothed trajectory: foot contact
(FC), foot off (FO), the stance anchor and the speed minimum as a feature.

Everything is computed on the global speed grid (speed_grid) from the
spline's velocity v and acceleration a (eq. 29): the speed |v| and the
tangential acceleration a_t = v . a / |v| (the rate of change of the speed).

Swing.  A swing is a swing peak P (steps.swing_peaks: a speed maximum of at
least ``min_swing_speed`` with ``min_prominence``).  After P the shin slows
into stance; its first local speed minimum L at least ``min_prominence`` below
the peak (a_t crossing zero upwards) closes that deceleration.

FC = where the deceleration between P and L, after its peak (the minimum of
a_t), has eased to ``FC_LEVEL`` of that peak: the trailing edge of the sharp
transition that ends the swing (the floor stops the foot).  A change of the
stance's shape (a shallow, flat or double speed minimum) does not move it.
The smoothed deceleration merges the heel strike with the loading response
after it (the shin decelerates on into stance), which puts the half-height
point after the heel strike; the level is nearer the peak for that reason.
A closing contact's FC (steps.closing_contact) uses ``CLOSING_FC_LEVEL``: its
loading response brings the shin to rest, a longer tail.

FO = where the next swing's acceleration (the maximum of a_t after L, within
the ``LOOKBACK`` before the next swing peak: the push-off precedes its peak by
0.15-0.4 s, and a long stance's wobbles, a standing leg's sway, come earlier),
before its peak, was at ``FO_LEVEL`` of it, or its knee (its onset: a local minimum
of |a_t| at most ``KNEE_DEPTH`` of the peak; one on the peak's shoulder is a wiggle).

Mirrored FO.  A swing is near symmetric about its speed peak, and a leg's
consecutive swings are alike, so the next swing starts as long before its peak
as this stance's landing swing ended after its own:

    FO_mirrored = P_next - (FC - P)                                       (m)

with P, P_next the parabola-refined speed peaks.  Where the push-off merges
with the stance's own acceleration (fast walking: the smoothed a_t rises
without a knee from mid-stance to the swing peak), the level rule cannot place
FO and the double support flags it (core.double_support, which then uses
(m)); every term is known once the next swing peak is, when the stance is.

Width.  ``fc_width`` / ``fo_width``: the half width at half height of the
acceleration peak (s), the time scale over which the event is spread; the
event's time resolution.

Anchor.  The contact's position is the shin position between the two swing
peaks weighted by (1 - |v| / SLOW_SPEED)^2 where the shin is slower
(``dwell_centre``): where it dwells over the planted foot, independent of FC
and FO.

Speed minimum: the slowest instant of the stance (min_t, min_speed) and its
prominence (the drop from the landing swing's peak), reported, not an event.

Progression.  A swing that lands a contact must be progression: the shin
moves at least ``min_swing_length`` from the slowest instant in the ``LOOKBACK``
before P to its position at FC (a standing person's sway and a side swap of
the tracks, which jump by about a step width, do not).  Its direction is the
contact's ``heading``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

LOOKBACK = 1.0
"""s before a swing peak searched for the stance it leaves (its slowest
instant): longer than the swing half (0.15-0.3 s) plus the push-off, shorter
than the live window's settled part, so that a window and the batch see the
same samples."""

FC_LEVEL = 0.6
"""FC: where the landing's deceleration, after its peak, has fallen to this fraction
of the peak (the end of the sharp transition: the floor has stopped the foot).
The smoothed deceleration merges the heel strike with the loading response after
it, which moves the half-height point after the heel strike, the more so the
faster the walk.  Steady stances' mean FC error through the scan simulator at
levels 0.5 / 0.6 / 0.7 (paper noise, three LiDARs, docs/gait_fusion.md): triangle
+10 / -1 / -10 ms slow, +14 / +1 / -11 normal, +28 / +11 / -5 fast; line +15 / 0 /
-13, +25 / +9 / -6, +50 / +29 / +11.  0.7 has the smallest worst bias but puts a
walk's first contacts early (triangle, normal speed: -66 ms mean against -9 at 0.6;
the double-support walk-start tolerance of 0.12 s fails on ``double`` normal)."""
CLOSING_FC_LEVEL = 0.8
"""FC of a closing contact (steps.closing_contact, and a creeping landing's,
steps.creep_landing): the stance that comes to rest decelerates on after its heel
strike (its loading response takes the shin to rest), a longer tail than a walking
stance's; at 0.5 the last walking stance's FC came 59-66 ms late at every speed on
the triangle, at 0.8 10-37 ms (docs/gait_fusion.md)."""
FC_KNEE = False
"""FC also where the deceleration stops easing (its knee)"""
FO_LEVEL = 0.5
"""FO: where the next swing's acceleration, before its peak, was this fraction of
the peak, or its knee (its onset: the foot has left the floor).  The levels are
measured on the walker family's steady stances (bench_gait_event_rules --levels;
docs/gait_fusion.md gives the sweep): with an impact at heel strike (the
family's swing since 3bfa6c9) the smoothed deceleration's half height lies
10-30 ms after it; on a swing that eases into stance without one (the family
before 3bfa6c9) levels of 0.1 were right and 0.5 put FC ~75 ms early: the level
is the definition's sensitivity to the swing's shape."""

KNEE_DEPTH = 0.8
"""a knee (level_crossing) lies at most this fraction of the peak: a local minimum of |a_t| on
the peak's shoulder is a wiggle of the smoothed acceleration, not the phase's onset"""

IN_PLACE_RATIO = 0.33
"""a step in place: the other leg moved less than this fraction of the stepping leg"""

HALF_WIDTH_REACH = 100
"""samples either side of a peak searched for its half height (0.5 s at 200 Hz)"""

SLOW_SPEED = 0.6
"""m/s: the stance anchor weights each instant between the swing peaks by
(1 - speed / SLOW_SPEED)^2 where the shin is slower (0 faster)"""



@dataclass(frozen=True)
class StanceIndex:
    """One stance on the speed grid (module docstring): the landing swing's peak, its
    deceleration peak, FC (as a fractional index), the first minimum L, the next
    swing's acceleration peak, FO (fractional), the next swing peak."""

    peak: int
    deceleration: int
    fc: float
    first_min: int
    acceleration: int
    fo: float
    next_peak: int
    left_stance: int
    """slowest sample in the LOOKBACK before the peak (the stance the swing left)"""
    lift: float
    """FO of the stance the swing left (fractional): the FO rule on the acceleration
    from ``left_stance`` to the peak (the swing's start)"""


def tangential_acceleration(speed: np.ndarray, v: np.ndarray, acc: np.ndarray) -> np.ndarray:
    """d|v|/dt = v . a / |v| (0 where the leg is at rest)."""
    return np.einsum("ij,ij->i", v, acc) / np.maximum(speed, 1e-9)


def first_minimum(speed: np.ndarray, up: np.ndarray, peak: int, end: int, prominence: float) -> int | None:
    """First sample after ``peak`` (up to ``end``) where a_t crosses zero upwards
    (``up``: the samples where it does, sorted) at a speed at least ``prominence``
    below the peak's: the end of the landing."""
    cand = up[np.searchsorted(up, peak, side="right"):np.searchsorted(up, end, side="right")]
    hit = np.flatnonzero(speed[cand] <= speed[peak] - prominence)
    return int(cand[hit[0]]) if len(hit) else None


def level_crossing(a_t: np.ndarray, peak: int, bound: int, level: float, forward: bool,
                   knee: bool = False) -> float:
    """Fractional index where a_t, going from its peak at ``peak`` towards ``bound``
    (forward: after it; else before it), first comes within ``level`` of zero
    relative to the peak, |a_t| <= level |a_t[peak]| (linear between samples), or
    (``knee``) stops returning towards zero (a local extremum of a_t: the
    transition's knee, where the previous phase's own acceleration takes over);
    ``bound`` where neither."""
    thr = level * a_t[peak]
    seg = a_t[peak:bound + 1] if forward else a_t[bound:peak + 1][::-1]
    mag = np.abs(seg)
    below = mag <= abs(thr)
    turned = np.zeros(len(seg), dtype=bool)
    if knee:
        turned[1:-1] = (mag[1:-1] <= mag[:-2]) & (mag[1:-1] <= mag[2:]) & (mag[1:-1] <= KNEE_DEPTH * abs(a_t[peak]))
    hit = np.flatnonzero(below | turned)
    if not len(hit):
        return float(bound)
    k = int(hit[0])
    step = 1 if forward else -1
    i = peak + step * k
    if not below[k] or k == 0:
        return float(i)   # the knee itself
    j = i - step   # the neighbour on the peak's side, above the level
    d = a_t[i] - a_t[j]
    return float(i + (j - i) * (a_t[i] - thr) / d) if d != 0 else float(i)


def refine_extremum(t: np.ndarray, y: np.ndarray, i: int) -> float:
    """Vertex time of the parabola through samples i-1, i, i+1 (minimum or maximum)."""
    if i <= 0 or i >= len(t) - 1:
        return float(t[i])
    y0, y1, y2 = y[i - 1], y[i], y[i + 1]
    denom = y0 - 2 * y1 + y2
    shift = 0.5 * (y0 - y2) / denom if denom != 0 else 0.0
    return float(t[i] + np.clip(shift, -1.0, 1.0) * (t[1] - t[0]))


def half_width(t: np.ndarray, y: np.ndarray, i: int, lo: int, hi: int) -> float:
    """Half width at half height of the peak of |y| at i within [lo, hi] (s)."""
    level = 0.5 * abs(y[i])
    reach = HALF_WIDTH_REACH
    a, b = max(lo, i - reach), min(hi, i + reach)
    outside = np.abs(y[a:b + 1]) < level
    k = i - a
    before, after = np.flatnonzero(outside[:k + 1]), np.flatnonzero(outside[k:])
    left = a + (int(before[-1]) if len(before) else 0)
    right = i + (int(after[0]) if len(after) else b - i)
    return float(0.5 * (t[right] - t[left]))


def stance_indices(t: np.ndarray, speed: np.ndarray, a_t: np.ndarray, peaks: np.ndarray,
                   min_swing_speed: float, min_prominence: float,
                   start_prominence: dict[int, float] | None = None) -> list[StanceIndex | int]:
    """Per swing peak: its stance (StanceIndex), or the peak index alone where the
    leg's push-off is not (yet) in the data (the closing stance, or live: later).
    ``start_prominence``: {k: d} the k-th peak is a walk's start swing (core.initiation),
    its landing's minimum at least d below it."""
    out: list[StanceIndex | int] = []
    n = len(t)
    up = np.flatnonzero((a_t[:-1] < 0) & (a_t[1:] >= 0)) + 1
    back = int(round(LOOKBACK / (t[1] - t[0])))
    for k, p in enumerate(peaks):
        p = int(p)
        end = int(peaks[k + 1]) if k + 1 < len(peaks) else n - 1
        left, lift = swing_start(speed, a_t, max(p - back, int(peaks[k - 1]) if k > 0 else 0), p)
        m = first_minimum(speed, up, p, end, (start_prominence or {}).get(k, min_prominence))
        if m is None:
            out.append(p)
            continue
        if k + 1 >= len(peaks):
            out.append(p)   # no swing after it in the data (yet): a closing stance, or later
            continue
        dec = p + int(np.argmin(a_t[p:m + 1]))
        fc = level_crossing(a_t, dec, m, FC_LEVEL, forward=True, knee=FC_KNEE)
        push = max(m, end - back)   # the push-off into this swing, not a wobble of a long stance
        acc = push + int(np.argmax(a_t[push:end + 1]))
        fo = level_crossing(a_t, acc, m, FO_LEVEL, forward=False, knee=True)
        out.append(StanceIndex(p, dec, fc, m, acc, fo, end, left, float(left) if lift is None else lift))
    return out


def swing_start(speed: np.ndarray, a_t: np.ndarray, lo: int, peak: int) -> tuple[int, float | None]:
    """(the slowest sample in [lo, peak]: the stance the swing peaking at ``peak`` left;
    the swing's start, FO_LEVEL or the knee of its strongest acceleration before the peak,
    as a fractional index, or None where it never accelerates)."""
    left = lo + int(np.argmin(speed[lo:peak + 1]))
    rise = left + int(np.argmax(a_t[left:peak + 1]))
    return left, level_crossing(a_t, rise, left, FO_LEVEL, forward=False, knee=True) if a_t[rise] > 0 else None


def position_at(p: np.ndarray, i: float) -> np.ndarray:
    """Position (2,) at the fractional grid index ``i`` of the grid positions ``p``."""
    grid = np.arange(len(p), dtype=float)
    return np.array([np.interp(i, grid, p[:, 0]), np.interp(i, grid, p[:, 1])])


def stance_minimum(speed: np.ndarray, fc: float, fo: float) -> int:
    """Index of the slowest sample from FC to FO (fractional grid indices)."""
    lo = int(np.ceil(fc))
    hi = max(int(np.floor(fo)), lo)
    return lo + int(np.argmin(speed[lo:hi + 1]))


def dwell_centre(p: np.ndarray, speed: np.ndarray, lo: int, hi: int, v_ref: float) -> tuple[float, float]:
    """Mean shin position over the samples lo..hi weighted by (1 - speed / v_ref)^2
    where the speed is below v_ref (the stance anchor, module docstring); the
    slowest sample's position where it never is."""
    w = np.clip(1.0 - speed[lo:hi + 1] / v_ref, 0.0, None) ** 2
    if w.sum() <= 0:
        k = lo + int(np.argmin(speed[lo:hi + 1]))
        return float(p[k, 0]), float(p[k, 1])
    c = w @ p[lo:hi + 1] / w.sum()
    return float(c[0]), float(c[1])


@dataclass(frozen=True)
class StanceEvents:
    """The events of one stance (module docstring)."""

    fc_t: float
    fo_t: float
    lift_t: float
    """the swing's start: FO of the stance it left (StanceIndex.lift)"""
    fc_width: float
    fo_width: float
    anchor: tuple[float, float]
    fc_position: tuple[float, float]
    heading: tuple[float, float]
    swing_length: float
    min_t: float
    min_speed: float
    prominence: float
    fo_mirrored: float = float("nan")
    """FO as the next swing's start mirrored about its speed peak (module docstring, (m));
    NaN where the next swing is not a regular one (a closing half step, a stance split
    at a gap)"""
    peak_t: float = float("nan")
    """the landing swing's speed peak, refined by a parabola (s): continuous in the
    trajectory, where the grid sample moves by a whole sample between a live window
    and the batch"""


def mirrored_fo(t: np.ndarray, speed: np.ndarray, s: StanceIndex, fc_t: float) -> float:
    """P_next - (FC - P) (module docstring, (m)): the next swing's peak less the landing
    swing's time from its peak to FC, the peaks refined by a parabola (s)."""
    return refine_extremum(t, speed, s.next_peak) - (fc_t - refine_extremum(t, speed, s.peak))


def stance_events(t: np.ndarray, p: np.ndarray, speed: np.ndarray, a_t: np.ndarray,
                  idx: list[StanceIndex]) -> list[StanceEvents]:
    """Times, anchors and features of the stances ``idx`` from the grid samples
    (times t, positions p, speed, tangential acceleration a_t)."""
    out = []
    grid = np.arange(len(t), dtype=float)
    for s in idx:
        fc, fo, lift = np.interp([s.fc, s.fo, s.lift], grid, t)
        at_fc = position_at(p, s.fc)
        swing = at_fc - p[s.left_stance]
        length = float(np.hypot(swing[0], swing[1]))
        heading = swing / max(length, 1e-9)
        i_min = stance_minimum(speed, s.fc, s.fo)
        out.append(StanceEvents(
            float(fc), float(max(fo, fc)), float(min(lift, fc)), half_width(t, a_t, s.deceleration, s.peak, s.first_min),
            half_width(t, a_t, s.acceleration, s.first_min, s.next_peak),
            dwell_centre(p, speed, s.peak, s.next_peak, SLOW_SPEED), (float(at_fc[0]), float(at_fc[1])),
            (float(heading[0]), float(heading[1])), length, float(t[i_min]), float(speed[i_min]),
            float(speed[s.peak] - speed[i_min]), mirrored_fo(t, speed, s, float(fc)),
            refine_extremum(t, speed, s.peak)))
    return out


def speed_grid(lo: float, hi: float, rate_hz: float) -> np.ndarray:
    """The instants k / rate_hz in [lo, hi]: one global grid, so a sliding
    window samples the speed where the batch does and takes the same
    borderline decisions (a peak's height at the data's end, a valley's level)."""
    return np.arange(np.ceil(lo * rate_hz), np.floor(hi * rate_hz) + 1) / rate_hz


def speed_tops(speed: np.ndarray, floor: float) -> np.ndarray:
    """Indices of the local maxima of ``speed`` at least ``floor`` high (a sample at
    least its left neighbour and above its right one: a flat top counts once, at its end)."""
    mid = speed[1:-1]
    return np.flatnonzero((mid >= speed[:-2]) & (mid > speed[2:]) & (mid >= floor)) + 1
