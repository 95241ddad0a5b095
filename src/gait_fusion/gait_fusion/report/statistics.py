"""Trial statistics of a session, per bout and for the whole session, per side
and both: mean, SD, CV of every parameter; left/right symmetry; the steps used
and the ones left out, with the reason.

A row (stance) enters a parameter's statistics when it is not a turn step
and the value is defined.  Variability: SD with n - 1, CV = 100 SD / mean (%).
Symmetry of a parameter with side means L and R (Robinson et al. 1987, Arch.
Phys. Med. Rehabil. 68:7):

    ratio = L / R
    symmetry index SI = 100 (L - R) / (0.5 (L + R))    (%; 0 = symmetric)

Per bout (non-turn steps, in time order): ambulation time = last - first
contact, cadence = 60 (steps - 1) / ambulation time (steps/min), distance =
gait_fusion.core.gait_parameters.walking_distance of the contacts, velocity =
distance / ambulation time.
"""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np

from gait_fusion.core.gait_parameters import walking_distance
from gait_fusion.core.validity import step_problems
from gait_fusion.report.phases import PERCENT_KEYS, PHASE_KEYS, Phases
from gait_fusion.report.steptable import StepTable

PARAMETERS: dict[str, tuple[str, str]] = {
    "step_length": ("m", "step length"),
    "stride_length": ("m", "stride length"),
    "step_width": ("m", "step width (base of support)"),
    "step_time": ("s", "step time"),
    "stride_time": ("s", "stride time"),
    "cycle_time": ("s", "gait cycle time (FC to FC)"),
    "stance_time": ("s", "stance"),
    "swing_time": ("s", "swing"),
    "single_support": ("s", "single support"),
    "initial_double_support": ("s", "initial double support"),
    "terminal_double_support": ("s", "terminal double support"),
    "double_support": ("s", "double support"),
    **{k: ("%", f"{k[:-4].replace('_', ' ')} (% of cycle)") for k in PERCENT_KEYS},
}
"""every parameter with statistics: key -> (unit, label)"""
STEP_VALUE_KEYS = ("step_length", "stride_length", "step_width", "step_time", "stride_time")
SYMMETRY_KEYS = ("step_length", "step_time", "stance_time", "swing_time")
GROUPS = ("left", "right", "both")

EXCLUDED_TURN = "turn"
EXCLUDED_NO_STEP = "no step (first contact of a bout, or after a missed contact)"
EXCLUDED_NO_LENGTH = "step length undefined (contact not seen)"
EXCLUDED_NO_BOUT = "outside a walking bout"
EXCLUDED_SEVERAL = "several people in view (the legs may be another person's)"


@dataclass(frozen=True)
class Described:
    """n, mean, SD (n - 1) and CV (%) of one parameter."""

    n: int
    mean: float
    sd: float
    cv: float

    def as_dict(self) -> dict[str, float | int]:
        """JSON-ready fields."""
        return {"n": self.n, "mean": self.mean, "sd": self.sd, "cv": self.cv}


