"""Trial statistics and ICC(2,1) against worked examples and analytic walks."""
import math

import numpy as np
import pytest

from gait_fusion.report.agreement import agreement, icc_2_1, mean_squares
from gait_fusion.report.phases import gait_phases
from gait_fusion.report.statistics import (
    EXCLUDED_NO_STEP,
    EXCLUDED_TURN,
    describe,
    symmetry,
    trial_statistics,
)
from gait_fusion.report.steptable import step_table
from gait_fusion.testing.walkway import AnalyticWalk

# Shrout & Fleiss (1979) Table 2: 6 targets rated by 4 judges; their Table 3 gives
# BMS 11.24, WMS 6.26, JMS 32.49, EMS 1.02 and ICC(2,1) = .29 (ICC(1,1) .17, ICC(3,1) .71)
SHROUT_FLEISS = np.array([[9, 2, 5, 8], [6, 1, 3, 2], [8, 4, 6, 8], [7, 1, 2, 6], [10, 5, 6, 9], [6, 2, 4, 7]])


def test_icc_2_1_shrout_fleiss_worked_example():
    m = mean_squares(SHROUT_FLEISS)
    assert (round(m.bms, 2), round(m.wms, 2), round(m.jms, 2), round(m.ems, 2)) == (11.24, 6.26, 32.49, 1.02)
    assert round(icc_2_1(SHROUT_FLEISS), 2) == 0.29
    # the consistency form ICC(3,1) = (BMS - EMS) / (BMS + (k-1) EMS) would be .71: the judges' offsets count
    assert round((m.bms - m.ems) / (m.bms + 3 * m.ems), 2) == 0.71


def test_icc_bias_lowers_absolute_agreement():
    rng = np.random.default_rng(1)
    truth = rng.normal(0.6, 0.05, 200)
    exact = agreement(truth, truth)
    assert exact.icc == pytest.approx(1.0) and exact.rmse == 0.0 and exact.n == 200
    shifted = agreement(truth + 0.05, truth)     # bias = one SD of the targets
    # ICC(2,1) with a constant offset d and target variance s^2: s^2 / (s^2 + d^2 / 2) -> ~2/3
    s2 = truth.var(ddof=1)
    assert shifted.icc == pytest.approx(s2 / (s2 + 0.05**2 / 2), rel=0.02)
    assert shifted.bias == pytest.approx(0.05) and shifted.rmse == pytest.approx(0.05)
    with pytest.raises(ValueError, match="table"):
        icc_2_1(np.zeros((1, 2)))


def test_describe_and_symmetry():
    d = describe(np.array([1.0, 2.0, 3.0, math.nan]))
    assert (d.n, d.mean, d.sd) == (3, 2.0, 1.0) and d.cv == 50.0
    assert math.isnan(describe(np.array([1.0])).sd)
    s = symmetry(0.75, 0.5)
    assert s["ratio"] == 1.5 and s["symmetry_index_pct"] == 40.0


