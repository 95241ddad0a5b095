"""Contact latency of the live fusion, checked against stamps in data time.

The shipped walk (data/sim/triangle_normal) is fed through three leg_detector
nodes into gait_fusion_node over DDS.  Each update's ``gait_fusion: latency``
status on /diagnostics carries ``newest_observation_t`` (stamp of the newest
observation the fusion had when it released) and ``released_contacts`` (the
contact stamps it released).  The latency of a contact in data time is
``newest_observation_t - contact stamp``: no wall clock, so neither the
machine's load nor the replay rate changes it.

Checks:
* every /gait/steps/<side> message is one released contact of exactly one update,
  and every newest_observation_t is the stamp of a leg message a detector published;
* every contact released by a regular update (not the end-of-data flush) is
  within its own bound, from the sliding window's rule (sliding_window.py): it is
  released, once final (live.settling) and at the latest, by the first window
  whose end - event_lag_max has passed the moment T its end is confirmed -- the next swing peak of that leg has dropped by
  min_prominence (find_peaks' prominence), or, for the last contact, the leg has
  been below rest_speed for rest_time and the rest has been seen for
  steps.REST_AVERAGE[1] after the contact -- and updates come every hop of data at the
  first observation past it:
      newest - t_c <= (T - t_c) + event_lag_max + hop + max observation gap
                      + the detectors' largest batch + 20 ms
                      (+ the depth of a detector's backfill that came after t_c),
  T from the batch spline of the same data (gait_pipeline.run; the window's
  spline is within 0.5 mm of it, its 200 Hz grid 5 ms from the batch's);
* every contact is within the documented bound for the slowest walk,
  (next peak 0.65 s) + lag 0.6 + hop 0.25 + 0.1 = 1.6 s (docs/gait_fusion.md),
  plus one observation gap (the update comes at the first observation past a hop).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseWithCovarianceStamped
from live_chain import LiveChain, stamp_seconds  # noqa: E402

from gait_fusion.core.steps import StepConfig
from gait_fusion.live.sliding_window import WindowConfig
from gait_fusion.offline.pipeline import run
from leg_detector.shared.config import SharedConfig, load_yaml_params
from lidar_driver.recording import read_scans

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[4]
SHIPPED = ROOT / "data" / "sim" / "triangle_normal"
TRIANGLE = ROOT / "config" / "triangle.yaml"
LATENCY_STATUS = "gait_fusion: latency"
DOCUMENTED_BOUND = 1.6
CLOSING_BOUND = 3.0
"""a walk's closing contacts: STAND_DECIDED + PEAK_AFTER_FO (2.25 s) after the last swing
peak, which lies ~0.3 s before the contact's time, + event_lag_max 0.35 s + hop 0.25 s + 0.1 s"""
GRID_SLACK = 0.02


def confirmed_at(t: np.ndarray, speed: np.ndarray, contacts: list[float], cfg: StepConfig) -> dict[float, float]:
    """For each contact of one leg (batch spline sampled at t): the time its end
    is confirmed -- the next swing peak after it has dropped by min_prominence,
    or, after the leg's last peak, rest_time after the speed falls below rest_speed and
    REST_AVERAGE[1] after the contact (the closing contact's rest position is a mean)."""
    from gait_fusion.core.steps import PEAK_AFTER_FO, REST_AVERAGE, STAND_DECIDED, swing_peaks
    peaks = swing_peaks(t, speed, cfg)
    out = {}
    for tc in contacts:
        after = peaks[t[peaks] > tc]
        if len(after):
            p = int(after[0])
            drop = np.flatnonzero(speed[p:] <= speed[p] - cfg.min_prominence)
            out[tc] = float(t[p + drop[0]]) if len(drop) else math.inf
        else:
            slow = np.flatnonzero((t > tc - cfg.rest_time - 0.5) & (speed < cfg.rest_speed))
            # steps.closing_contact: the rest seen for rest_time, and REST_AVERAGE[1] after tc
            # for the rest position's mean; steps.standing_contact: STAND_DECIDED + PEAK_AFTER_FO after the last peak
            last = float(t[peaks[-1]]) + STAND_DECIDED + PEAK_AFTER_FO if len(peaks) else -math.inf
            out[tc] = max(float(t[slow[0]]) + cfg.rest_time, tc + REST_AVERAGE[1], last) if len(slow) else math.inf
    return out


def backfill_holds(legs: list[tuple[str, str, float]]) -> list[tuple[float, float]]:
    """(data time it came, depth) of each detector's backfill: a leg, in arrival order,
    that comes more than two scans behind the newest leg of any sensor so far and is
    older than its own topic's newest (or is the topic's first) came out of a hold;
    depth = how far behind it came."""
    newest: dict[tuple[str, str], float] = {}
    top = -math.inf
    out = []
    for s, side, t in legs:
        own = newest.get((s, side))
        if t < top - 0.2 and (own is None or t < own):
            out.append((top, top - t))
        newest[(s, side)] = t if own is None else max(own, t)
        top = max(top, t)
    return out


