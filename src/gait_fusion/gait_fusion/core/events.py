"""Gait events of each stance from a leg's smoothed trajectory: foot contact
(FC), foot off (FO), the stance anchor and the speed minimum as a feature.

Everything is computed on the global speed grid (steps.speed_grid) from the
spline's velocity v and acceleration a (eq. 29): the speed |v| and the
tangential acceleration a_t = v . a / |v| (the rate of change of the speed).

Swing.  A swing is a swing peak P (steps.swing_peaks: a speed maximum of at
least ``min_swing_speed`` with ``min_prominence``).  After P the shin slows
into stance; its first local speed minimum L at least ``min_prominence`` below
the peak (a_t crossing zero upwards) closes that deceleration.

FC = the instant of the strongest deceleration between P and L (the minimum
of a_t: the foot is stopped by the floor at the end of swing).  It is the
extremum of a sharp peak (|a_t| ~5-15 m/s^2 within ~0.1 s), so its time does
not move when the shape of the stance (a shallow, flat or double speed minimum)
changes: a shallow stance minimum makes a level crossing of the speed slide by
tens of ms, the acceleration peak stays put.

FO = the instant of the strongest acceleration into the next swing (the
maximum of a_t after L), confirmed at R, the first instant after L at which the
speed is at least ``min_swing_speed`` and a_t has fallen back to half its
maximum since L (the push-off is over: the shin is in swing).  FO is decided
from data up to R, before the next swing peak, and a mid-stance wobble (a
rise of the speed below ``min_swing_speed``) never confirms a push-off.

Width.  ``fc_width`` / ``fo_width``: the half width at half height of the
acceleration peak (s), the time scale over which the event is spread; the
event's time resolution.

Anchor.  The contact's position is the time mean of the shin position over
[FC, FO] (the stance).  It is an integral: a change of the stance's speed
profile inside the stance moves it only through the end points, by
(p(FO) - anchor) dt / T_stance ~ 0.2 m/s x dt, against the full stance speed
x dt for a point at one instant (the level-crossing contact).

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

from gait_fusion.core.spline import SplineTrajectory

LOOKBACK = 1.0
"""s before a swing peak searched for the stance it leaves (its slowest
instant): longer than the swing half (0.15-0.3 s) plus the push-off, shorter
than the live window's settled part, so that a window and the batch see the
same samples."""

FC_LEVEL = 0.3
"""FC: where the deceleration after its peak has fallen to this fraction of the peak
(the end of the landing's sharp transition; the family's heel strikes sit 10-15 %
of a stance after the deceleration peak, at 15-30 % of its height)"""

ANCHOR_SAMPLES = 65
"""samples of the stance averaged for the anchor (a 0.4-1 s stance: 6-16 ms apart)"""
ANCHOR_WEIGHTS = np.sin(np.pi * np.linspace(0.0, 1.0, ANCHOR_SAMPLES)) ** 2
ANCHOR_WEIGHTS /= ANCHOR_WEIGHTS.sum()
"""Hann window over [FC, FO]: zero at the events, so a shift of FC or FO moves the
anchor only through the stretch of the window, not through the fast shin at the
stance's ends"""


@dataclass(frozen=True)
class StanceIndex:
    """One stance on the speed grid: swing peak, FC, first minimum L, FO, push-off confirmation R."""

    peak: int
    fc: int
    first_min: int
    fo: int
    confirmed: int
    left_stance: int
    """slowest sample in the LOOKBACK before the peak (the stance the swing left)"""


def tangential_acceleration(speed: np.ndarray, v: np.ndarray, acc: np.ndarray) -> np.ndarray:
    """d|v|/dt = v . a / |v| (0 where the leg is at rest)."""
    return np.einsum("ij,ij->i", v, acc) / np.maximum(speed, 1e-9)


def first_minimum(speed: np.ndarray, a_t: np.ndarray, peak: int, end: int, prominence: float) -> int | None:
    """First sample after ``peak`` (up to ``end``) where a_t crosses zero upwards
    at a speed at least ``prominence`` below the peak's: the end of the landing."""
    seg_a = a_t[peak:end + 1]
    ok = (seg_a[:-1] < 0) & (seg_a[1:] >= 0) & (speed[peak + 1:end + 1] <= speed[peak] - prominence)
    hit = np.flatnonzero(ok)
    return peak + int(hit[0]) + 1 if len(hit) else None


def landing_end(a_t: np.ndarray, peak: int, end: int, level: float) -> int:
    """First sample after the deceleration peak ``peak`` (up to ``end``) where the
    deceleration has fallen to ``level`` of the peak's: the end of the landing."""
    hit = np.flatnonzero(a_t[peak:end + 1] >= level * a_t[peak])
    return peak + int(hit[0]) if len(hit) else end


