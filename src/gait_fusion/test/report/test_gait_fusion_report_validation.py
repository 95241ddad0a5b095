"""Measured against reference steps: pairing and per-parameter agreement on analytic walks with known errors."""
import math

import pytest

from gait_fusion.report.tables import session
from gait_fusion.report.validation import compare, footfall_records, match
from gait_fusion.testing.walkway import AnalyticWalk


def test_known_event_offsets_give_their_bias():
    truth = AnalyticWalk(strides=10).records()
    est = [dict(r) for r in truth]
    for r in est:   # FC 1/32 s late, FO 1/64 s early: stance 3/64 s short, swing of the stride 3/64 s long
        r["foot_contact_t"] += 1 / 32
        r["t"] += 1 / 32
        r["foot_off_t"] -= 1 / 64
    est = est[1:]   # the first contact missed
    a, b = session(est), session(truth)
    im, ir = match(a, b)
    assert len(im) == len(truth) - 1 and list(ir) == list(range(1, len(truth)))
    agree = compare(a, b)
    assert agree["stance_time"].bias == pytest.approx(-3 / 64) and agree["stance_time"].rmse == pytest.approx(3 / 64)
    assert agree["swing_time"].bias == pytest.approx(3 / 64)
    assert agree["cycle_time"].rmse == pytest.approx(0.0, abs=1e-12)
    # double supports: initial = opposite FO - own FC -> both shifted: -3/64; terminal = own FO - opposite FC: -3/64
    assert agree["initial_double_support"].bias == pytest.approx(-3 / 64)
    assert agree["terminal_double_support"].bias == pytest.approx(-3 / 64)
    assert math.isnan(agree["step_length"].icc)   # every step the same length: no between-target variance


def test_far_contacts_stay_unpaired():
    truth = AnalyticWalk(strides=4).records()
    est = [{**r, "t": r["t"] + 0.2, "foot_contact_t": r["foot_contact_t"] + 0.2} for r in truth]
    im, _ = match(session(est), session(truth), max_dt=0.15)
    assert len(im) == 0


def test_footfall_records():
    falls = [{"side": "right", "fc_t": 10.0, "fo_t": 10.625, "foot_x": 0.0, "foot_y": -0.06, "shin_x": 0.05,
              "shin_y": -0.06, "bout": 0, "turn": 0},
             {"side": "left", "fc_t": 10.5, "fo_t": None, "foot_x": 0.6, "foot_y": 0.06, "shin_x": 0.65,
              "shin_y": 0.06, "bout": 0, "turn": 1},
             {"side": "left", "fc_t": None, "fo_t": 9.0, "foot_x": 0.0, "foot_y": 0.06, "bout": -1, "turn": 0}]
    steps = [{"t": 10.5, "step_length": 0.6, "step_time": 0.5, "stride_length": None}]
    recs = footfall_records(falls, steps)
    assert len(recs) == 2
    assert recs[0]["foot_off_t"] == 10.625 and recs[0]["x"] == 0.05 and recs[0]["foot_x"] == 0.0
    assert math.isnan(recs[1]["foot_off_t"]) and recs[1]["turn"] == 1 and recs[1]["step_length"] == 0.6
    assert math.isnan(recs[1]["stride_length"])