@pytest.mark.alone   # which observations share a live update depends on real-time arrival over DDS
def test_contacts_released_within_their_data_time_bound(ros_context):
    shared = SharedConfig.from_params(load_yaml_params([TRIANGLE], "gait_fusion"))
    scans = [s for _, s in read_scans(SHIPPED)]
    batch = run(iter(scans), shared)
    window, steps_cfg = WindowConfig(), StepConfig()

    chain = LiveChain(ros_context, shared)
    steps, legs, updates = [], [], []
    for side in ("left", "right"):
        chain.subscribe(PointStamped, f"/gait/steps/{side}", lambda m, s=side: steps.append((s, stamp_seconds(m.header))))
        for s in shared.sensors:
            chain.subscribe(PoseWithCovarianceStamped, f"/{s}/legs/{side}",
                            lambda m, s=s, side=side: legs.append((s, side, stamp_seconds(m.header))), 1000)

    max_batch = {}

    def on_diag(arr):
        for st in arr.status:
            if st.name.endswith(": counters"):
                v = {kv.key: kv.value for kv in st.values}
                if "max_batch" in v:
                    max_batch[st.name] = max(max_batch.get(st.name, 1), int(float(v["max_batch"])))
            if st.name == LATENCY_STATUS:
                v = {kv.key: kv.value for kv in st.values}
                released = [float(x) for x in v["released_contacts"].split(",") if x]
                updates.append((float(v["newest_observation_t"]), float(v["data_lag_s"]), released))
    chain.subscribe(DiagnosticArray, "/diagnostics", on_diag)
    try:
        chain.feed(scans)
        chain.finish()
    finally:
        chain.shutdown()

    assert len(steps) >= 7 and updates  # the walk's nine contacts (two may fall at the data's ends)
    legs_t = np.unique([t for _, _, t in legs])
    holds = backfill_holds(legs)
    gap = float(np.max(np.diff(legs_t)))
    # each step message is one released contact of one update (stamps rounded to the nanosecond)
    released = sorted((c, newest, lag) for newest, lag, cs in updates for c in cs)
    assert len(released) == len(steps)
    for (c, _, _), (_, ts) in zip(released, sorted(steps, key=lambda x: x[1])):
        assert abs(c - ts) < 1e-6
    # newest_observation_t is the stamp of an observation a detector published
    for newest, _, _ in updates:
        assert np.min(np.abs(legs_t - newest)) < 1e-6, newest

    confirm = {}
    for side, tr in batch.trajectories.items():
        t = np.arange(tr.t_start, tr.t_end, 1.0 / steps_cfg.rate_hz)
        speed = np.linalg.norm(tr.velocity(t), axis=1)
        confirm.update(confirmed_at(t, speed, [c.t for c in batch.contacts if c.side == side], steps_cfg))
    # a loaded detector detects and publishes a backlog of k scans at once (leg_detector_node's
    # batches): its legs then reach the fusion up to (k - 1) scan periods of data behind the
    # others, and the release can wait that long for them
    behind = (max(max_batch.values(), default=1) - 1) * scans[0].scan_time
    # a detector holding a new pair's legs (their backfill, published once the sides are known)
    # reports its progress up to the oldest held one, and the release waits for them
    # (/<s>/legs/progress): a contact before the backfill came waits up to its depth more
    latency, checked = [], 0
    for c, newest, data_lag in released:
        lat = newest - c
        latency.append(lat)
        own = min(batch.contacts, key=lambda b: abs(b.t - c))   # the batch's contact this one is
        closing = not any(b.t > own.t + 0.05 and b.side == own.side for b in batch.contacts)
        held = max((depth for until, depth in holds if c < until), default=0.0)
        assert lat <= (CLOSING_BOUND if closing else DOCUMENTED_BOUND) + gap + behind + held, \
            (c - scans[0].stamp, lat, behind, held)
        final = data_lag < window.lag / 2  # the end-of-data flush settles everything up to the newest data
        near = [b for b in confirm if abs(b - c) < 0.05]
        if final or not near:
            continue
        bound = (confirm[near[0]] - c) + window.event_lag_max + window.hop + gap + behind + held + GRID_SLACK
        assert lat <= bound, (c - scans[0].stamp, lat, bound)
        checked += 1
    assert checked >= 5
    print(f"\ncontact latency in data time (newest observation - contact): mean {np.mean(latency):.2f} s, "
          f"max {np.max(latency):.2f} s over {len(latency)} contacts; {checked} within their own bound "
          f"(max observation gap {gap * 1e3:.0f} ms, detectors' largest batch {behind * 1e3:.0f} ms behind, "
          f"deepest backfill {max((d for _, d in holds), default=0.0) * 1e3:.0f} ms)")
