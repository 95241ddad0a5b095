"""Sliding-window live fusion against the batch result over the same data."""

import numpy as np
import pytest
from live_support import SENSORS, WALK, LiveOutput, assert_same_events, observations  # noqa: E402

from gait_fusion.core.combination import LEFT, RIGHT, combine
from gait_fusion.live.sliding_window import LiveFusion, WindowConfig
from gait_fusion.offline.pipeline import FusionConfig, fuse, gait_from_trajectories


def run_live(obs, cfg=WindowConfig()):
    live = LiveFusion(cfg)
    live.set_poses({n: m.pose for n, m in SENSORS.items()})
    out, latencies = LiveOutput(), []
    next_update = cfg.hop
    for o in obs:
        live.add(o)
        if o.t >= next_update:
            next_update += cfg.hop
            u = live.update()
            out.take(u)
            latencies += [(u.newest - leg.t[-1], u.watermark - leg.t[-1]) for leg in u.legs.values() if len(leg.t)]
    out.finish(live)
    return out.joined(), out.contacts, out.steps, latencies


def test_live_equals_batch_and_stitches_without_gaps():
    obs = run_obs = observations()
    legs, contacts, steps, latencies = run_live(run_obs)
    poses = {n: m.pose for n, m in SENSORS.items()}
    _, _, trajectories = fuse(combine(obs, poses), FusionConfig())
    batch_contacts, batch_steps, _ = gait_from_trajectories(trajectories, FusionConfig().steps)
    cfg = WindowConfig()
    for side, (t, p) in legs.items():
        gaps = np.diff(t)
        assert np.all(gaps > 0) and np.max(gaps) < 1.5 / cfg.path_rate_hz  # no repeats, no holes
        assert t[0] < WALK.duration * 0.05 and t[-1] > WALK.duration - 0.1
        diff = np.linalg.norm(p - trajectories[side].position(t), axis=1)
        # Stated tolerance: live within 0.5 mm of batch, a tenth of the smoothed
        # error against truth (~4-5 mm for this noise) so the live result is
        # statistically the batch one.  The window edge's pull decays over the
        # smoother's ~0.1 s kernel; lag = 0.6 s leaves it far behind.
        assert np.max(diff) < 5e-4
        step = np.linalg.norm(np.diff(p, axis=0), axis=1)
        assert np.max(step) < 4.5 / cfg.path_rate_hz  # no jump: peak shin speed ~2.2 m/s here
    assert [round(c.t, 6) for c in contacts] == pytest.approx([round(c.t, 6) for c in batch_contacts], abs=2e-3)
    assert len(steps) == len(batch_steps)
    for a, b in zip(steps, batch_steps):
        assert a.step_length == pytest.approx(b.step_length, abs=1e-3, nan_ok=True)
    assert_same_events(contacts, batch_contacts, steps, batch_steps)

    # latency from the slowest sensor's newest observation to the newest settled sample: lag + a hop
    # (windows end on the hop grid) + one path sample; the sensors' scan phases put the slowest up
    # to one scan period behind the newest
    assert max(w for _, w in latencies) <= cfg.lag + cfg.hop + 1.0 / cfg.path_rate_hz + 1e-9
    period = 1.0 / min(m.rate_hz for m in SENSORS.values())
    assert max(n for n, _ in latencies) <= cfg.lag + cfg.hop + period + 1.0 / cfg.path_rate_hz + 1e-9


def test_extrinsics_arrive_later_nothing_lost():
    obs = observations(seed=4)
    live = LiveFusion()
    live.add_many(obs[:60])
    u = live.update()
    assert sorted(u.waiting_for_extrinsics) == sorted(SENSORS) and not u.legs
    live.set_poses({n: m.pose for n, m in SENSORS.items()})
    u = live.update()
    assert u.legs and not u.waiting_for_extrinsics


def _occluded_reference(obs, lo=1.0, hi=6.0):
    """lidar1 (the reference, identity extrinsics) does not see the walk in [lo, hi]."""
    return [o for o in obs if not (o.sensor == "lidar1" and lo <= o.t <= hi)]


