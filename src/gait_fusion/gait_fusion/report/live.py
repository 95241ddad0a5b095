"""The report's per-step keys and per-bout summary as steps are released one
by one (gait_fusion_node's /gait/parameters): the same rows as steps.csv and
strides.csv, computed from the steps released so far.

A stance's phases need later events (its terminal double support the
opposite foot's next contact, its swing its own next contact), so a step's
row carries what is known when it is released; a stride's row is complete
when the next contact of its foot is released, and is emitted then.  The
bout summary covers the current bout (statistics.trial_statistics of its
steps), recomputed at each release: O(steps in the bout).
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from gait_fusion.report.tables import session

BOUT_SUMMARY_KEYS = ("step_length", "step_time", "step_width", "stance_time", "swing_time", "double_support",
                     "cycle_time")
"""the parameters whose mean, SD and CV (both sides) the bout summary carries"""


@dataclass
class Released:
    """What one released step adds."""

    step: dict[str, Any]
    """its steps.csv row (phases known so far)"""
    strides: list[dict[str, Any]] = field(default_factory=list)
    """strides.csv rows completed by it"""
    bout: dict[str, float | int] = field(default_factory=dict)
    """the current bout's summary (flat keys)"""


class LiveReport:
    """Step records in, steps.csv / strides.csv rows and bout summaries out."""

    def __init__(self, t0: float | None = None) -> None:
        self.t0 = t0
        self.records: list[dict[str, Any]] = []
        """the current bout's step records"""
        self._bout: Any = None
        self._emitted: set[float] = set()

    def add(self, record: Mapping[str, Any]) -> Released:
        """One released step record (a StepParameters.as_dict() or the same keys)."""
        rec = dict(record)
        if self.t0 is None:
            self.t0 = float(rec["t"])
        if self.records and rec.get("bout") != self._bout:
            self.records, self._emitted = [], set()
        self._bout = rec.get("bout")
        self.records.append(rec)
        s = session(self.records, self.t0)
        rows = {row["t_data_s"]: row for row in s.steps}
        step = rows[float(rec["t"])]
        strides = [r for r in s.strides if r["t_data_s"] not in self._emitted
                   and r["cycle_time"] == r["cycle_time"]]
        self._emitted.update(r["t_data_s"] for r in strides)
        if not s.statistics["bouts"]:   # steps outside every bout (turns, bout -1)
            return Released(step, strides, {"bout": int(s.table.bout[-1]), "stances": len(s.table), "steps_used": 0,
                                            "turn_steps": int(s.table.turn.sum())})
        b = s.statistics["bouts"][-1]
        both = b["statistics"]["both"]
        summary: dict[str, float | int] = {
            "bout": int(b["bout"]), "stances": b["stances"], "steps_used": b["steps_used"],
            "turn_steps": b["turn_steps"], "cadence": b["cadence"], "velocity": b["velocity"],
            "distance": b["distance"], "ambulation_time": b["ambulation_time"]}
        for k in BOUT_SUMMARY_KEYS:
            summary.update({f"{k}_{stat}": both[k][stat] for stat in ("mean", "sd", "cv")})
        summary.update({f"{k}_si": v["symmetry_index_pct"] for k, v in b["symmetry"].items()})
        return Released(step, strides, summary)
