"""End to end over real DDS, every node its own process (gait_graph): the
shipped simulated triangle walk replayed into three leg detectors and the
fusion; an outside plain-rclpy subscriber (tools/example_subscriber.py)
receives the steps and trajectories.

Tolerances.
* Truth: the fusion issue's goals (test_gait_fusion_sim derives them: ~8 mm
  std per step length from ~6 mm contact error, so the 10 mm RMSE goal), every
  true contact detected (9 of 9 is the >= 99 % goal), no false step.
* Live vs gait_offline (batch) on the same scans: the sliding window's edge
  pulls a settled sample by < 0.5 mm, which moves a contact by < 2 ms and a
  step length by < 1 mm (test_gait_fusion_live's stated bound).  Nothing else
  differs: the same scan bytes, the same detector and fusion cores.
* Live vs live (recorded replay, 5x with use_sim_time): each run is within
  that bound of the batch, and the window edges depend on the order in which
  the three detectors' messages arrive, so two runs agree within twice it.
"""
from __future__ import annotations

import math
import re
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from e2e_support import SHIPPED, TRIANGLE, Run, finite, fresh_domain, pair_steps, run_live, triangle_config

from gait_fusion.offline.gait_offline import main as gait_offline
from gait_fusion.report.tables import step_records
from lidar_driver.recording import Recording, read_scans
from lidar_driver.sim.truth import GroundTruth

pytestmark = [pytest.mark.ros, pytest.mark.slow]

STEP_GOAL = 0.010
LIVE_VS_BATCH_STEP = 1e-3
LIVE_VS_BATCH_T = 2e-3
MATCH_DT = 0.15  # a quarter of a step time: pairs contacts unambiguously
INITIATION_DT = 0.05
"""the gait-initiation contact (the first swing starts from standing, a cut-off swing
that live marks only at real data ends): the window-edge bound does not hold there,
so it is held to the fusion issue's contact-time goal (test_gait_fusion_sim: < 50 ms)"""


@pytest.fixture(scope="module")
def domain():
    mp = pytest.MonkeyPatch()
    mp.setenv("ROS_DOMAIN_ID", str(fresh_domain()))
    mp.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    yield
    mp.undo()


@pytest.fixture(scope="module")
def live(domain, tmp_path_factory) -> tuple[Run, Path]:
    """Shipped recording at 1x, recorded by `record` while it runs."""
    tmp = tmp_path_factory.mktemp("live")
    bag = tmp / "session"
    run = run_live(TRIANGLE, f"replay:{SHIPPED}", ["--rate", "1"], tmp / "graph.log", record_dir=bag)
    return run, bag


@pytest.fixture(scope="module")
def offline(tmp_path_factory) -> list[dict]:
    out = tmp_path_factory.mktemp("offline")
    assert gait_offline([str(SHIPPED), "--params", str(TRIANGLE), "-o", str(out), "--quiet"]) == 0
    return step_records(out / "steps.csv")


def _truth_steps() -> list[dict]:
    truth = GroundTruth.load(SHIPPED)
    by_t = {round(s["t"], 9): s for s in truth.steps}
    return [{**c, **by_t.get(round(c["t"], 9), {"step_length": math.nan})} for c in truth.contacts]


def _without_initiation(a: list[dict], b: list[dict]) -> tuple[list[dict], list[dict]]:
    """Both lists without a first contact that only one of them has: the contact of
    gait initiation, which the live graph finds in some runs only (the pure test
    below shows labelled legs alone suffice since gait_fusion b2070e8; live runs
    still differ in it by message order); at most one, and only the first."""
    a, b = sorted(a, key=lambda s: s["t"]), sorted(b, key=lambda s: s["t"])
    if a and b and not pair_steps(a[:1], b, MATCH_DT) and a[0]["t"] < b[0]["t"]:
        a = a[1:]
    elif a and b and not pair_steps(b[:1], a, MATCH_DT) and b[0]["t"] < a[0]["t"]:
        b = b[1:]
    return a, b


