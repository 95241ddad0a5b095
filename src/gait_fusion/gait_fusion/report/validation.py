"""Measured steps against reference steps (the simulator's truth): each
measured contact paired with the true contact of the same foot nearest in
time (one to one, within ``max_dt``), then bias, RMSE and ICC(2,1) of every
parameter over the pairs (report.agreement)."""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from gait_fusion.report.agreement import Agreement, agreement
from gait_fusion.report.statistics import PARAMETERS, parameter_columns
from gait_fusion.report.tables import Session

MATCH_DT = 0.15
"""s: a measured contact further than this from every true contact of its foot is unmatched"""
TRUTH_EVENT_KEYS = {"foot_contact_t": ("foot_contact_t", "fc", "t"), "foot_off_t": ("foot_off_t", "fo"),
                    "foot_x": ("foot_x", "heel_x", "x"), "foot_y": ("foot_y", "heel_y", "y")}
"""step-record key -> the truth.json contact keys that may carry it, first found wins"""


def truth_records(contacts: Sequence[Mapping[str, Any]], steps: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Step records of the truth: every true contact with its GAITRite step values
    (truth.json ``steps``, matched by time) and its events."""
    by_t = {round(float(s["t"]), 9): s for s in steps}
    out = []
    for c in contacts:
        s = by_t.get(round(float(c["t"]), 9), {})
        rec: dict[str, Any] = {k: (math.nan if s.get(k) is None else s[k])
                               for k in ("step_length", "stride_length", "step_time", "stride_time", "step_width")}
        rec.update(side=c["side"], t=float(c["t"]), x=float(c["x"]), y=float(c["y"]))
        for key, names in TRUTH_EVENT_KEYS.items():
            v = next((c[n] for n in names if c.get(n) is not None), None)
            rec[key] = math.nan if v is None else float(v)
        for key in ("bout", "turn"):
            if c.get(key) is not None:
                rec[key] = c[key]
        out.append(rec)
    return out


def footfall_records(footfalls: Sequence[Mapping[str, Any]], steps: Sequence[Mapping[str, Any]]
                     ) -> list[dict[str, Any]]:
    """Step records of a family walker's truth (truth.json ``footfalls``: fc_t, fo_t, the footprint
    foot_x/foot_y, the shin at FC shin_x/shin_y, bout, turn), with the walkway step values of
    ``steps`` (matched by FC time); footfalls without an FC are left out."""
    by_t = {round(float(s["t"]), 9): s for s in steps}
    out = []
    for f in footfalls:
        fc = f.get("fc_t")
        if fc is None or not math.isfinite(float(fc)):
            continue
        s = by_t.get(round(float(fc), 9), {})
        rec: dict[str, Any] = {k: (math.nan if s.get(k) is None else s[k])
                               for k in ("step_length", "stride_length", "step_time", "stride_time", "step_width")}
        fo = f.get("fo_t")
        rec.update(side=f["side"], t=float(fc), foot_contact_t=float(fc),
                   foot_off_t=math.nan if fo is None else float(fo),
                   x=float(f.get("shin_x", f["foot_x"])), y=float(f.get("shin_y", f["foot_y"])),
                   foot_x=float(f["foot_x"]), foot_y=float(f["foot_y"]), bout=int(f.get("bout", 0)),
                   turn=int(f.get("turn", 0)))
        out.append(rec)
    return out


def match(measured: Session, reference: Session, max_dt: float = MATCH_DT) -> tuple[np.ndarray, np.ndarray]:
    """Row pairs (measured, reference): same foot, FC times within ``max_dt`` (the
    contact times ``t`` when the reference has no foot events: the classic walker's
    truth), nearest first, each row used once."""
    a, b = measured.table, reference.table
    key = "foot_contact_t" if b.has_events else "t"   # a truth without foot events: its contact instants
    ta, tb = a[key], b[key]
    pairs = []
    for side in ("left", "right"):
        ia, ib = np.flatnonzero(a.side == side), np.flatnonzero(b.side == side)
        if not len(ia) or not len(ib):
            continue
        d = np.abs(ta[ia][:, None] - tb[ib][None, :])
        cand = np.argwhere(d <= max_dt)
        order = np.argsort(d[cand[:, 0], cand[:, 1]], kind="stable")
        used_a, used_b = set(), set()
        for r, c in cand[order]:
            if r not in used_a and c not in used_b:
                used_a.add(r)
                used_b.add(c)
                pairs.append((ia[r], ib[c]))
    pairs.sort()
    arr = np.array(pairs, dtype=np.int64).reshape(-1, 2)
    return arr[:, 0], arr[:, 1]


def compare(measured: Session, reference: Session, max_dt: float = MATCH_DT,
            keys: Sequence[str] = tuple(PARAMETERS), walking_only: bool = True) -> dict[str, Agreement]:
    """Agreement of every parameter over the matched contacts (turn steps left out)."""
    im, ir = match(measured, reference, max_dt)
    if walking_only:
        keep = ~measured.table.turn[im] & ~reference.table.turn[ir]
        im, ir = im[keep], ir[keep]
    cm = parameter_columns(measured.table, measured.phases)
    cr = parameter_columns(reference.table, reference.phases)
    cm["foot_contact_t"], cr["foot_contact_t"] = measured.table["foot_contact_t"], reference.table["foot_contact_t"]
    cm["foot_off_t"], cr["foot_off_t"] = measured.table["foot_off_t"], reference.table["foot_off_t"]
    return {k: agreement(cm[k][im], cr[k][ir]) for k in keys}


def matched_counts(measured: Session, reference: Session, max_dt: float = MATCH_DT) -> dict[str, int]:
    """Contacts measured, true, matched."""
    im, _ = match(measured, reference, max_dt)
    return {"measured": len(measured.table), "true": len(reference.table), "matched": len(im)}
