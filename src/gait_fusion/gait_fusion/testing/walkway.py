"""Step records of an analytic walk with known gait events (test support).

Right foot contacts at t0 + k T, left at t0 + a + k T (k = 0..strides-1 in
each bout); each stance lasts ``stance[side]``; footprints advance
``step_length[side]`` along +x at y = -/+ width/2.  Every value is a sum of the
given numbers, so dyadic inputs (multiples of 1/64) give exact phases.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any


@dataclass
class AnalyticWalk:
    """An alternating walk of ``bouts`` straight passes."""

    cycle: float = 1.0
    offset: float = 0.5
    """a: left contact after the right one (s)"""
    stance: dict[str, float] = field(default_factory=lambda: {"right": 0.625, "left": 0.625})
    step_length: dict[str, float] = field(default_factory=lambda: {"right": 0.625, "left": 0.625})
    width: float = 0.125
    strides: int = 6
    bouts: int = 1
    bout_gap: float = 8.0
    """s between the bouts' first contacts beyond the bout's own length"""
    t0: float = 1024.0
    turn_bouts: Sequence[int] = ()
    """bouts whose steps are all flagged turn"""

    def records(self) -> list[dict[str, Any]]:
        """Step records (dicts with the step keys and the gait events), in time order."""
        out: list[dict[str, Any]] = []
        span = self.strides * self.cycle + self.bout_gap
        for b in range(self.bouts):
            start = self.t0 + b * span
            x = 0.0
            for k in range(self.strides):
                for side, dt in (("right", 0.0), ("left", self.offset)):
                    fc = start + k * self.cycle + dt
                    x += self.step_length[side] if out and out[-1]["bout"] == b else 0.0
                    y = -self.width / 2 if side == "right" else self.width / 2
                    out.append({"side": side, "t": fc, "x": x, "y": y, "foot_contact_t": fc,
                                "foot_off_t": fc + self.stance[side], "foot_x": x, "foot_y": y,
                                "bout": b, "turn": int(b in self.turn_bouts)})
        self._fill_steps(out)
        return out

    @staticmethod
    def _fill_steps(rows: list[dict[str, Any]]) -> None:
        """GAITRite step values along +x (straight walk)."""
        for i, r in enumerate(rows):
            prev_opp = rows[i - 1] if i >= 1 and rows[i - 1]["bout"] == r["bout"] else None
            prev_own = rows[i - 2] if i >= 2 and rows[i - 2]["bout"] == r["bout"] else None
            r["step_length"] = r["x"] - prev_opp["x"] if prev_opp else math.nan
            r["step_time"] = r["t"] - prev_opp["t"] if prev_opp else math.nan
            r["step_width"] = abs(r["y"] - prev_opp["y"]) if prev_opp else math.nan
            r["stride_length"] = r["x"] - prev_own["x"] if prev_own else math.nan
            r["stride_time"] = r["t"] - prev_own["t"] if prev_own else math.nan