def _same_steps(a: list[dict], b: list[dict], dt: float, dl: float) -> None:
    a, b = _without_initiation(a, b)
    pairs = pair_steps(a, b, MATCH_DT)
    assert len(pairs) == len(a) == len(b), (len(pairs), len(a), len(b))
    first = min(s["t"] for s in a + b) if a and b else None
    times = sorted(s["t"] for s in a + b)
    second = next((t for t in times if first is not None and t - first > MATCH_DT), None)
    for x, y in pairs:
        assert abs(x["t"] - y["t"]) <= (INITIATION_DT if first in (x["t"], y["t"]) else dt), (x, y)
        if finite(x["step_length"]) and finite(y["step_length"]):
            # the first step length runs from the initiation contact, whose position comes
            # from the detector's backfill (legs up to backfill_window old, which the
            # release's watermark does not wait for): held to the step goal, not the edge bound
            after_initiation = any(abs(t - second) < 1e-9 for t in (x["t"], y["t"])) if second else False
            assert abs(x["step_length"] - y["step_length"]) <= (STEP_GOAL if after_initiation else dl), (x, y)
    # a step length is undefined in one run only right after a dropped initiation contact
    assert sum(finite(x["step_length"]) != finite(y["step_length"]) for x, y in pairs) <= 1


def _check_steps_against_truth(found: list[dict]) -> None:
    """The fusion issue's goals: every true contact after initiation, no false step,
    step-length RMSE <= 10 mm."""
    truth, steps = _without_initiation(_truth_steps(), found)
    pairs = pair_steps(truth, steps, MATCH_DT)
    assert len(pairs) == len(truth), f"detected {len(pairs)} of {len(truth)} true contacts after initiation"
    assert len(steps) == len(pairs), "false steps"
    err = [s["step_length"] - t["step_length"] for t, s in pairs if finite(t["step_length"])]
    assert sum(not finite(e) for e in err) <= 1  # the step after a missed initiation contact
    err = [e for e in err if finite(e)]
    assert len(err) >= len(truth) - 2 and np.sqrt(np.mean(np.square(err))) <= STEP_GOAL, err


def test_live_steps_match_truth(live):
    run, _ = live
    _check_steps_against_truth(run.steps)
    # trajectories reached the outside subscriber too: the reference frame, the whole walk
    ref = GroundTruth.load(SHIPPED).truth_in_reference()
    for side in ("left", "right"):
        path = run.report["paths"][side]
        assert path["frame_id"] == "lidar1"
        t, xy = np.asarray(path["t"]), np.column_stack([path["x"], path["y"]])
        contacts = [c["t"] for c in ref.contacts if c["side"] == side]
        assert t[0] < min(contacts) and t[-1] > max(contacts)  # this leg's whole walk, first to last contact
        true_xy = np.column_stack([np.interp(t, ref.t, np.asarray(getattr(ref, side))[:, k]) for k in (0, 1)])
        # the fusion's stated 5 mm trajectory bound (test_gait_fusion_sim), away from the data's ends
        inner = (t > t[0] + 0.5) & (t < t[-1] - 0.5)
        assert np.sqrt(np.mean(np.sum((xy[inner] - true_xy[inner]) ** 2, axis=1))) < 0.005
        assert side in run.report["states"]
    assert run.report["walk"]["steps"] == len(run.steps)


def test_live_equals_gait_offline(live, offline):
    run, _ = live
    _same_steps(run.steps, offline, LIVE_VS_BATCH_T, LIVE_VS_BATCH_STEP)


def test_recorded_session_replays_to_the_same_steps(live, tmp_path):
    run, bag = live
    rec = Recording(bag)
    topics = rec.topics()
    for t in ("/lidar1/scan", "/lidar2/legs/left", "/gait/parameters", "/gait/steps/right", "/gait/left/path"):
        assert t in topics, sorted(topics)
    # gait_graph --record: the replay starts once the recorder has subscribed every
    # scan topic (replay --min-subscribers 2), so the session holds every scan
    shipped = [(t, s.stamp) for t, s in read_scans(SHIPPED)]
    recorded = [(t, s.stamp) for t, s in read_scans(bag)]
    assert sorted(recorded) == sorted(shipped)
    again = run_live(TRIANGLE, f"replay:{bag}", ["--rate", "1"], tmp_path / "graph.log")
    _same_steps(again.steps, run.steps, 2 * LIVE_VS_BATCH_T, 2 * LIVE_VS_BATCH_STEP)


