"""The step records of a session as columns: one row per stance (foot contact)
of either foot, in time order.

A row comes from a step record (gait_fusion.core.gait_parameters.StepParameters
or the same keys as a dict: the /gait/parameters values, a steps.csv row) with
the gait events of each stance: ``foot_contact_t`` (initial contact, FC) and
``foot_off_t`` (foot off, FO) in data time (s), the footprint ``foot_x``,
``foot_y`` (m), the walking ``bout`` and the ``turn`` flag.  A record without
them has FC = its contact time ``t``, FO undefined (NaN), no footprint, the
bouts split at pauses longer than ``WALK_PAUSE`` and no turn.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from gait_fusion.core.gait_parameters import WALK_PAUSE

SIDES = ("left", "right")

STEP_KEYS = ("t", "x", "y", "step_length", "stride_length", "step_time", "stride_time", "step_width")
"""the step record's values (gait_fusion.core.gait_parameters.FIELDS after ``side``)"""
EVENT_KEYS = ("foot_contact_t", "foot_off_t", "foot_x", "foot_y")
"""the gait events of a stance (float, data time s / m)"""
EVIDENCE_KEYS = ("unseen_time", "peak_leg_speed", "peak_leg_acceleration")
"""what the swing into a stance showed of the legs (gait_parameters.StepParameters; s, m/s, m/s^2)"""
INFERRED_KEYS = ("foot_contact_inferred", "foot_off_inferred")
"""1: the stance's FC / FO was inferred from the walk's other events, not seen (0 / 1, NaN unknown)"""
FLOAT_KEYS = STEP_KEYS + EVENT_KEYS + INFERRED_KEYS + EVIDENCE_KEYS + ("contact_speed", "several_people")


def _value(record: Any, key: str) -> Any:
    if isinstance(record, Mapping):
        return record.get(key)
    return getattr(record, key, None)


def _float(v: Any) -> float:
    if v is None or v == "":
        return math.nan
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


@dataclass
class StepTable:
    """Columns of the stances of a session, in time order (``t``)."""

    side: np.ndarray
    """'left' / 'right'"""
    columns: dict[str, np.ndarray]
    """every FLOAT_KEYS column (float64, NaN = undefined)"""
    bout: np.ndarray
    """int64 walking bout of each stance (0, 1, ...)"""
    turn: np.ndarray
    """bool: the stance belongs to a turn"""

    def __len__(self) -> int:
        return len(self.side)

    def __getitem__(self, key: str) -> np.ndarray:
        return self.columns[key]

    @property
    def has_events(self) -> bool:
        """True when the records carry foot off times (the gait-events fields)."""
        return bool(np.isfinite(self.columns["foot_off_t"]).any())


def bouts_from_pauses(t: np.ndarray, pause: float = WALK_PAUSE) -> np.ndarray:
    """Bout index of each time (sorted): a new bout after a pause > ``pause`` s."""
    if not len(t):
        return np.zeros(0, dtype=np.int64)
    return np.concatenate([[0], np.cumsum(np.diff(t) > pause)]).astype(np.int64)


def step_table(records: Iterable[Any]) -> StepTable:
    """The StepTable of step records (objects or mappings with the step keys)."""
    rows = list(records)
    order = sorted(range(len(rows)), key=lambda i: _float(_value(rows[i], "t")))
    rows = [rows[i] for i in order]
    side = np.array([str(_value(r, "side")) for r in rows], dtype=object)
    bad = sorted({s for s in side if s not in SIDES})
    if bad:
        raise ValueError(f"step records: side must be 'left' or 'right', got {bad}")
    cols = {k: np.array([_float(_value(r, k)) for r in rows], dtype=np.float64) for k in FLOAT_KEYS}
    fc = cols["foot_contact_t"]
    cols["foot_contact_t"] = np.where(np.isfinite(fc), fc, cols["t"])
    bouts = [_value(r, "bout") for r in rows]
    if rows and all(b is not None and b != "" and math.isfinite(_float(b)) for b in bouts):
        bout = np.array([int(_float(b)) for b in bouts], dtype=np.int64)
    else:
        bout = bouts_from_pauses(cols["t"])
    turn = np.array([bool(_float(_value(r, "turn")) == 1.0) for r in rows], dtype=bool)
    return StepTable(side, cols, bout, turn)
