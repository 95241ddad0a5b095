"""Accuracy against simulator truth: scans of the paper's layouts through the
real detector, fusion, smoother and step detection (gait_fusion.offline.pipeline),
scored by gait_fusion.testing.evaluation against lidar_driver.sim.walker's exact
contacts and GAITRite step parameters.

Tolerances.  The detector's leg centres have ~1-3 mm error per observation
(NEES ~ 2, bench_leg_detector); the spline over ~30 observations/s averages it
to the ~1-2 mm trajectory RMSE asserted below (5 mm bound: 2.5x the measured
figure, the 99 % range of an RMSE over ~9 steps' worth of independent stance
segments).  A contact's position error is the trajectory error plus the stance
speed (~0.2 m/s) times the contact-time error (~20-30 ms): ~6 mm, so a step
length (difference of two contacts) ~8 mm std; the issue's 10 mm goal is the
bound.  Walking distance is one difference of two contacts along the walk:
same ~8 mm, the goal 30 mm bound is 3.5 sigma."""
import json
import math

import numpy as np
import pytest

from gait_fusion.offline.gait_offline import main as gait_offline
from gait_fusion.offline.pipeline import run
from gait_fusion.report.tables import step_records
from gait_fusion.testing.evaluation import match, score, sim_setup
from lidar_driver.sim.raycast import simulate
from lidar_driver.sim.scene import preset

STEP_GOAL = 0.010
DISTANCE_GOAL = 0.03


def _run(layout: str, speed: str, sensors=None, seed: int = 2, **kw):
    sc = preset(layout, "walk", speed, seed=seed, **kw)
    shared, to_ref = sim_setup(sc, sensors)
    result = run((s for s in simulate(sc) if s.frame_id in shared.sensors), shared)
    return score(result.steps, result.trajectories, sc.walker, to_ref), result


@pytest.mark.parametrize("speed", ["slow", "normal", "fast"])
def test_triangle_three_lidars(speed):
    s, _ = _run("triangle", speed)
    assert s.false_steps == 0
    # every contact, the gait-initiation one included (the detector's backfill
    # publishes the standing legs and first swing once their sides are known)
    assert s.detected == s.true_contacts, s
    for side in ("left", "right"):
        assert s.step_length_rmse[side] <= STEP_GOAL, (side, s.step_length_rmse)
        assert s.trajectory_rmse[side] < 0.005, s.trajectory_rmse
        assert s.step_width_rmse[side] < STEP_GOAL
    assert s.contact_time_rmse < 0.05  # ~20-30 ms measured; a tenth of a step time
    assert abs(s.walking_distance_error) < DISTANCE_GOAL


def test_one_lidar_against_three_on_the_same_walk():
    three, _ = _run("triangle", "normal")
    one, _ = _run("triangle", "normal", sensors=["lidar1"])
    # Fig. 10/11: the fused system is at least as good; the trajectory is clearly
    # better (three sensors see each leg three times as often, from three sides)
    for side in ("left", "right"):
        assert three.trajectory_rmse[side] < one.trajectory_rmse[side]
    assert np.mean(list(three.step_length_rmse.values())) <= np.mean(list(one.step_length_rmse.values()))


def test_line_layout_20_m_every_observable_contact_and_walking_distance():
    """All three LiDARs on one side: the far leg hides behind the near one at the
    walk's ends.  Every contact whose leg was seen before and after it is found
    (>= 99 % of 32 is all of them), including those where the far leg emerges
    from / disappears into the shadow mid-swing (open ends, steps.py); the only
    contact missed is the last one of the far leg, hidden for the rest of the
    walk (no data at all: evaluation.observable).  Seed 2 here, seeds 0-2 and
    the slow and fast walks in tools/contact_matrix.py."""
    from gait_fusion.core.combination import combine
    from gait_fusion.offline.pipeline import detect_all, detectors_for
    from gait_fusion.testing.evaluation import observable
    sc = preset("line", "walk", "normal", seed=2)
    shared, to_ref = sim_setup(sc)
    s, result = _run("line", "normal")
    raw = combine(detect_all(simulate(sc), detectors_for(shared))[0], {n: shared.pose_of(n) for n in shared.sensors})
    truth = sc.walker.contacts()
    seen = observable(truth, raw, sc.walker, to_ref)
    found = match(result.steps, truth, 0.15)
    assert s.false_steps == 0
    assert all(i in found for i, ok in enumerate(seen) if ok), [truth[i].t for i, ok in enumerate(seen) if ok and i not in found]
    # unobservable: only the far leg's final contact (hidden for the rest of the walk);
    # the gait-initiation contact is seen and found (the detector's backfill)
    assert sum(seen) >= len(truth) - 1
    assert 0 in found
    assert abs(s.walking_distance_error) <= DISTANCE_GOAL, s.walking_distance_error
    assert result.summary["both"].walking_distance > 17.0  # first to last detected contact of a 20 m walk
    for side in ("left", "right"):
        assert s.step_length_rmse[side] <= STEP_GOAL  # lengths of unseen stances are NaN, not guessed