@pytest.fixture(scope="module")
def fast(domain, tmp_path_factory) -> Run:
    """The shipped recording at 5x, every node with use_sim_time (params file with
    ``use_sim_time: true`` under ``/**``)."""
    tmp = tmp_path_factory.mktemp("fast")
    sim_time = triangle_config(tmp / "triangle_sim_time.yaml", sim_time=True)
    return run_live(sim_time, f"replay:{SHIPPED}", ["--rate", "5"], tmp / "graph.log", timeout=60.0)


def test_sim_time_replay_at_5x_loses_nothing(fast):
    """The replay waits for its matches (gait_graph) and the detectors detect their
    backlog in batches; without them 5x loses observations on two hops (a replay
    playing before its publishers matched the detectors: all of lidar3's scans at
    5x; detectors at 6-20 ms a scan alone overflowing 5-deep scan queues at 50
    scans/s; bench/bench_replay_rate.py counts per hop).  No hop may lose anything: each detector got every recorded scan, and
    every leg a detector published reached the fusion node (used, or held off its
    time line by gait_fusion.live.timeline: counted there, see the next test)."""
    scans = Counter(scan.frame_id for _, scan in read_scans(SHIPPED))
    counts = _detector_counts(fast.graph_log)
    assert {s: c["received"] for s, c in counts.items()} == scans, counts
    assert all(c["missing"] == c["dropped"] == 0 for c in counts.values()), counts
    used, held = _fusion_received(fast.graph_log), _off_timeline(fast)
    assert {s: used[s] + held.get(s, 0) for s in used} == {s: c["legs"] for s, c in counts.items()}, (counts, held)


def test_sim_time_replay_at_5x_fuses_what_1x_fuses(live, fast):
    """The fusion uses every leg at 5x, sensor by sensor what it used at 1x.  Was
    broken by the time line (gait_fusion.live.timeline) holding every leg older than the
    newest by more than 2.0 s of data: a backfilled leg is up to 1.5 s old when
    published, so a detector 0.5 s of data behind (0.1 s of wall time at 5x) had
    its backfill held (24-60 of lidar2's 89 legs in 4 of 7 runs at 5x-10x).  A
    sensor whose own stream did not step is now used however far it lags."""
    run, _ = live
    assert not any(_off_timeline(fast).values()), _off_timeline(fast)
    assert _fusion_received(fast.graph_log) == _fusion_received(run.graph_log)


def test_sim_time_replay_at_5x_meets_the_truth(fast):
    _check_steps_against_truth(fast.steps)


def test_sim_time_replay_at_5x_gives_the_same_steps(live, fast):
    """Under load a detector runs up to 17 scans (1.7 s of data at 5x) behind; the
    release waits for the slowest active sensor (gait_fusion.live.sliding_window:
    watermark, bounded by sensor_wait and sensor_silence), so 5x settles on the
    data 1x settles on.  Settling lag behind the newest leg of any sensor instead
    gives 5x vs gait_offline up to 7.2 ms contact time, 1.0 mm step length at load
    18-20.  The detectors' progress reports (/<s>/legs/progress) tell the fusion
    how far each has published, a new pair's held legs included: no leg reaches it
    after its window was smoothed, at 1x or 5x (by the detectors' lateness alone,
    in a parallel make test: 19 and 24 legs of two sensors at 5x)."""
    run, _ = live
    for log in (run.graph_log, fast.graph_log):
        assert re.findall(r"after their window: (.*)", log)[-1] == "none", re.findall(r"after their window: .*", log)
    _same_steps(fast.steps, run.steps, 2 * LIVE_VS_BATCH_T, 2 * LIVE_VS_BATCH_STEP)


def _fusion_received(log: str) -> dict[str, int]:
    """Observations the fusion received per sensor, from its last end-of-data log line."""
    found = re.findall(r"end of data: final update after \d+ observations \(([^)]*)\)", log)
    assert found, "no end-of-data line in the graph log"
    return {s: int(n) for s, n in (item.split() for item in found[-1].split(", "))}


def _off_timeline(run: Run) -> dict[str, int]:
    """Legs the fusion held off its time line, per sensor (its last /diagnostics)."""
    latency = run.report["latency"]
    return {k[len("off_timeline_"):]: int(v) for k, v in latency.items() if k.startswith("off_timeline_")}


