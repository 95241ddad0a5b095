"""Gait phases of every stance and stride from the foot contact (FC) and foot
off (FO) of both feet, with the instrumented-walkway definitions (GAITRite;
Perry & Burnfield, Gait Analysis, 2nd ed., ch. 1; ../shared/reference/gait-background.md).

For a stance of one foot from FC_i to FO_i, its next contact FC_{i+1} (same
foot, same bout), the opposite foot's last foot off FO'_p after FC_i (the end
of its stance p, begun before FC_i) and its next contact FC'_q (q = p + 1):

    cycle (stride) time          T   = FC_{i+1} - FC_i
    stance                       St  = FO_i - FC_i
    swing                        Sw  = FC_{i+1} - FO_i           (St + Sw = T)
    initial double support       IDS = FO'_p - FC_i
    single support               SS  = FC'_q - FO'_p             (the opposite foot's swing)
    terminal double support      TDS = FO_i - FC'_q              (IDS + SS + TDS = St)
    double support               DS  = IDS + TDS

each also as % of T.  A phase is undefined (NaN) when an event it needs is
missing, lies in another bout, or the events are out of order
(FC_i <= FO'_p <= FC'_q <= FO_i <= FC_{i+1}); a stride whose opposite foot
has not exactly one contact between FC_i and FC_{i+1} (a missed contact) has
no cycle and no swing.  The closing stances of a bout have no phases: its last
contact's (the opposite foot lands no more: the walker stands or walks out of
view) and any whose foot off comes more than MAX_TERMINAL_DOUBLE_SUPPORT after
the bout's last contact (the foot leaves when the next bout begins); ``issue`` names the first such
reason of each stance.  A stride is flagged ``turn`` when either of its
contacts is.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gait_fusion.report.steptable import SIDES, StepTable

PHASE_KEYS = ("cycle_time", "stance_time", "swing_time", "initial_double_support", "single_support",
              "terminal_double_support", "double_support")
"""phase durations (s)"""
PERCENT_KEYS = tuple(f"{k}_pct" for k in PHASE_KEYS[1:])
"""the phases as % of the cycle time"""

ISSUE_NO_FOOT_OFF = "no foot off"
ISSUE_END_OF_BOUT = "last contact of its bout"
ISSUE_NO_OPPOSITE = "no opposite foot event in stance"
ISSUE_ORDER = "events out of order"
ISSUE_MISSED = "missed contact (the feet do not alternate)"
ISSUE_CLOSING = "closing stance of its bout (standing may follow)"
MAX_TERMINAL_DOUBLE_SUPPORT = 1.0
"""s: a foot off this long after its bout's last contact ends a stance of standing, not of walking
(terminal double support lasts 0.1-0.3 s at 0.4-1.8 m/s, ~10 % of the cycle each)"""


@dataclass
class Phases:
    """Phase durations per stance (rows of the StepTable), NaN where undefined."""

    values: dict[str, np.ndarray]
    """PHASE_KEYS and PERCENT_KEYS columns"""
    next_contact: np.ndarray
    """row of the same foot's next contact in the bout (-1: none)"""
    stride_turn: np.ndarray
    """bool: this stance or the next contact of its foot is a turn"""
    issue: np.ndarray
    """'' or the first reason a phase of this stance is undefined"""

    def __getitem__(self, key: str) -> np.ndarray:
        return self.values[key]

    @property
    def is_stride(self) -> np.ndarray:
        """Rows that begin a stride (a next contact of the same foot in the bout)."""
        return self.next_contact >= 0


