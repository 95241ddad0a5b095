"""Gait phases on analytic walks: dyadic event times, so every phase is exact."""
import math

import numpy as np
import pytest

from gait_fusion.report.phases import (
    ISSUE_CLOSING,
    ISSUE_END_OF_BOUT,
    ISSUE_MISSED,
    ISSUE_NO_FOOT_OFF,
    ISSUE_NO_OPPOSITE,
    PERCENT_KEYS,
    PHASE_KEYS,
    gait_phases,
)
from gait_fusion.report.steptable import step_table
from gait_fusion.testing.walkway import AnalyticWalk


def rows_of(table, side):
    return np.flatnonzero(table.side == side)


def test_symmetric_walk_exact_phases():
    table = step_table(AnalyticWalk().records())
    ph = gait_phases(table)
    # interior right stances (k = 1..4): the walkway's textbook 62.5 / 37.5 split
    for i in rows_of(table, "right")[1:-1]:
        got = {k: ph[k][i] for k in PHASE_KEYS}
        assert got == {"cycle_time": 1.0, "stance_time": 0.625, "swing_time": 0.375,
                       "initial_double_support": 0.125, "single_support": 0.375,
                       "terminal_double_support": 0.125, "double_support": 0.25}
        assert [ph[k][i] for k in PERCENT_KEYS] == [62.5, 37.5, 12.5, 37.5, 12.5, 25.0]
        assert ph.issue[i] == ""


def test_asymmetric_walk_each_side():
    walk = AnalyticWalk(stance={"right": 0.6875, "left": 0.5625})
    table = step_table(walk.records())
    ph = gait_phases(table)
    i = rows_of(table, "right")[2]
    j = rows_of(table, "left")[2]
    # right: IDS = a - T + St_L, SS = T - St_L, TDS = St_R - a
    assert (ph["initial_double_support"][i], ph["single_support"][i], ph["terminal_double_support"][i]) == (
        0.0625, 0.4375, 0.1875)
    # left: IDS = St_R - a, SS = T - St_R, TDS = a + St_L - T
    assert (ph["initial_double_support"][j], ph["single_support"][j], ph["terminal_double_support"][j]) == (
        0.1875, 0.3125, 0.0625)
    for r in (i, j):
        assert (ph["initial_double_support"][r] + ph["single_support"][r] + ph["terminal_double_support"][r]
                == ph["stance_time"][r])
        assert ph["stance_time"][r] + ph["swing_time"][r] == ph["cycle_time"][r]
    assert ph["swing_time_pct"][i] == 31.25 and ph["swing_time_pct"][j] == 43.75


def test_walk_ends_and_first_stance():
    table = step_table(AnalyticWalk().records())
    ph = gait_phases(table)
    first = 0   # right, no left stance before it in the bout
    assert table.side[first] == "right"
    assert math.isnan(ph["initial_double_support"][first]) and math.isnan(ph["single_support"][first])
    assert ph["terminal_double_support"][first] == 0.125
    assert ph.issue[first] == ISSUE_NO_OPPOSITE
    for side in ("left", "right"):
        last = rows_of(table, side)[-1]
        assert math.isnan(ph["cycle_time"][last]) and math.isnan(ph["swing_time"][last])
        assert ph.next_contact[last] == -1
    right, left = rows_of(table, "right")[-1], rows_of(table, "left")[-1]
    assert ph["stance_time"][right] == 0.625 and ph.issue[right] == ISSUE_END_OF_BOUT   # its stance all seen
    # the bout's last contact: nobody lands after it, its foot off may be the next bout's
    assert math.isnan(ph["stance_time"][left]) and ph.issue[left] == ISSUE_CLOSING
    assert int(ph.is_stride.sum()) == 2 * (6 - 1)


def test_missing_foot_off():
    recs = AnalyticWalk().records()
    lost = next(i for i, r in enumerate(recs) if r["side"] == "left" and r["t"] == 1024.0 + 2.5)
    recs[lost]["foot_off_t"] = math.nan
    table = step_table(recs)
    ph = gait_phases(table)
    assert all(math.isnan(ph[k][lost]) for k in PHASE_KEYS if k != "cycle_time")
    assert ph["cycle_time"][lost] == 1.0 and ph.issue[lost] == ISSUE_NO_FOOT_OFF
    after = lost + 1   # the right stance during which that left foot should have come off
    assert math.isnan(ph["initial_double_support"][after]) and math.isnan(ph["single_support"][after])
    assert ph["terminal_double_support"][after] == 0.125 and ph["stance_time"][after] == 0.625


def test_missed_contact_makes_no_stride():
    recs = AnalyticWalk().records()
    lost = next(i for i, r in enumerate(recs) if r["side"] == "left" and r["t"] == 1024.0 + 2.5)
    del recs[lost]
    table = step_table(recs)
    ph = gait_phases(table)
    before = next(i for i in rows_of(table, "left") if table["t"][i] == 1024.0 + 1.5)
    assert ph.next_contact[before] == -1 and ph.issue[before] == ISSUE_MISSED
    assert math.isnan(ph["cycle_time"][before]) and math.isnan(ph["swing_time"][before])
    right = next(i for i in rows_of(table, "right") if table["t"][i] == 1024.0 + 2.0)
    # the right stance at 2.0 s sees no left contact before its foot off (2.625): no TDS, no SS
    assert math.isnan(ph["terminal_double_support"][right]) and math.isnan(ph["single_support"][right])
    # and it does not alternate either: the left foot has no contact between 2.0 and 3.0
    assert ph.issue[right] == ISSUE_MISSED


def test_bouts_and_turns():
    walk = AnalyticWalk(bouts=3, turn_bouts=(1,))
    table = step_table(walk.records())
    ph = gait_phases(table)
    assert int(ph.is_stride.sum()) == 3 * 2 * 5      # nothing across a bout
    for b in range(3):
        first = np.flatnonzero(table.bout == b)[0]
        assert math.isnan(ph["initial_double_support"][first])   # no opposite stance from the bout before
    turn = ph.stride_turn[ph.is_stride]
    assert int(turn.sum()) == 10 and set(table.bout[ph.is_stride][turn]) == {1}


def test_bouts_from_pauses_when_records_have_none():
    recs = AnalyticWalk(bouts=2).records()
    for r in recs:
        del r["bout"]
    table = step_table(recs)
    assert list(np.unique(table.bout)) == [0, 1]
    assert int((table.bout == 1).sum()) == 12


def test_records_without_events():
    recs = [{k: v for k, v in r.items() if k not in ("foot_contact_t", "foot_off_t")}
            for r in AnalyticWalk().records()]
    table = step_table(recs)
    ph = gait_phases(table)
    assert not table.has_events
    assert np.array_equal(table["foot_contact_t"], table["t"])
    assert np.nanmax(ph["cycle_time"]) == 1.0 and np.isnan(ph["stance_time"]).all()


def test_unknown_side_rejected():
    with pytest.raises(ValueError, match="side must be"):
        step_table([{"side": "unknown", "t": 1.0}])


def test_closing_stance_before_standing_has_no_phases():
    recs = AnalyticWalk(bouts=2).records()
    last = max(i for i, r in enumerate(recs) if r["bout"] == 0)
    recs[last]["foot_off_t"] = recs[last + 1]["t"] - 0.25     # the foot leaves as the next bout begins
    table = step_table(recs)
    ph = gait_phases(table)
    assert math.isnan(ph["stance_time"][last]) and ph.issue[last] == ISSUE_CLOSING
    assert ph["stance_time"][last - 1] == 0.625                # the other foot's last stance ends before it