def describe(values: np.ndarray) -> Described:
    """n, mean, SD, CV of the finite values."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    n = len(v)
    mean = float(v.mean()) if n else math.nan
    sd = float(v.std(ddof=1)) if n >= 2 else math.nan
    cv = 100.0 * sd / abs(mean) if n >= 2 and mean != 0 else math.nan
    return Described(n, mean, sd, cv)


def symmetry(left: float, right: float) -> dict[str, float]:
    """Ratio L/R and symmetry index 100 (L - R) / (0.5 (L + R)) (%)."""
    ratio = left / right if right != 0 else math.nan
    half = 0.5 * (left + right)
    return {"left": left, "right": right, "ratio": ratio,
            "symmetry_index_pct": 100.0 * (left - right) / half if half != 0 else math.nan}


def parameter_columns(table: StepTable, phases: Phases) -> dict[str, np.ndarray]:
    """Every PARAMETERS column per row (stance) of the table."""
    cols = {k: table[k] for k in STEP_VALUE_KEYS}
    cols.update({k: phases[k] for k in PHASE_KEYS + PERCENT_KEYS})
    return cols


def exclusion(table: StepTable, walkway: np.ndarray | None = None, problems: np.ndarray | None = None
              ) -> np.ndarray:
    """'' for a step used in the walking statistics, else why it is left out
    (``walkway``: the reference-frame polygon footprints must lie in, or None;
    ``problems``: step_problems of the table, when the caller has them)."""
    why = np.full(len(table), "", dtype=object)
    why[~np.isfinite(table["step_length"])] = EXCLUDED_NO_LENGTH
    why[~np.isfinite(table["step_time"])] = EXCLUDED_NO_STEP
    problems = step_problems(table.columns, walkway) if problems is None else problems
    why[problems != ""] = problems[problems != ""]
    why[(table["several_people"] == 1) & (why == "")] = EXCLUDED_SEVERAL
    why[(table.bout < 0) & (why == "")] = EXCLUDED_NO_BOUT
    why[table.turn] = EXCLUDED_TURN
    return why


def walking_steps(table: StepTable, problems: np.ndarray) -> np.ndarray:
    """The steps whose values enter the walking statistics (an undefined value drops out
    there by itself): not a turn, in a bout, without a plausibility problem (``problems``:
    step_problems) and without a second walker in view."""
    return ~table.turn & (table.bout >= 0) & (problems == "") & (table["several_people"] != 1)


def group_statistics(cols: dict[str, np.ndarray], side: np.ndarray, used: np.ndarray
                     ) -> dict[str, dict[str, Described]]:
    """left / right / both -> parameter -> Described, over the ``used`` rows."""
    out = {}
    for g in GROUPS:
        sel = used if g == "both" else used & (side == g)
        out[g] = {k: describe(v[sel]) for k, v in cols.items()}
    return out


def step_intervals(table: StepTable, rows: np.ndarray, counted: np.ndarray) -> int:
    """Step intervals from the first of ``rows`` to the last (time order): the ``counted``
    stances (a mask) between them, less one, so a step left out of the statistics in
    between still counts as a step taken; 0 below two rows."""
    if len(rows) < 2:
        return 0
    t = table["t"]
    return int(np.count_nonzero(counted & (t >= t[rows[0]]) & (t <= t[rows[-1]]))) - 1


def walk_figures(table: StepTable, rows: np.ndarray, intervals: int | None = None) -> dict[str, float]:
    """Ambulation time, cadence, distance, velocity over the given rows (time order), from
    the first row to the last; the cadence over ``intervals`` step intervals (default: the
    rows', one fewer than them; a bout's: ``step_intervals``)."""
    t = table["t"][rows]
    n = len(t)
    span = float(t[-1] - t[0]) if n >= 2 else math.nan
    points = [SimpleNamespace(t=float(a), x=float(b), y=float(c))
              for a, b, c in zip(t, table["x"][rows], table["y"][rows])]
    dist = walking_distance(points) if n >= 2 else math.nan
    ok = n >= 2 and span > 0
    intervals = n - 1 if intervals is None else intervals
    return {"ambulation_time": span, "cadence": 60.0 * intervals / span if ok else math.nan,
            "distance": dist, "velocity": dist / span if ok else math.nan}


def _plain(stats: dict[str, dict[str, Described]]) -> dict[str, dict[str, dict[str, float | int]]]:
    return {g: {k: d.as_dict() for k, d in per.items()} for g, per in stats.items()}


def _symmetry_of(stats: dict[str, dict[str, Described]]) -> dict[str, dict[str, float]]:
    return {k: symmetry(stats["left"][k].mean, stats["right"][k].mean) for k in SYMMETRY_KEYS}


def trial_statistics(table: StepTable, phases: Phases, t0: float, walkway: np.ndarray | None = None
                     ) -> dict[str, Any]:
    """The session's and each bout's statistics, symmetry and step counts (JSON-ready)."""
    cols = parameter_columns(table, phases)
    problems = step_problems(table.columns, walkway)
    why = exclusion(table, walkway, problems)
    walking = walking_steps(table, problems)
    session = group_statistics(cols, table.side, walking)
    bouts: list[dict[str, Any]] = []
    intervals = 0
    for b in np.unique(table.bout[table.bout >= 0]):   # bout -1: steps outside every walking bout (turns)
        in_bout = table.bout == b
        stats = group_statistics(cols, table.side, walking & in_bout)
        rows = np.flatnonzero(in_bout & walking)
        t = table["t"][in_bout]
        n = step_intervals(table, rows, in_bout & ~table.turn)
        figures = walk_figures(table, rows, n)
        if math.isfinite(figures["ambulation_time"]) and figures["ambulation_time"] > 0:
            intervals += n
        bouts.append({"bout": int(b), "t_start_data_s": float(t[0]), "t_end_data_s": float(t[-1]),
                      "t_start_rel_s": float(t[0] - t0), "t_end_rel_s": float(t[-1] - t0),
                      "stances": int(in_bout.sum()), "steps_used": int((in_bout & (why == "")).sum()),
                      "turn_steps": int((in_bout & table.turn).sum()),
                      **figures, "statistics": _plain(stats), "symmetry": _symmetry_of(stats)})
    walking_bouts = [b for b in bouts if b["turn_steps"] < b["stances"]]
    span = sum(b["ambulation_time"] for b in walking_bouts if math.isfinite(b["ambulation_time"]))
    dist = sum(b["distance"] for b in walking_bouts if math.isfinite(b["distance"]))
    issues = Counter(str(i) for i, w in zip(phases.issue, walking) if w and i)
    return {
        "t0_data_s": t0,
        "counts": {"stances": len(table), "steps_used": int((why == "").sum()),
                   "excluded": dict(Counter(str(w) for w in why if w)),
                   "phases_undefined": dict(issues),
                   "strides": int(phases.is_stride.sum()),
                   "strides_used": int((phases.is_stride & ~phases.stride_turn).sum())},
        "session": {"ambulation_time": span, "distance": dist,
                    "cadence": 60.0 * intervals / span if span > 0 else math.nan,
                    "velocity": dist / span if span > 0 else math.nan,
                    "bouts": len(bouts), "walking_bouts": len(walking_bouts),
                    "statistics": _plain(session), "symmetry": _symmetry_of(session)},
        "bouts": bouts,
    }