def _between(lo: np.ndarray, x: np.ndarray, hi: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        return (lo <= x) & (x <= hi)


def gait_phases(table: StepTable) -> Phases:
    """Phases of every stance of ``table`` (vectorised per side)."""
    n = len(table)
    fc, fo, bout = table["foot_contact_t"], table["foot_off_t"], table.bout
    nan = np.full(n, np.nan)
    out = {k: nan.copy() for k in PHASE_KEYS}
    nxt = np.full(n, -1, dtype=np.int64)
    issue = np.full(n, "", dtype=object)
    rows = {s: np.flatnonzero(table.side == s) for s in SIDES}
    bout_end = np.full(n, np.nan)
    for b_ in np.unique(bout):
        bout_end[bout == b_] = np.nanmax(fc[bout == b_])
    for s, o in (SIDES, SIDES[::-1]):
        own, opp = rows[s], rows[o]
        own = own[np.argsort(fc[own], kind="stable")]
        opp = opp[np.argsort(fc[opp], kind="stable")]
        if not len(own):
            continue
        f_c, f_o, b = fc[own], fo[own], bout[own]
        has_next = np.zeros(len(own), dtype=bool)
        has_next[:-1] = b[1:] == b[:-1]
        nxt[own[:-1][has_next[:-1]]] = own[1:][has_next[:-1]]
        fc_next = np.full(len(own), np.nan)
        fc_next[:-1] = np.where(has_next[:-1], f_c[1:], np.nan)
        # the opposite foot's stance q begins after FC_i; p = q - 1 is the one under way at FC_i
        q = np.searchsorted(fc[opp], f_c, side="right")
        alternating = np.searchsorted(fc[opp], fc_next, side="left") - q == 1
        missed = np.isfinite(fc_next) & ~alternating
        fc_next = np.where(alternating, fc_next, np.nan)
        nxt[own[missed]] = -1
        p = q - 1
        q_ok = q < len(opp)
        p_ok = p >= 0
        opp_fc_q = np.full(len(own), np.nan)
        opp_fo_p = np.full(len(own), np.nan)
        if len(opp):
            qi, pi = opp[np.minimum(q, len(opp) - 1)], opp[np.maximum(p, 0)]
            opp_fc_q = np.where(q_ok & (bout[qi] == b), fc[qi], np.nan)
            opp_fo_p = np.where(p_ok & (bout[pi] == b), fo[pi], np.nan)
        stance = f_o - f_c
        closing = (f_c >= bout_end[own]) | (f_o > bout_end[own] + MAX_TERMINAL_DOUBLE_SUPPORT)
        ordered = _between(f_c, f_o, np.where(np.isfinite(fc_next), fc_next, np.inf)) & ~closing
        stance = np.where(ordered, stance, np.nan)
        swing = np.where(ordered, fc_next - f_o, np.nan)
        ids_ok = ordered & _between(f_c, opp_fo_p, f_o)
        tds_ok = ordered & _between(f_c, opp_fc_q, f_o) & ~(opp_fo_p > opp_fc_q)
        ss_ok = ids_ok & tds_ok
        ids = np.where(ids_ok, opp_fo_p - f_c, np.nan)
        tds = np.where(tds_ok, f_o - opp_fc_q, np.nan)
        out["cycle_time"][own] = fc_next - f_c
        out["stance_time"][own] = stance
        out["swing_time"][own] = swing
        out["initial_double_support"][own] = ids
        out["terminal_double_support"][own] = tds
        out["single_support"][own] = np.where(ss_ok, opp_fc_q - opp_fo_p, np.nan)
        out["double_support"][own] = ids + tds
        why = np.full(len(own), "", dtype=object)
        missing_opp = ~(np.isfinite(opp_fo_p) & np.isfinite(opp_fc_q))
        why[ordered & ~ss_ok & missing_opp] = ISSUE_NO_OPPOSITE
        why[ordered & ~ss_ok & ~missing_opp] = ISSUE_ORDER
        why[np.isfinite(f_o) & ~ordered] = ISSUE_ORDER
        why[~np.isfinite(fc_next) & (why == "")] = ISSUE_END_OF_BOUT
        why[missed] = ISSUE_MISSED
        why[closing] = ISSUE_CLOSING
        why[~np.isfinite(f_o)] = ISSUE_NO_FOOT_OFF
        issue[own] = why
    with np.errstate(invalid="ignore", divide="ignore"):
        for k, kp in zip(PHASE_KEYS[1:], PERCENT_KEYS):
            out[kp] = 100.0 * out[k] / out["cycle_time"]
    has = nxt >= 0
    stride_turn = table.turn.copy()
    stride_turn[has] |= table.turn[nxt[has]]
    return Phases(out, nxt, stride_turn, issue)