def _detector_counts(log: str) -> dict[str, dict[str, int]]:
    """Each detector's counters at exit (leg_detector_node.destroy_node's log line)."""
    pattern = (r"\[(\w+)_legs\]: counters at exit: (\d+) scans received, (\d+) missing, (\d+) dropped, "
               r"(\d+) legs published")
    return {m[0]: dict(zip(("received", "missing", "dropped", "legs"), map(int, m[1:])))
            for m in re.findall(pattern, log)}


def test_live_fusion_sees_what_gait_offline_sees():
    """Pure, deterministic: LiveFusion fed what /<s>/legs/left|right carry (labelled
    observations only) against gait_offline's pipeline on the same scans, the
    gait-initiation contact included (a swing cut off where a leg's data begin
    counts as a peak)."""
    from gait_fusion.live.sliding_window import LiveFusion
    from gait_fusion.offline.pipeline import detect_all, detectors_for
    from leg_detector.shared.config import SharedConfig, load_yaml_params

    shared = SharedConfig.from_params(load_yaml_params([TRIANGLE], "gait_fusion"))
    scans = [s for _, s in read_scans(SHIPPED)]
    counts = {}
    for with_unknown in (True, False):
        obs = sorted(detect_all(scans, detectors_for(shared), with_unknown=with_unknown)[0], key=lambda o: o.t)
        live = LiveFusion()
        live.set_poses({s: shared.pose_of(s) for s in shared.sensors})
        steps, last = [], obs[0].t
        for o in obs:
            live.add(o)
            if live.newest - last >= live.cfg.hop:
                last = live.newest
                u = live.update()
                steps += u.steps if u else []
        u = live.update(final=True)
        counts[with_unknown] = len(steps + u.steps + live.flush())
    assert counts[False] == counts[True], f"labelled only: {counts[False]} steps, with unlabelled: {counts[True]}"


@pytest.fixture(scope="module")
def traced_start(domain, tmp_path_factory) -> tuple[Run, list[dict], GroundTruth]:
    """The sharp walker (normal speed, triangle) under realistic sensor effects
    (`sim_record --walker sharp --effects realistic`), live at 1x and through
    gait_offline: lidar2 sees its standing pair as one cluster until the first swing
    parts it, so the walk's first legs are published late, traced back to where the
    pair parts (leg_detector.sides.trace_back) and held for the backfill."""
    from lidar_driver.sim.record import main as sim_record
    tmp = tmp_path_factory.mktemp("traced")
    rec = tmp / "rec"
    assert sim_record(["--layout", "triangle", "--walker", "sharp", "--effects", "realistic", "--no-plot",
                       "-o", str(rec)]) == 0
    run = run_live(TRIANGLE, f"replay:{rec}", ["--rate", "1"], tmp / "graph.log")
    out = tmp / "offline"
    assert gait_offline([str(rec), "--params", str(TRIANGLE), "-o", str(out), "--quiet"]) == 0
    return run, step_records(out / "steps.csv"), GroundTruth.load(rec)


def test_a_traced_walk_start_is_live_as_in_the_batch(traced_start):
    """Every contact of the live graph pairs with gait_offline's within the window-edge
    bound (measured at 3a1b736: 9 of 9, 0.008 ms, 0.001 mm), the walk's first contact
    included: the traced legs arrive up to backfill_window late, and the release waits
    for them (LegDetector.held_from).  That first contact lands within 0.15 s of the
    true first FC (0.11 s after it)."""
    run, offline, truth = traced_start
    pairs = pair_steps(run.steps, offline, MATCH_DT)
    assert len(pairs) == len(run.steps) == len(offline) >= 8, (len(pairs), len(run.steps), len(offline))
    for a, b in pairs:
        assert abs(a["t"] - b["t"]) <= LIVE_VS_BATCH_T, (a, b)
        if finite(a["step_length"]) and finite(b["step_length"]):
            assert abs(a["step_length"] - b["step_length"]) <= LIVE_VS_BATCH_STEP, (a, b)
    first_fc = min(f["fc_t"] for f in truth.footfalls if f["bout"] >= 0 and finite(f["fc_t"]))
    first = min(offline, key=lambda s: s["t"])
    assert abs(first["foot_contact_t"] - first_fc) <= MATCH_DT, (first["foot_contact_t"], first_fc)
