"""Steps released one by one give the batch strides and bout statistics."""
import math

from gait_fusion.report.live import LiveReport
from gait_fusion.report.tables import session
from gait_fusion.testing.walkway import AnalyticWalk


def same(a, b):
    return a.keys() == b.keys() and all(
        x == y or (isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y))
        for x, y in zip(a.values(), b.values()))


def test_live_strides_and_bout_summary_equal_batch():
    recs = AnalyticWalk(bouts=2, stance={"right": 0.6875, "left": 0.5625}).records()
    batch = session(recs, t0=1000.0)
    live = LiveReport(t0=1000.0)
    strides, last = [], {}
    for r in recs:
        out = live.add(r)
        strides += out.strides
        # the newest contact is its bout's last so far: its stance may be one of standing, undefined yet
        assert out.step["t_data_s"] == r["t"] and math.isnan(out.step["stance_time"])
        last[out.bout["bout"]] = out.bout
    assert len(strides) == len(batch.strides) == 20
    for a, b in zip(strides, batch.strides):
        assert same(a, b), (a, b)
    for b in batch.statistics["bouts"]:
        got = last[b["bout"]]
        assert got["cadence"] == b["cadence"] and got["stances"] == b["stances"]
        assert got["stance_time_mean"] == b["statistics"]["both"]["stance_time"]["mean"]
        assert got["step_length_si"] == b["symmetry"]["step_length"]["symmetry_index_pct"]


def test_terminal_double_support_comes_with_the_opposite_contact():
    recs = AnalyticWalk().records()
    live = LiveReport()
    first = live.add(recs[0])
    assert math.isnan(first.step["terminal_double_support"]) and first.strides == []
    live.add(recs[1])
    third = live.add(recs[2])      # the right foot's next contact closes its first stride
    assert [s["t_data_s"] for s in third.strides] == [recs[0]["t"]]
    assert third.strides[0]["terminal_double_support"] == 0.125 and third.strides[0]["swing_time"] == 0.375


def test_turn_steps_outside_bouts():
    recs = AnalyticWalk(bouts=3, turn_bouts=(1,)).records()
    for r in recs:
        r["bout"] = -1 if r["bout"] == 1 else r["bout"]
    live = LiveReport()
    outs = [live.add(r) for r in recs]
    turn = [o for o, r in zip(outs, recs) if r["bout"] == -1]
    assert all(o.bout["bout"] == -1 and o.bout["steps_used"] == 0 for o in turn)
    assert turn[-1].bout["turn_steps"] == 12
    assert outs[-1].bout["bout"] == 2 and outs[-1].bout["stances"] == 12