@pytest.mark.parametrize("speed,seed", [("slow", 0), ("fast", 2)])
def test_line_layout_closing_contact_of_a_hidden_landing(speed, seed):
    """The far (left) leg's last landing hidden behind the near one (lidar3 sees it
    before and after a 0.5 s / 0.7 s gap of its observations: the spline stops
    0.2 s early, or overshoots the stop by 26 cm and rings back, so the former
    rule gave a false step 0.19 s early and a miss, or only a miss).  Every
    contact of the walk is found, no false step (steps.py, hidden landing);
    that closing contact within the 0.15 s match (the mirrored swing: 32 ms RMSE
    over the matrix's closing contacts, max 145 ms) and its step within the
    step-length goal."""
    sc = preset("line", "walk", speed, seed=seed)
    s, result = _run("line", speed, seed=seed)
    truth = sc.walker.contacts()
    found = match(result.steps, truth, 0.15)
    assert s.false_steps == 0
    assert len(found) == len(truth), [truth[i].t - sc.t0 for i in range(len(truth)) if i not in found]
    closing = max(i for i, c in enumerate(truth) if c.side == "left")
    assert abs(result.steps[found[closing]].t - truth[closing].t) < 0.15
    for side in ("left", "right"):
        assert s.step_length_rmse[side] <= STEP_GOAL, s.step_length_rmse


def test_gait_offline_on_the_shipped_recording(tmp_path):
    """One command over data/sim/triangle_normal: outputs exist and agree with truth.json."""
    root = __import__("pathlib").Path(__file__).resolve().parents[4]
    bag = root / "data" / "sim" / "triangle_normal" / "triangle_normal.mcap"
    assert bag.exists(), f"{bag}: the shipped recording (tracked in git) is missing"
    out = tmp_path / "out"
    assert gait_offline([str(bag), "--params", str(root / "config" / "triangle.yaml"), "-o", str(out), "--quiet"]) == 0
    for name in ("steps.csv", "trajectories.csv", "summary.json", "gait.png"):
        assert (out / name).stat().st_size > 0
    truth = json.loads((bag.parent / "truth.json").read_text())
    rows = step_records(out / "steps.csv")
    assert {"side", "t_data_s", "t_rel_s", "x", "y", "step_length", "stride_length", "step_time",
            "step_width"} <= set(rows[0])
    # one walker in the scene: no step saw a second one
    assert [r["several_people"] for r in rows] == [0] * len(rows)

    class C:  # rows and truth dicts as contacts for the matcher
        def __init__(self, d):
            self.side, self.t = d["side"], float(d["t"])
            self.d = d
    found = [C(r) for r in rows]
    true_steps = [C(s) for s in truth["steps"]]
    pairs = match(found, true_steps, 0.15)
    assert len(pairs) >= len(true_steps) - 1
    err = [float(found[j].d["step_length"]) - true_steps[i].d["step_length"] for i, j in pairs.items()
           if math.isfinite(float(found[j].d["step_length"]))]
    assert np.sqrt(np.mean(np.square(err))) <= STEP_GOAL
    summary = json.loads((out / "summary.json").read_text())
    assert summary["both"]["steps"] == len(rows)


def test_gait_offline_reports_bad_input(tmp_path, capsys):
    assert gait_offline([str(tmp_path / "missing.mcap"), "--params", str(tmp_path / "none.yaml"), "-o",
                         str(tmp_path)]) == 2
    assert "does not exist" in capsys.readouterr().err
    yaml = tmp_path / "p.yaml"
    yaml.write_text("/**:\n  ros__parameters:\n    sensors: [a, b]\n    reference_sensor: a\n")
    bag = tmp_path / "x.mcap"
    bag.write_bytes(b"")
    assert gait_offline([str(bag), "--params", str(yaml), "-o", str(tmp_path / "o")]) == 2
    assert "extrinsics.b" in capsys.readouterr().err


def test_gait_offline_alphas_flag_reaches_the_paper_value_and_rejects_bad(tmp_path, capsys, monkeypatch):
    """--alphas overrides the YAML (the paper's 1e-4 reachable); a bad value ends with the smoother's reason."""
    import gait_fusion.offline.gait_offline as go
    root = __import__("pathlib").Path(__file__).resolve().parents[4]
    seen = {}
    real = go.fusion_config
    monkeypatch.setattr(go, "fusion_config", lambda p: seen.setdefault("cfg", real(p)))
    monkeypatch.setattr(go, "run", lambda *a, **k: (_ for _ in ()).throw(go.RecordingError("stop here")))
    bag = tmp_path / "x.mcap"
    bag.write_bytes(b"")
    args = [str(bag), "--params", str(root / "config" / "triangle.yaml"), "-o", str(tmp_path / "o"), "--quiet"]
    assert go.main(args + ["--alphas", "1e-4", "1e-4", "1e-4"]) == 3
    assert seen["cfg"].smoother.alphas == (1e-4, 1e-4, 1e-4)
    seen.clear()
    assert go.main(args + ["--alphas", "1e-2", "1e-2", "0"]) == 2
    assert "alpha3" in capsys.readouterr().err
