"""Per-step plausibility: a step whose numbers no human walk produces is flagged
with the reason, and kept out of the walking statistics, instead of averaged in.

Bounds (overground walking of adults, slow to fast, including pathological gait):

* step length in [-0.05, 1.2] m and stride length <= 2.2 m: comfortable steps are
  0.5-0.8 m, the fastest walking strides ~1.9-2.0 m (Oberg, Karsznia & Oberg
  1993; Hollman et al. 2011 normative data); a clearly negative step is a side
  swap or a foot seen on the wrong leg, not a step (crossover steps stay within a
  few cm behind);
* step time in [0.2, 2.5] s: cadence 24-300 steps/min spans a shuffle to a run's
  onset (walking cadence 60-140 steps/min);
* stride speed (stride length / stride time) <= 2.5 m/s: the walk-run transition
  lies near 2.0-2.2 m/s (Hreljac 1995);
* step width <= 0.45 m: base of support is 0.05-0.3 m even in unsteady gait;
* footprint inside the walkway (when one is configured), with a margin;
* during the swing into the contact (steps.swing_window) no leg went unobserved
  longer than steps.MAX_STANCE_GAP (the spline bridged a gap: a contact or a side
  swap may hide in it; on the walker family such steps err ~6x more,
  docs/gait_fusion.md), no leg moved faster than 7 m/s (the shin's swing peak is
  ~2.5-2.8x the walking speed, and walking ends near 2.2 m/s) and none accelerated
  at more than 80 m/s^2 (the shank's terminal-swing deceleration, ~100-150
  rad/s^2 at 0.3 m, plus its centripetal part: ~50 m/s^2 at the fastest walk);
* no second walker in view of a sensor during the step (:func:`several_people`: the
  leg detectors' count of people; its legs may have been taken for the walker's).

The limits are deliberately wide: they reject tracking failures (a spline
bridging a gap at 14 m/s, a swap making a step negative), not unusual walkers.
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from gait_fusion.core.steps import MAX_STANCE_GAP
from leg_detector.detection.walkway import inside_polygon


@dataclass(frozen=True)
class PlausibleStep:
    """Bounds of a plausible walking step (m, s, m/s)."""

    min_step_length: float = -0.05
    max_step_length: float = 1.2
    max_stride_length: float = 2.2
    min_step_time: float = 0.2
    max_step_time: float = 2.5
    max_stride_speed: float = 2.5
    max_step_width: float = 0.45
    walkway_margin: float = 0.15
    max_unseen_time: float = MAX_STANCE_GAP
    max_leg_speed: float = 7.0
    max_leg_acceleration: float = 80.0


def _outside(v: np.ndarray, lo: float, hi: float) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        return np.isfinite(v) & ((v < lo) | (v > hi))


def step_problems(columns: Mapping[str, np.ndarray], walkway: np.ndarray | None = None,
                  bounds: PlausibleStep = PlausibleStep()) -> np.ndarray:
    """Per step, '' when plausible, else the first reason it is not (object array).

    ``columns``: step_length, stride_length, step_time, stride_time, step_width,
    foot_x, foot_y, and unseen_time, peak_leg_speed, peak_leg_acceleration where known
    (NaN = undefined, which is not a problem here); ``walkway``:
    (k, 2) polygon in the reference frame, or None / empty."""
    n = len(next(iter(columns.values()))) if columns else 0
    why = np.full(n, "", dtype=object)
    b = bounds
    step_len, stride_len = columns["step_length"], columns["stride_length"]
    step_t, stride_t = columns["step_time"], columns["stride_time"]
    with np.errstate(invalid="ignore", divide="ignore"):
        speed = np.where(stride_t > 0, stride_len / stride_t, np.nan)
    checks = [                            # in order of precedence: the first that fires names the problem
        (_outside(step_len, b.min_step_length, b.max_step_length),
         f"implausible step length (outside {b.min_step_length}-{b.max_step_length} m)"),
        (_outside(stride_len, -np.inf, b.max_stride_length),
         f"implausible stride length (> {b.max_stride_length} m)"),
        (_outside(step_t, b.min_step_time, b.max_step_time),
         f"implausible step time (outside {b.min_step_time}-{b.max_step_time} s)"),
        (_outside(speed, -np.inf, b.max_stride_speed), f"implausible speed (> {b.max_stride_speed} m/s)"),
        (_outside(columns["step_width"], -np.inf, b.max_step_width),
         f"implausible step width (> {b.max_step_width} m)"),
    ]
    if "unseen_time" in columns:
        checks += [
            (_outside(columns["peak_leg_speed"], -np.inf, b.max_leg_speed),
             f"implausible leg speed (> {b.max_leg_speed:g} m/s: a tracking failure)"),
            (_outside(columns["peak_leg_acceleration"], -np.inf, b.max_leg_acceleration),
             f"implausible leg acceleration (> {b.max_leg_acceleration:g} m/s^2: a tracking failure)"),
            (_outside(columns["unseen_time"], -np.inf, b.max_unseen_time),
             f"gap bridged (a leg unseen > {b.max_unseen_time:g} s during the swing)"),
        ]
    if walkway is not None and len(walkway) >= 3:
        checks.append((_off_walkway(columns, walkway, b.walkway_margin), "footprint off the walkway"))
    for bad, reason in checks:
        why[bad & (why == "")] = reason
    return why


def _off_walkway(columns: Mapping[str, np.ndarray], walkway: np.ndarray, margin: float) -> np.ndarray:
    """Footprints farther than ``margin`` outside the polygon (NaN footprints are not judged)."""
    xy = np.column_stack((columns["foot_x"], columns["foot_y"]))
    known = np.all(np.isfinite(xy), axis=1)
    off = np.zeros(len(xy), dtype=bool)
    if not known.any():
        return off
    pts = xy[known]
    poly = np.asarray(walkway, dtype=np.float64).reshape(-1, 2)
    inside = inside_polygon(pts, poly)
    near = np.array([_distance_to_polygon(p, poly) <= margin for p in pts])
    off[known] = ~(inside | near)
    return off


def _distance_to_polygon(p: np.ndarray, poly: np.ndarray) -> float:
    a, b = poly, np.roll(poly, -1, axis=0)
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0.0, 1.0)
    return float(np.min(np.hypot(*(a + t[:, None] * ab - p).T)))


SEVERAL_STEP = 0.6
"""s: the stretch before a contact judged when its step time is unknown (a step's duration)"""


def several_people(t: np.ndarray, step_time: np.ndarray, spans: Iterable[Sequence[float]]) -> np.ndarray:
    """Per step (contact times ``t``, step times ``step_time``; NaN: SEVERAL_STEP), 1 when a
    stretch of ``spans`` ([first, last] times a sensor saw a second walker beside the
    walker) overlaps the step [t - step_time, t], else 0."""
    t = np.asarray(t, dtype=np.float64)
    dur = np.asarray(step_time, dtype=np.float64)
    start = t - np.where(np.isfinite(dur) & (dur > 0), dur, SEVERAL_STEP)
    out = np.zeros(len(t), dtype=np.int64)
    for a, b in spans:
        out |= (start <= b) & (t >= a)
    return out
