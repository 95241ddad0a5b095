"""The live release waits for the slowest active sensor (sliding_window's
per-sensor watermark), against the batch result over the same data.

A synthetic triangle walk (analytic truth, gait_fusion.testing.synthetic) in which one
sensor's observations arrive in batches up to BATCH s of data late, as a
detector working off a backlog delivers them in a fast replay (1.7 s of data at
5x measured, docs/end_to_end.md).  Stated bound (test_gait_fusion_live): live
within 0.5 mm of batch on the trajectories, contacts within 2 ms, step lengths
within 1 mm.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from live_support import POSES, SENSORS, WALK, LiveOutput, observations  # noqa: E402

from gait_fusion.core.combination import combine
from gait_fusion.live.sliding_window import STEP_CONTEXT, LiveFusion, WindowConfig
from gait_fusion.offline.pipeline import FusionConfig, fuse, gait_from_trajectories
from gait_fusion.testing.synthetic import AnalyticWalk
from leg_detector.shared.observation import LegObservation

BATCH = 1.7
TRAJ_BOUND, CONTACT_BOUND, STEP_BOUND = 5e-4, 2e-3, 1e-3


def arrival(o: LegObservation, slow: str = "lidar2", batch: float = BATCH) -> float:
    """Arrival in data time: the slow sensor's observations come in batches, each
    ``batch`` s of data, delivered when the batch's last scan time has passed."""
    return math.ceil(o.t / batch) * batch + 1e-3 if o.sensor == slow else o.t


def run_live(stream: list[tuple[float, LegObservation]], cfg: WindowConfig, rate: float | None = 5.0):
    """Feed (arrival, observation) in arrival order, an update every hop of data as
    gait_fusion_node does; receive clock = arrival / rate (a replay at ``rate``;
    None: no receive clock, the data-time rule alone)."""
    live = LiveFusion(cfg)
    live.set_poses(POSES)
    live.expect(SENSORS)
    out, updates = LiveOutput(), []
    last = -math.inf
    for rx, o in stream:
        live.add(o, received=None if rate is None else rx / rate)
        if not math.isfinite(last):
            last = o.t
        if live.newest - last >= cfg.hop:
            last = live.newest
            u = live.update(now=None if rate is None else rx / rate)
            if u is None:
                continue
            updates.append(u)
            out.take(u)
    out.finish(live)
    return out.joined(), out.contacts, out.steps, updates


def deviation(obs, live_result, until: float = math.inf) -> tuple[float, float, float]:
    """Largest live-vs-batch differences: trajectory (m), contact time (s), step length (m);
    contacts and steps up to ``until``."""
    legs, contacts, steps, _ = live_result
    _, _, trajectories = fuse(combine(obs, POSES), FusionConfig())
    batch_contacts, batch_steps, _ = gait_from_trajectories(trajectories, FusionConfig().steps)
    contacts, batch_contacts = [c for c in contacts if c.t <= until], [c for c in batch_contacts if c.t <= until]
    steps, batch_steps = [c for c in steps if c.t <= until], [c for c in batch_steps if c.t <= until]
    traj = max(float(np.max(np.linalg.norm(p - trajectories[s].position(t), axis=1))) for s, (t, p) in legs.items())
    assert len(contacts) == len(batch_contacts) and len(steps) == len(batch_steps)
    dt = max(abs(a.t - b.t) for a, b in zip(sorted(contacts, key=lambda c: c.t), batch_contacts))
    dl = max((abs(a.step_length - b.step_length) for a, b in zip(steps, batch_steps)
              if np.isfinite(a.step_length) and np.isfinite(b.step_length)), default=0.0)
    return traj, dt, dl


