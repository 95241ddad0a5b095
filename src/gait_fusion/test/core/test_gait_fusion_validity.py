"""Per-step plausibility against hand-made steps whose problems are known."""
from __future__ import annotations

import math

import numpy as np

from gait_fusion.core.validity import PlausibleStep, step_problems
from gait_fusion.report.tables import session

B = PlausibleStep()


def _walk(n: int = 12, step: float = 0.65, period: float = 0.55) -> list[dict]:
    """A straight walk along +x: alternating feet 0.15 m apart, FC every ``period`` s."""
    out = []
    for i in range(n):
        side = "left" if i % 2 else "right"
        x, y, t = step * i, 0.075 if side == "left" else -0.075, 100.0 + period * i
        out.append({"side": side, "t": t, "x": x, "y": y, "step_length": step if i else math.nan,
                    "stride_length": 2 * step if i > 1 else math.nan, "step_time": period if i else math.nan,
                    "stride_time": 2 * period if i > 1 else math.nan, "step_width": 0.15 if i else math.nan,
                    "foot_contact_t": t, "foot_off_t": t + 0.6 * 2 * period, "foot_x": x, "foot_y": y,
                    "bout": 0, "turn": 0})
    return out


def _columns(records: list[dict]) -> dict[str, np.ndarray]:
    keys = ("step_length", "stride_length", "step_time", "stride_time", "step_width", "foot_x", "foot_y")
    return {k: np.array([r[k] for r in records], dtype=float) for k in keys}


def test_a_normal_walk_is_plausible_from_a_shuffle_to_fast_walking() -> None:
    for step, period in ((0.2, 1.2), (0.65, 0.55), (0.95, 0.42)):
        assert list(step_problems(_columns(_walk(step=step, period=period)))) == [""] * 12


def test_each_bound_names_its_problem() -> None:
    recs = _walk()
    recs[3]["step_length"] = -0.3                          # a side swap
    recs[4]["stride_length"] = 3.0
    recs[5]["step_time"] = 0.1
    recs[6]["stride_length"], recs[6]["stride_time"] = 2.0, 0.5     # 4 m/s
    recs[7]["step_width"] = 0.7
    why = step_problems(_columns(recs))
    assert why[3].startswith("implausible step length")
    assert why[4].startswith("implausible stride length")
    assert why[5].startswith("implausible step time")
    assert why[6].startswith("implausible speed")
    assert why[7].startswith("implausible step width")
    assert all(w == "" for i, w in enumerate(why) if i not in (3, 4, 5, 6, 7))


def test_footprints_off_the_walkway() -> None:
    recs = _walk()
    recs[2]["foot_y"] = 2.0                                # 1.5 m beside a 1 m wide walkway
    recs[5]["foot_y"] = 0.5 + 0.9 * B.walkway_margin        # just outside, within the margin
    walkway = np.array([(-1.0, -0.5), (10.0, -0.5), (10.0, 0.5), (-1.0, 0.5)])
    why = step_problems(_columns(recs), walkway)
    assert why[2] == "footprint off the walkway" and why[5] == ""
    assert (why != "").sum() == 1


def test_an_implausible_step_is_left_out_of_the_statistics_and_counted() -> None:
    recs = _walk()
    recs[6]["step_length"] = 3.0
    s = session(recs)
    row = s.steps[6]
    assert row["used"] == 0 and row["excluded"].startswith("implausible step length")
    assert s.statistics["counts"]["excluded"].get(row["excluded"]) == 1
    both = s.statistics["session"]["statistics"]["both"]["step_length"]
    assert both["n"] == 10 and abs(both["mean"] - 0.65) < 1e-9


def test_the_session_leaves_steps_off_the_walkway_out() -> None:
    recs = _walk()
    recs[4]["foot_y"] = 2.0
    walkway = np.array([(-1.0, -0.5), (10.0, -0.5), (10.0, 0.5), (-1.0, 0.5)])
    s = session(recs, walkway=walkway)
    assert s.steps[4]["used"] == 0 and s.steps[4]["excluded"] == "footprint off the walkway"
    assert sum(r["used"] for r in s.steps) == sum(r["used"] for r in session(recs).steps) - 1


def test_several_people_marks_the_steps_a_span_overlaps() -> None:
    """A step is [t - step_time, t] (SEVERAL_STEP when its step time is unknown); a span of a
    second walker in view marks every step it overlaps, ends included, and no other."""
    from gait_fusion.core.validity import SEVERAL_STEP, several_people

    t = np.array([10.0, 10.5, 11.0, 11.5, 20.0])
    step_time = np.array([np.nan, 0.5, 0.5, 0.5, 8.5])
    spans = [[9.0, 10.0 - SEVERAL_STEP - 0.01], [11.5, 11.6]]
    assert several_people(t, step_time, spans).tolist() == [0, 0, 0, 1, 1]
    assert several_people(t, step_time, [[10.45, 10.45]]).tolist() == [0, 1, 0, 0, 0]
    assert several_people(t, step_time, []).tolist() == [0] * 5