def test_backlog_of_a_sensor_without_extrinsics_is_fused_when_they_arrive():
    """lidar2/lidar3 have no extrinsics until t = 8 s (> window 3 s) while lidar1,
    the only sensor with a pose, is blind in [1, 6] s.  Their backlog (<= 60 s,
    extrinsics_wait) is fused when the poses arrive: the released trajectory
    covers [1, 6] s without a hole, matches the batch over the same data within
    the stated live tolerance (0.5 mm) and the truth (RMSE bound as in the
    batch test: ~4-5 mm smoothed error for this noise, 10 mm bound)."""
    obs = _occluded_reference(observations(seed=7))
    cfg = WindowConfig()
    live = LiveFusion(cfg)
    live.set_poses({"lidar1": SENSORS["lidar1"].pose})
    legs = {"left": [], "right": []}
    next_update, told = cfg.hop, False
    for o in obs:
        if not told and o.t >= 8.0:
            live.set_poses({n: m.pose for n, m in SENSORS.items()})
            told = True
        live.add(o)
        if o.t >= next_update:
            next_update += cfg.hop
            u = live.update()
            if not told:
                assert u.waiting_for_extrinsics == ["lidar2", "lidar3"] and u.backlog > 0
                assert not u.legs  # held: nothing released before the poses come (wait 60 s)
            for side, leg in u.legs.items():
                legs[side].append((leg.t, leg.position))
    u = live.update(final=True)
    for side, leg in u.legs.items():
        legs[side].append((leg.t, leg.position))
    assert u.backlog_dropped == 0
    _, _, batch = fuse(combine(obs, {n: m.pose for n, m in SENSORS.items()}), FusionConfig())
    for side, code in (("left", LEFT), ("right", RIGHT)):
        t = np.concatenate([a for a, _ in legs[side]])
        p = np.concatenate([b for _, b in legs[side]])
        assert np.all(np.diff(t) > 0) and np.max(np.diff(t)) < 1.5 / cfg.path_rate_hz
        assert t[0] < 0.5 and t[-1] > WALK.duration - 0.1
        assert np.max(np.linalg.norm(p - batch[side].position(t), axis=1)) < 5e-4
        assert np.sqrt(np.mean(np.sum((p - WALK.position(code, t)) ** 2, axis=1))) < 0.010


def test_backlog_is_bounded_by_extrinsics_wait():
    """A sensor that never gets extrinsics: the release proceeds extrinsics_wait
    behind the newest window's end (at most a hop before the newest observation)
    without it, and its older observations go."""
    obs = observations(seed=8)
    cfg = WindowConfig(extrinsics_wait=2.0)
    live = LiveFusion(cfg)
    live.set_poses({n: m.pose for n, m in SENSORS.items() if n != "lidar3"})
    next_update, released = cfg.hop, []
    for o in obs:
        live.add(o)
        if o.t >= next_update:
            next_update += cfg.hop
            u = live.update()
            released += [leg.t for leg in u.legs.values() if len(leg.t)]
            assert u.horizon <= o.t - cfg.extrinsics_wait + 1e-9 or not np.isfinite(u.horizon)
            # kept: the wait plus the window's context before the held horizon
            assert all(r[0] >= o.t - cfg.extrinsics_wait - cfg.window for r in live._rows)
    assert u.backlog_dropped > 0 and np.concatenate(released).max() > WALK.duration - cfg.extrinsics_wait - cfg.hop - 0.5


@pytest.mark.parametrize("kw, match", [(dict(hop=5.0), "hop"), (dict(lag=4.0), "lag"), (dict(window=0.1), "window"),
                                       (dict(extrinsics_wait=-1.0), "extrinsics_wait")])
def test_window_config_rejects_bad_values(kw, match):
    with pytest.raises(ValueError, match=match):
        WindowConfig(**kw)


def test_reconfigured_keeps_data_and_released_state():
    obs = observations(seed=6)
    live = LiveFusion()
    live.set_poses({n: m.pose for n, m in SENSORS.items()})
    live.add_many(obs[:200])
    first = live.update()
    other = live.reconfigured(WindowConfig(window=4.0), live.smoother, live.association, live.step_cfg)
    assert other.buffered == live.buffered and other.horizon == first.horizon
    other.add_many(obs[200:260])
    u = other.update()
    for leg in u.legs.values():
        assert np.all(leg.t > first.horizon)  # nothing released twice

