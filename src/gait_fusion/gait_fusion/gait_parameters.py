"""Spatio-temporal gait parameters from foot contacts, with GAITRite's
definitions (../shared/reference/gait-background.md section 1.2), the contact
point (shin centre at the speed minimum) standing in for the heel centre.

Per contact i of one foot, with j the previous contact of the opposite foot
and p the previous contact of the same foot:

* line of progression (LoP) of the step: the line through the opposite foot's
  contacts around i (j and the next opposite contact; j's predecessor and j at
  the end of a walk; the own stride p -> i when the opposite foot has one contact);
* step length: (c_i - c_j) projected on the LoP (negative if behind);
* stride length: |c_i - c_p| (along its own LoP);
* step time t_i - t_j, stride time t_i - t_p;
* step width: perpendicular distance of c_i from the LoP through the opposite contacts.

Undefined values are NaN; a length involving an interpolated contact (its
stance unseen, steps.Contact.interpolated) is NaN, its times are kept; in particular when the opposite foot has no contact
between p and i (a missed contact), the step is undefined rather than two steps long.  Over a walk: ambulation time (first to last
contact), cadence (steps/min), walking distance (first to last contact, along
the progression of each step), speed = distance / ambulation time.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from gait_fusion.steps import Contact

NAN = float("nan")


@dataclass(frozen=True)
class StepParameters:
    side: str
    t: float
    x: float
    y: float
    step_length: float
    stride_length: float
    step_time: float
    stride_time: float
    step_width: float

    def as_dict(self) -> dict[str, float | str]:
        return asdict(self)


FIELDS = tuple(StepParameters.__dataclass_fields__)


def _unit(v: np.ndarray) -> np.ndarray | None:
    n = float(np.hypot(*v))
    return v / n if n > 1e-9 else None


def _progression(c: np.ndarray, contra: list[np.ndarray], own_prev: np.ndarray | None,
                 j: int) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(direction, a point on the line) of the LoP of the opposite foot around index j."""
    if j + 1 < len(contra):
        a, b = contra[j], contra[j + 1]
    elif j >= 1:
        a, b = contra[j - 1], contra[j]
    else:
        a, b = None, None
    d = _unit(b - a) if a is not None else None
    if d is not None:
        return d, a
    if own_prev is not None:
        return _unit(c - own_prev), None
    return None, None


def step_parameters(contacts: Sequence[Contact]) -> list[StepParameters]:
    """Parameters of every contact (both feet), in time order."""
    ordered = sorted(contacts, key=lambda k: k.t)
    by_side: dict[str, list[Contact]] = {}
    for k in ordered:
        by_side.setdefault(k.side, []).append(k)
    out = []
    for k in ordered:
        c = np.array([k.x, k.y])
        own = by_side[k.side]
        i_own = own.index(k)
        prev = own[i_own - 1] if i_own > 0 else None
        other = [s for s in by_side if s != k.side]
        contra = by_side[other[0]] if other else []
        contra_xy = [np.array([m.x, m.y]) for m in contra]
        before = [i for i, m in enumerate(contra) if m.t < k.t]
        prev_xy = np.array([prev.x, prev.y]) if prev is not None else None
        stride_length = float(np.hypot(*(c - prev_xy))) if prev is not None and not (
            k.interpolated or prev.interpolated) else NAN
        stride_time = k.t - prev.t if prev is not None else NAN
        step_length = step_time = step_width = NAN
        if before and (prev is None or contra[before[-1]].t > prev.t):  # feet alternate: a real step
            j = before[-1]
            d, a = _progression(c, contra_xy, prev_xy, j)
            if d is not None and not (k.interpolated or contra[j].interpolated):
                step_length = float((c - contra_xy[j]) @ d)
                if a is not None:
                    r = c - a
                    step_width = float(abs(r[0] * d[1] - r[1] * d[0]))
            step_time = k.t - contra[j].t
        out.append(StepParameters(k.side, k.t, k.x, k.y, step_length, stride_length,
                                  step_time, stride_time, step_width))
    return out


@dataclass(frozen=True)
class WalkSummary:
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
        return asdict(self)


def _nanmean(v: list[float]) -> float:
    a = np.asarray(v, dtype=float)
    a = a[np.isfinite(a)]
    return float(a.mean()) if len(a) else NAN


def walking_distance(steps: Sequence[StepParameters]) -> float:
    """First to last contact: the sum of the projected advances of every step
    (equals the straight first-to-last distance along a straight walk, and does
    not need the feet to alternate)."""
    ordered = sorted(steps, key=lambda s: s.t)
    if len(ordered) < 2:
        return NAN
    xy = np.array([[s.x, s.y] for s in ordered])
    seg = np.diff(xy, axis=0)
    # local progression direction: the chord over two steps (one stride) around each step
    lead = np.vstack([xy[2:] - xy[:-2], (xy[-1] - xy[max(0, len(xy) - 3)])[None]])
    norm = np.linalg.norm(lead, axis=1, keepdims=True)
    d = np.where(norm > 1e-9, lead / np.where(norm > 1e-9, norm, 1.0), 0.0)
    return float(np.sum(np.einsum("ij,ij->i", seg, d)))


def summarise(steps: Sequence[StepParameters], side: str | None = None) -> WalkSummary:
    """Summary over both feet, or over one side (``side``; cadence counted as
    steps/min of both feet = 2 x that side's strides/min)."""
    chosen = [s for s in steps if side is None or s.side == side]
    n = len(chosen)
    if n == 0:
        return WalkSummary(0, NAN, NAN, NAN, NAN, NAN, NAN, NAN, NAN)
    t = np.array([s.t for s in chosen])
    span = float(t.max() - t.min()) if n > 1 else NAN
    per_step = 1 if side is None else 2
    cadence = 60.0 * per_step * (n - 1) / span if n > 1 and span > 0 else NAN
    if side is None:
        dist = walking_distance(chosen)
    else:
        xy = np.array([[s.x, s.y] for s in sorted(chosen, key=lambda s: s.t)])
        dist = float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1))) if n > 1 else NAN
    speed = dist / span if n > 1 and span > 0 else NAN
    return WalkSummary(n, span, cadence, dist, speed, _nanmean([s.step_length for s in chosen]),
                       _nanmean([s.stride_length for s in chosen]), _nanmean([s.step_time for s in chosen]),
                       _nanmean([s.step_width for s in chosen]))