def test_trial_statistics_on_an_asymmetric_walk_with_a_turn_bout():
    walk = AnalyticWalk(stance={"right": 0.6875, "left": 0.5625}, step_length={"right": 0.5, "left": 0.75},
                        bouts=3, turn_bouts=(1,))
    table = step_table(walk.records())
    st = trial_statistics(table, gait_phases(table), t0=1000.0)
    s = st["session"]["statistics"]
    # left steps are 0.75 m, right ones 0.5 (first right step of each bout has none)
    assert s["left"]["step_length"]["mean"] == 0.75 and s["left"]["step_length"]["sd"] == 0.0
    assert s["right"]["step_length"]["mean"] == 0.5 and s["right"]["step_length"]["n"] == 2 * 5
    assert s["left"]["stance_time"]["mean"] == 0.5625 and s["right"]["stance_time"]["mean"] == 0.6875
    assert s["both"]["stance_time"]["n"] == 2 * 12 - 2    # each walking bout's closing stance has none
    sym = st["session"]["symmetry"]
    assert sym["step_length"]["ratio"] == 1.5 and sym["step_length"]["symmetry_index_pct"] == 40.0
    assert sym["stance_time"]["symmetry_index_pct"] == pytest.approx(100 * (0.5625 - 0.6875) / 0.625)
    assert sym["swing_time"]["left"] == 0.4375
    c = st["counts"]
    assert c["stances"] == 36 and c["excluded"] == {EXCLUDED_TURN: 12, EXCLUDED_NO_STEP: 2}
    assert c["steps_used"] == 36 - 14 and c["strides"] == 30 and c["strides_used"] == 20
    b = st["bouts"]
    assert [x["turn_steps"] for x in b] == [0, 12, 0]
    assert b[0]["cadence"] == 120.0 and b[0]["ambulation_time"] == 5.5
    assert b[0]["distance"] == pytest.approx(6 * 0.75 + 5 * 0.5, abs=1e-9)   # 6 steps of 0.75 + 5 of 0.5
    assert b[0]["t_start_rel_s"] == 24.0
    assert math.isnan(b[1]["statistics"]["both"]["step_length"]["mean"])
    assert st["session"]["walking_bouts"] == 2 and st["session"]["cadence"] == 120.0


def test_variability_on_a_jittered_walk():
    recs = AnalyticWalk(strides=40).records()
    rng = np.random.default_rng(3)
    for r in recs:
        r["step_length"] = 0.6 + rng.normal(0, 0.03) if math.isfinite(r["step_length"]) else math.nan
    table = step_table(recs)
    st = trial_statistics(table, gait_phases(table), t0=recs[0]["t"])
    d = st["session"]["statistics"]["both"]["step_length"]
    # 79 values: the sample SD of N(0.6, 0.03) within +-3 standard errors (0.03 / sqrt(2 * 78))
    assert abs(d["sd"] - 0.03) < 3 * 0.03 / math.sqrt(2 * 78)
    assert d["cv"] == pytest.approx(100 * d["sd"] / d["mean"])


def test_steps_outside_bouts_are_not_a_bout():
    recs = AnalyticWalk(bouts=3, turn_bouts=(1,)).records()
    for r in recs:
        if r["bout"] == 1:
            r["bout"] = -1          # turn steps belong to no walking bout
        elif r["bout"] == 2:
            r["bout"] = 1
    recs[3]["bout"] = -1            # a stray non-turn step outside the bouts
    table = step_table(recs)
    st = trial_statistics(table, gait_phases(table), t0=1000.0)
    assert [b["bout"] for b in st["bouts"]] == [0, 1]
    assert st["counts"]["excluded"][EXCLUDED_TURN] == 12
    assert st["counts"]["excluded"]["outside a walking bout"] == 1


def test_cadence_counts_the_steps_between_the_used_ones():
    """Steps left out of the statistics (an implausible length) at a bout's ends shorten its
    ambulation time; one left out in between is still a step taken: the bout's and the
    session's cadence stay the walk's 120 steps/min (AnalyticWalk: 0.5 s a step)."""
    recs = AnalyticWalk(bouts=2).records()
    by_bout = [[r for r in recs if r["bout"] == b] for b in (0, 1)]
    for bout in by_bout:
        for r in (bout[0], bout[1], bout[5], bout[-1]):
            r["step_length"] = 2.0                  # beyond PlausibleStep.max_step_length
    table = step_table(recs)
    st = trial_statistics(table, gait_phases(table), t0=recs[0]["t"])
    for b in st["bouts"]:
        assert b["cadence"] == pytest.approx(120.0, rel=1e-12), b["cadence"]
        assert b["ambulation_time"] == pytest.approx(0.5 * (len(by_bout[0]) - 4), rel=1e-12)
    assert st["session"]["cadence"] == pytest.approx(120.0, rel=1e-12)