@pytest.mark.parametrize("seed, rate", [(3, 5.0), (11, 5.0), (3, None)])
def test_lagging_sensor_live_equals_batch(seed, rate):
    """lidar2 arrives in batches up to 1.7 s of data late (0.34 s of the receive
    clock at 5x, inside sensor_silence): live equals batch within the bound."""
    obs = observations(seed)
    stream = sorted(((arrival(o), o) for o in obs), key=lambda x: x[0])
    result = run_live(stream, WindowConfig(), rate)
    traj, dt, dl = deviation(obs, result)
    assert traj < TRAJ_BOUND and dt <= CONTACT_BOUND and dl <= STEP_BOUND, (traj, dt, dl)
    # the wait is what it claims: lag behind the slowest sensor, never more than sensor_wait
    cfg = WindowConfig()
    for u in result[3]:
        assert u.newest - u.watermark <= cfg.sensor_wait + 1e-9
        assert u.horizon >= u.newest - cfg.lag - cfg.sensor_wait - cfg.hop - 1e-9 or not np.isfinite(u.horizon)
    assert max(u.newest - u.watermark for u in result[3]) > cfg.lag  # it did wait for lidar2
    assert {u.slowest for u in result[3]} >= {"lidar2"}


def test_release_behind_the_newest_loses_the_lagging_sensor():
    """Releasing lag behind the newest of any sensor (sensor_wait = 0) on the same
    stream: windows settle without lidar2's newest legs, so the live result leaves
    the batch one by more than the trajectory bound -- what the watermark prevents."""
    obs = observations(3)
    stream = sorted(((arrival(o), o) for o in obs), key=lambda x: x[0])
    traj, _, _ = deviation(obs, run_live(stream, WindowConfig(sensor_wait=0.0)))
    assert traj > TRAJ_BOUND


@pytest.mark.parametrize("rate", [1.0, 5.0, 0.2])
def test_dead_sensor_holds_the_release_a_bounded_time(rate):
    """lidar3 is unplugged at 4 s and never comes back: the release waits for it at
    most min(sensor_wait, rate x sensor_silence) s of data (one hop past its learnt
    lateness here: it was on time), then goes on lag behind
    the newest observation; nothing is released twice and the result past the wait
    is the batch's over the same data."""
    cfg = WindowConfig()
    obs = [o for o in observations(5) if not (o.sensor == "lidar3" and o.t > 4.0)]
    stream = sorted(((o.t, o) for o in obs), key=lambda x: x[0])
    result = run_live(stream, cfg, rate=rate)
    held = min(cfg.sensor_wait, rate * cfg.sensor_silence)
    for u in result[3]:
        gap = u.newest - 4.0
        expected = u.newest - cfg.lag - (gap if gap <= held + 0.15 else 0.0)   # 0.15: one scan + a hop
        assert u.horizon <= u.newest - cfg.lag + 1e-9
        if gap > held + 0.15:  # the window ends on the hop grid: up to a hop more
            assert u.slowest != "lidar3" and u.horizon >= expected - 0.15 - cfg.hop, (gap, u.horizon, u.newest)
    assert result[3][-1].horizon >= WALK.duration - cfg.lag - 0.5
    for t, _ in result[0].values():
        assert np.all(np.diff(t) > 0)
    # the walk's last contact (9.3 s, the analytic walk does not stop) is not found live
    # with or without the watermark, and the steps around it (their line of progression
    # needs it) differ: compared up to 8 s
    traj, dt, dl = deviation(obs, result, until=WALK.duration - 2.0)
    assert traj < TRAJ_BOUND and dt <= CONTACT_BOUND and dl <= STEP_BOUND, (traj, dt, dl)


@pytest.mark.parametrize("kw, match", [(dict(sensor_wait=-1.0), "sensor_wait"),
                                       (dict(sensor_silence=61.0), "sensor_silence")])
def test_window_config_rejects_bad_waits(kw, match):
    with pytest.raises(ValueError, match=match):
        WindowConfig(**kw)