def push_off(speed: np.ndarray, a_t: np.ndarray, start: int, end: int, min_swing_speed: float
             ) -> tuple[int, int] | None:
    """(FO, R) after ``start``: R the first sample with speed >= min_swing_speed and
    a_t <= half its running maximum since ``start``; FO the maximum of a_t up to R."""
    seg = a_t[start:end + 1]
    run = np.maximum.accumulate(seg)
    ok = (speed[start:end + 1] >= min_swing_speed) & (run > 0) & (seg <= 0.5 * run)
    hit = np.flatnonzero(ok)
    if not len(hit):
        return None
    r = start + int(hit[0])
    return start + int(np.argmax(a_t[start:r + 1])), r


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
    inside = np.abs(y[lo:hi + 1]) >= level
    k = i - lo
    left = k - (np.flatnonzero(~inside[:k + 1][::-1])[0] if np.any(~inside[:k + 1]) else k)
    right = k + (np.flatnonzero(~inside[k:])[0] if np.any(~inside[k:]) else len(inside) - 1 - k)
    return float(0.5 * (t[lo + right] - t[lo + left]))


def stance_indices(t: np.ndarray, speed: np.ndarray, a_t: np.ndarray, peaks: np.ndarray,
                   min_swing_speed: float, min_prominence: float) -> list[StanceIndex | int]:
    """Per swing peak: its stance (StanceIndex), or the peak index alone where the
    leg's push-off is not (yet) in the data (the closing stance, or live: later)."""
    out: list[StanceIndex | int] = []
    n = len(t)
    back = int(round(LOOKBACK / (t[1] - t[0])))
    for k, p in enumerate(peaks):
        p = int(p)
        end = int(peaks[k + 1]) if k + 1 < len(peaks) else n - 1
        lo = max(p - back, int(peaks[k - 1]) if k > 0 else 0)
        left = lo + int(np.argmin(speed[lo:p + 1]))
        m = first_minimum(speed, a_t, p, end, min_prominence)
        if m is None:
            out.append(p)
            continue
        peak_dec = p + int(np.argmin(a_t[p:m + 1]))
        fc = landing_end(a_t, peak_dec, m, FC_LEVEL)
        po = push_off(speed, a_t, m, end, min_swing_speed)
        if po is None:
            out.append(p)
            continue
        out.append(StanceIndex(p, fc, m, po[0], po[1], left))
    return out


@dataclass(frozen=True)
class StanceEvents:
    """The events of one stance (module docstring)."""

    fc_t: float
    fo_t: float
    fc_width: float
    fo_width: float
    anchor: tuple[float, float]
    fc_position: tuple[float, float]
    heading: tuple[float, float]
    swing_length: float
    min_t: float
    min_speed: float
    prominence: float


def stance_events(traj: SplineTrajectory, t: np.ndarray, speed: np.ndarray, a_t: np.ndarray,
                  idx: list[StanceIndex]) -> list[StanceEvents]:
    """Times, anchors and features of the stances ``idx`` (vectorised over the stances for the spline calls)."""
    if not idx:
        return []
    fc = np.array([refine_extremum(t, a_t, s.fc) for s in idx])
    fo = np.array([refine_extremum(t, a_t, s.fo) for s in idx])
    fo = np.maximum(fo, fc + 1e-3)
    u = np.linspace(0.0, 1.0, ANCHOR_SAMPLES)
    ts = fc[:, None] + (fo - fc)[:, None] * u[None, :]
    p = traj.position(np.concatenate([ts.ravel(), fc, t[[s.left_stance for s in idx]]]))
    n = len(idx)
    stance = p[:n * ANCHOR_SAMPLES].reshape(n, ANCHOR_SAMPLES, 2)
    anchor = np.einsum("k,nkc->nc", ANCHOR_WEIGHTS, stance)
    at_fc, left = p[n * ANCHOR_SAMPLES:n * ANCHOR_SAMPLES + n], p[n * ANCHOR_SAMPLES + n:]
    swing = at_fc - left
    length = np.linalg.norm(swing, axis=1)
    heading = swing / np.maximum(length, 1e-9)[:, None]
    out = []
    for k, s in enumerate(idx):
        i_min = s.fc + int(np.argmin(speed[s.fc:s.fo + 1]))
        out.append(StanceEvents(
            float(fc[k]), float(fo[k]), half_width(t, a_t, s.fc, s.peak, s.first_min),
            half_width(t, a_t, s.fo, s.first_min, s.confirmed), (float(anchor[k, 0]), float(anchor[k, 1])),
            (float(at_fc[k, 0]), float(at_fc[k, 1])), (float(heading[k, 0]), float(heading[k, 1])),
            float(length[k]), float(t[i_min]), float(speed[i_min]), float(speed[s.peak] - speed[i_min])))
    return out