def _released(result) -> tuple:
    legs, contacts, steps, _ = result
    return ({s: (t.tolist(), p.tolist()) for s, (t, p) in legs.items()},
            [(c.side, c.t, c.x, c.y) for c in contacts], [s.as_dict() for s in steps])


@pytest.mark.parametrize("rate", [5.0, None])
def test_arrival_order_does_not_change_a_bit(rate):
    """Windows end on the hop grid and are smoothed from the data up to their
    end only, once every active sensor has passed it: the same observations,
    on time or with lidar2 in 1.7 s batches (a 5x replay's detector backlog),
    give bit-identical trajectories, contacts and steps.  (Before, each window
    ended at whatever observation had arrived last: 5x and 1x replays differed
    by up to 5 ms in a contact time.)"""
    obs = observations(3)
    on_time = run_live(sorted(((o.t, o) for o in obs), key=lambda x: x[0]), WindowConfig(), rate)
    batched = run_live(sorted(((arrival(o), o) for o in obs), key=lambda x: x[0]), WindowConfig(), rate)
    assert _released(on_time) == _released(batched)
    assert len(on_time[1]) >= 14 and len(on_time[2]) >= 14


def test_a_long_session_keeps_bounded_state_and_every_step():
    """120 s of walking: what the live core keeps (observations, contacts) stays
    bounded by the window and the released steps' context, and the steps it
    releases are the batch's (same count, step lengths within the stated 1 mm)."""
    walk = AnalyticWalk(duration=120.0, x0=-60.0)
    obs = observations(9, walk)
    cfg = WindowConfig()
    live = LiveFusion(cfg)
    live.set_poses(POSES)
    steps, kept_rows, kept_contacts = [], 0, 0
    for o in obs:
        live.add(o)
        if live.due():
            steps += live.update().steps
            kept_rows, kept_contacts = max(kept_rows, live.buffered), max(kept_contacts, len(live.contacts))
    steps += live.update(final=True).steps + live.flush()
    per_second = len(obs) / walk.duration
    assert kept_rows <= per_second * (cfg.window + cfg.hop) * 1.05
    contacts_per_window = 2 * cfg.window / walk.stride_time + 2
    assert kept_contacts <= STEP_CONTEXT + contacts_per_window + 2
    _, _, trajectories = fuse(combine(obs, POSES), FusionConfig())
    _, batch_steps, _ = gait_from_trajectories(trajectories, FusionConfig().steps)
    assert len(steps) == len(batch_steps) >= 200
    dl = [abs(a.step_length - b.step_length) for a, b in zip(steps, batch_steps)
          if np.isfinite(a.step_length) and np.isfinite(b.step_length)]
    assert len(dl) >= len(steps) - 2 and max(dl) <= STEP_BOUND


def test_a_gap_in_the_data_costs_no_smoothing_and_both_walks_equal_batch():
    """Two walks 10 s apart (the person left the sensors' view): the windows in the
    gap have nothing new to release and are not smoothed (at most one fit per leg
    per window that holds data, on the hop grid or between, where one releases a
    contact once final), and each walk's steps are the batch's."""
    from dataclasses import replace

    from gait_fusion.core.spline import SplineSmoother

    class CountingSmoother(SplineSmoother):
        fits = 0

        def fit(self, *a, **kw):
            CountingSmoother.fits += 1
            return super().fit(*a, **kw)

    first = observations(3)
    second = [replace(o, t=o.t + WALK.duration + 10.0) for o in observations(4)]
    cfg = WindowConfig()
    live = LiveFusion(cfg, CountingSmoother())
    live.set_poses(POSES)
    steps = []
    for o in first + second:
        live.add(o)
        if live.due():
            steps += live.update().steps
    steps += live.update(final=True).steps + live.flush()
    spans = [(w[0].t, w[-1].t) for w in (first, second)]
    ends = np.arange(math.ceil(first[0].t / cfg.hop), math.floor(second[-1].t / cfg.hop) + 2) * cfg.hop
    with_data = sum(any(end - cfg.window <= b and end >= a for a, b in spans) for end in ends)
    assert CountingSmoother.fits <= 2 * (with_data + live.extra_windows) + 2, (CountingSmoother.fits, with_data)
    assert live.extra_windows <= 2 * len(steps)   # at most two per contact
    for walk_obs, seed_steps in ((first, [s for s in steps if s.t < WALK.duration + 5.0]),
                                 (second, [s for s in steps if s.t >= WALK.duration + 5.0])):
        _, _, trajectories = fuse(combine(walk_obs, POSES), FusionConfig())
        _, batch_steps, _ = gait_from_trajectories(trajectories, FusionConfig().steps)
        assert len(seed_steps) == len(batch_steps) >= 12
        dl = [abs(a.step_length - b.step_length) for a, b in zip(seed_steps, batch_steps)
              if np.isfinite(a.step_length) and np.isfinite(b.step_length)]
        assert max(dl) <= STEP_BOUND


STALL_FROM, STALL_TO = 4.0, 5.5   # s of data: lidar2's detector stalls, then delivers its backlog at once


def _stalled_run(progress: bool, rate: float = 1.0, unseen_after: float = math.inf
                 ) -> tuple[tuple, dict[str, int], list]:
    """lidar2 on time but for a 1.5 s stall (its legs of [4.0, 5.5) arrive at 5.5 s, far
    beyond its learnt lateness); with ``progress`` every detector reports after each of its
    scans (10 Hz) that it has published everything up to it, as /<s>/legs/progress does.
    lidar3 sees no leg after ``unseen_after`` (its scans and reports go on)."""
    obs = [o for o in observations(3) if not (o.sensor == "lidar3" and o.t > unseen_after)]
    def arrives(t: float, sensor: str) -> float:
        return STALL_TO + 0.02 if sensor == "lidar2" and STALL_FROM <= t <= STALL_TO + 0.01 else t
    events = [(arrives(o.t, o.sensor), 0, o.t, o) for o in obs]
    if progress:
        events += [(arrives(k * 0.1, s), 1, k * 0.1, s) for s in SENSORS for k in range(int(WALK.duration * 10) + 1)]
    events.sort(key=lambda e: (e[0], e[2], e[1]))
    cfg = WindowConfig()
    live = LiveFusion(cfg)
    live.set_poses(POSES)
    live.expect(SENSORS)
    out, updates = LiveOutput(), []
    for rx, kind, t, item in events:
        now = rx / rate
        if kind:
            live.note_progress(item, t, received=now)
        else:
            live.add(item, received=now)
        if live.due(now):
            u = live.update(now=now)
            if u is not None:
                out.take(u)
                updates.append(u)
    out.finish(live)
    return _released((out.joined(), out.contacts, out.steps, None)), dict(live.after_window), updates


def test_a_stalled_detector_is_waited_for_by_its_progress():
    """A detector that stalls for 1.5 s of data, then delivers its backlog: by lateness alone
    the release goes on without it (its legs come after their window: the result is not
    the on-time one); with the detectors' progress reports the release waits for it and
    is bit-identical to the on-time run, while a detector that reports and sees nothing
    does not hold it (the on-time run's reports)."""
    obs = observations(3)
    on_time = _released(run_live(sorted(((o.t, o) for o in obs), key=lambda x: x[0]), WindowConfig(), 1.0))
    guessed, late, _ = _stalled_run(progress=False)
    assert late.get("lidar2", 0) > 0 and guessed != on_time
    reported, late, _ = _stalled_run(progress=True)
    assert late == {} and reported == on_time
    cfg = WindowConfig()
    _, _, updates = _stalled_run(progress=True, unseen_after=7.0)
    behind = [u.newest - u.horizon for u in updates if u.newest > 7.5]   # lidar3 reports, sees nothing
    assert behind and max(behind) <= cfg.lag + cfg.hop + 0.1 + 1e-9, max(behind)
