"""Live = batch at the event level on the walker family: the sliding window
(LiveFusion, updates every hop) releases the same stances as the batch chain over
the same observations, FC and FO within 2 ms, footprints within 1 mm, the same
bouts and turn flags (assert_same_events: the stated tolerance), for walkers that
start and stop (a slow start's half step: core.initiation), stop mid-walk, walk asymmetrically and shuffle.  A known limit:
around turns in place (stepping_turn, pivot_turn) 2 of 24-30 contacts differ
(a closing contact after a hidden landing 0.3 s apart, a turn step one side
finds), docs/gait_fusion.md; stop_mid slow (seed 2) has one stance only the batch finds, the
half step's landing before the stop, whose 4.5 s stand no window holds; with a side swap of the tracks in a pivot the batch
association relabels a whole pass and the live one window by window (the same
events on opposite sides).  The
release depends on the data only (the watermark, test_gait_fusion_watermark), so
the replay rate does not enter: updates come at the data's hop grid here."""
import numpy as np
import pytest
from live_support import LiveOutput, assert_placed_as_released, assert_same_events  # noqa: E402

from gait_fusion.core.combination import combine
from gait_fusion.live.sliding_window import LiveFusion, WindowConfig
from gait_fusion.offline.pipeline import FusionConfig, fuse, gait_from_trajectories
from gait_fusion.testing.family_observations import family_observations, identity_poses
from lidar_driver.sim.gait_family import Route, family_walker

ROUTE = Route((0.0, 0.0), 0.0, 6.0)


def feed_live(obs, poses, cfg=WindowConfig(), first_update=None):
    """The live core's output over ``obs`` (in data order): an update every hop of data time."""
    live = LiveFusion(cfg)
    live.set_poses(poses)
    out = LiveOutput()
    next_update = cfg.hop if first_update is None else first_update
    for o in obs:
        live.add(o)
        if o.t >= next_update:
            next_update += cfg.hop
            out.take(live.update())
    out.finish(live)
    return out


def live_and_batch(obs, cfg=WindowConfig()):
    out = feed_live(obs, identity_poses(), cfg)
    _, _, trajectories = fuse(combine(obs, identity_poses()), FusionConfig())
    contacts, steps, _ = gait_from_trajectories(trajectories, FusionConfig().steps)
    return out, contacts, steps


@pytest.mark.parametrize("member,speed", [("stop_mid", "fast"), ("asymmetric", "normal"),
                                               ("sharp", "slow"), ("shuffle", "normal")])
def test_live_events_equal_batch_on_the_family(member, speed):
    walker = family_walker(member, ROUTE, speed, seed=2)
    out, contacts, steps = live_and_batch(family_observations(walker, seed=2))
    assert len(contacts) >= 8
    assert_same_events(out.contacts, contacts, out.steps, steps)
    assert_placed_as_released(out, contacts)


def test_a_closing_contact_is_not_released_again_as_a_later_swings_stance():
    """A stepping turn after a walk (scan simulator, triangle, three LiDARs, seed 0): the walk's
    closing contact is released at its rest (6.9 s); a later window, holding the turn's first
    swing (9.4 s), found the same standing stance again as the stance of a swing that peaked
    before it (FC 6.53 s, contact 7.92 s) and released it a second time, a contact the batch
    has not.  No live contact repeats another's landing, and every live contact is one of the
    batch's, turn steps included (the live core fed the detectors' legs in data order, as
    bench_gait_events does; with the simulator's exact extrinsics and default detector
    settings here, the shipped configuration in test_stepping_turns_release_the_batch_events).
    """
    from gait_fusion.offline.pipeline import detect_all, detectors_for, run
    from gait_fusion.testing.evaluation import sim_setup
    from lidar_driver.sim.raycast import simulate
    from lidar_driver.sim.scene import preset

    scen = preset("triangle", "walk", "normal", seed=0, walker="stepping_turn")
    scans = list(simulate(scen))
    shared, _ = sim_setup(scen)
    batch = run(scans, shared).contacts
    obs = sorted(detect_all(scans, detectors_for(shared))[0], key=lambda o: o.t)
    cfg = WindowConfig()
    out = feed_live(obs, {s: shared.pose_of(s) for s in shared.sensors}, cfg, obs[0].t + cfg.hop)
    only_live = [(c.side, round(c.t - scen.t0, 3)) for c in out.contacts
                 if not any(b.side == c.side and abs(b.t - c.t) < 0.002 for b in batch)]
    landings = [(c.side, round(c.fc_t, 3)) for c in out.contacts if c.fc_t == c.fc_t]
    assert len(out.contacts) >= 16 and not only_live, only_live
    assert len(landings) == len(set(landings)), landings


@pytest.mark.parametrize("speed", ["normal", "fast"])
def test_stepping_turns_release_the_batch_events(speed):
    """A walk, a stepping turn in place and the walk back (scan simulator, triangle, three
    LiDARs, seed 0, the shipped configuration), the live core fed the detectors' legs in data
    order: the same stances
    as the batch, turn steps included, FC and FO within 2 ms, anchors and footprints within
    1 mm (assert_same_events).  Normal: a window ending 0.16 s after the right leg's last
    observation took that for the end of its data and released the stance after its 0.95 m/s
    turn swing as a closing contact (FC 9.61 s); the leg is seen again and swings 1.55 s
    later, and the batch has no stance there (a leg's data end in a window only when it has
    been unseen for ``lag``).  Fast: the window ending at 9.75 s placed the unlabelled
    observations of the crossing legs in its last 0.35 s otherwise than the batch (its
    backward sweep had nothing after them) and its right spline swung to 0.79 m/s, ending a
    turn stance at FO 9.47 s against the batch's 11.77 s (an event that reads observations
    whose association may change is held: association.settled_before)."""
    out, result = _shipped_live_and_batch("triangle", "stepping_turn", speed)
    assert len(result.contacts) >= 16
    assert_same_events(out.contacts, result.contacts, out.steps, result.steps)


def test_a_standing_stance_waits_for_the_data_its_decision_needs():
    """A stance whose FO comes more than STAND_DECIDED after its landing peak stood (the batch
    decides it as a closing contact from the data STAND_DECIDED + PEAK_AFTER_FO past the peak).
    A window that ends between the next swing's confirmation and that instant holds the FO but
    not the decision: it releases no contact of that stance (it made a walking contact 0.5 s
    from the batch's closing one, shuffle slow: left 8.977 against 8.465 s, 11.013 against
    10.525 s).  Every window end on a 0.02 s grid, the batch spline cut at it (no edge effect,
    so what is checked is the rule): every contact found is one of the batch's, none a walking
    stance that stood."""
    from gait_fusion.core.steps import STAND_DECIDED, detect_contacts

    walker = family_walker("shuffle", Route((0.0, 0.0), 0.0, 8.0), "slow", seed=1)
    _, _, trajectories = fuse(combine(family_observations(walker, seed=1), identity_poses()), FusionConfig())
    batch, _, _ = gait_from_trajectories(trajectories, FusionConfig().steps)
    left, right = trajectories["left"], trajectories["right"]
    checked = 0
    for horizon in np.arange(left.t_start + 3.0, left.t_end - 0.5, 0.02):
        for c in detect_contacts(left, "left", FusionConfig().steps, t_to=horizon, open_end=False, other=right):
            assert not (np.isfinite(c.fo_t) and c.fo_t > c.swing_peak_t + STAND_DECIDED), (horizon, c.t)
            assert any(b.side == "left" and abs(b.t - c.t) < 2e-3 for b in batch), (horizon, c.t)
            checked += 1
    assert checked > 500


@pytest.mark.parametrize("speed", ["slow", "fast"])
def test_a_turn_stance_is_decided_from_a_window_that_holds_its_landing_swing(speed):
    """Three passes on the triangle with turns in place (scan simulator, three LiDARs, seed 0),
    the live core fed the detectors' legs in data order.  A turn stance is decided up to ~4 s
    after its landing swing's peak (its FO comes late), and its decision reads the leg's
    slowest instant up to LOOKBACK before that peak and the other leg's travel across the
    swing: a 4.5 s window then starts inside what it reads.  Live, fast: the batch's 16.82 s
    turn stance was never released; slow: a window starting 0.37 s before the right foot's
    28.9 s swing, the left leg unseen from 0.04 s after its start, bridged the left leg's gap
    differently and released a step in place the batch rejects.  The windows reach back
    LOOKBACK + REACH_MARGIN before the next stance's landing peak: every batch contact is
    released live within 2 ms, and every live contact is one of the batch's.  Slow: the left
    turn step landing at 29.88 s (true FC 29.90 s) swings in a 1.2 s gap of that leg's
    observations; the batch judged it against the previous swing, 5.6 s back before the 180
    degree turn, and dropped it as the spline ringing back, the windows (without that swing)
    against the next one and kept it; both now judge it against the next (steps.RING_REACH)."""
    from gait_fusion.offline.pipeline import detect_all, detectors_for, run
    from gait_fusion.testing.evaluation import sim_setup
    from lidar_driver.sim.raycast import simulate
    from lidar_driver.sim.scene import preset

    scen = preset("triangle", "walk", speed, seed=0, walker="passes", walker_options={"passes": 3})
    scans = list(simulate(scen))
    shared, _ = sim_setup(scen)
    result = run(scans, shared)
    obs = sorted(detect_all(scans, detectors_for(shared))[0], key=lambda o: o.t)
    cfg = WindowConfig()
    out = feed_live(obs, {s: shared.pose_of(s) for s in shared.sensors}, cfg, obs[0].t + cfg.hop)

    def same(a, b):
        return a.side == b.side and abs(a.t - b.t) < 2e-3

    only_batch = [(b.side, round(b.t - scen.t0, 3)) for b in result.contacts if not any(same(c, b) for c in out.contacts)]
    only_live = [c for c in out.contacts if not any(same(c, b) for b in result.contacts)]
    assert len(result.contacts) >= 24 and not only_batch, only_batch
    assert not only_live, [(c.side, round(c.t - scen.t0, 3)) for c in only_live]


def _shipped_live_and_batch(layout: str, member: str, speed: str):
    """A layout (scan simulator, three LiDARs, seed 0, the shipped configuration, as gait_offline
    and the live graph run: bench_live_rates), the live core fed the detectors' legs in data
    order, and the batch over the same scans."""
    from pathlib import Path

    from gait_fusion.offline.pipeline import detect_all, detectors_for, run
    from gait_fusion.testing.evaluation import shipped_config
    from lidar_driver.sim.raycast import simulate
    from lidar_driver.sim.scene import preset

    scen = preset(layout, "walk", speed, seed=0, walker=member)
    scans = list(simulate(scen))
    shared = shipped_config(Path(__file__).resolve().parents[4] / "config" / f"{layout}.yaml",
                            ("lidar1", "lidar2", "lidar3"))
    result = run(scans, shared)
    obs = sorted(detect_all(scans, detectors_for(shared))[0], key=lambda o: o.t)
    cfg = WindowConfig()
    return feed_live(obs, {s: shared.pose_of(s) for s in shared.sensors}, cfg, obs[0].t + cfg.hop), result


def _line_live_and_batch(member: str, speed: str):
    return _shipped_live_and_batch("line", member, speed)


def test_a_walks_double_support_reaches_back_past_the_live_context():
    """sharp fast on the line: the far legs' foot offs are inferred on many stances (other foot's
    FC plus the walk's median double support of the last HISTORY consistent ones), and those lie
    further back than the STEP_CONTEXT contacts a live window keeps: live FOs were 13.4 ms and
    34.1 ms off the batch's on 8 stances.  The walk's double supports are kept across windows
    (double_support.DoubleSupportHistory): the released steps are the batch's, FC and FO within
    2 ms, footprints within 1 mm, the same bouts and turn flags (the contacts' own FOs, before
    the double support replaces them, are 1-2.1 ms apart here)."""
    out, result = _line_live_and_batch("sharp", "fast")
    _assert_same_steps(out.steps, result.steps)


def _assert_same_steps(live, batch) -> None:
    """The released steps are the batch's: FC and FO within 2 ms, footprints within 1 mm, the same
    bouts and turn flags."""
    assert len(batch) >= 24 and len(live) == len(batch)
    for a, b in zip(live, batch):
        assert a.foot_contact_t == pytest.approx(b.foot_contact_t, abs=2e-3, nan_ok=True)
        assert a.foot_off_t == pytest.approx(b.foot_off_t, abs=2e-3, nan_ok=True)
        assert np.hypot(a.foot_x - b.foot_x, a.foot_y - b.foot_y) < 1e-3
        assert (a.bout, a.turn) == (b.bout, b.turn)


def test_a_leg_hidden_for_less_than_the_bridge_has_not_ended_its_data():
    """shuffle slow on the line: the far leg is hidden for 0.8 s at a time (its foot off inside).
    A window ending 0.78 s after its last observation took that for the end of its data and
    released its stance as a closing contact (no FO); the batch bridges gaps up to MAX_BRIDGE and
    sees the leg swing again after it: a walking stance.  The live walk then split into bouts
    the batch has not (55 steps numbered apart).  A leg's data end in a window only where it has
    been unseen for MAX_BRIDGE, as in the batch: the same steps and bouts."""
    out, result = _line_live_and_batch("shuffle", "slow")
    _assert_same_steps(out.steps, result.steps)


def test_a_standing_leg_seen_again_lands_no_second_contact():
    """stop_mid fast on the line: the left leg stands 5.5-8.9 s, hidden from 7.0 to 8.4 s.  A window
    starting in that gap took the leg's first observations after it for a landing (FC 8.43 s, FO
    8.86 s: the standing stance's own foot off) and released a contact the batch has not; the
    steps after it became turn steps.  A contact landing before its foot left the floor in the
    leg's last stance is that stance again: every live contact is one of the batch's, with the
    same bouts and turn flags."""
    out, result = _line_live_and_batch("stop_mid", "fast")

    def same(a, b):
        return a.side == b.side and abs(a.t - b.t) < 2e-3

    only_live = [(c.side, round(c.t % 100, 3)) for c in out.contacts if not any(same(c, b) for b in result.contacts)]
    assert len(result.contacts) >= 24 and not only_live, only_live
    assert len(out.steps) == len(result.steps)
    assert [(s.bout, s.turn) for s in out.steps] == [(s.bout, s.turn) for s in result.steps]


def test_a_step_waits_for_the_hidden_landing_its_foot_off_depends_on():
    """A step's FO is checked against the other foot's next landing (a double support); where that
    landing was hidden, core.double_support places it between this foot's landings, so it is
    known only once this foot lands again.  The live core released the step before (sharp
    normal, line: FO 15.87 s inferred against the batch's 15.745 s seen): it holds it until then
    (LiveFusion._ready_count)."""
    from dataclasses import replace

    from gait_fusion.core.double_support import HIDDEN_EVENT_GAP
    from gait_fusion.core.gait_parameters import step_parameters
    from gait_fusion.core.steps import Contact

    def contact(side, t, fc_gap=0.1):
        return Contact(side, t, 0.0, 0.6 * t, 0.1, fc_t=t - 0.2, fo_t=t + 0.45, fc_gap=fc_gap)

    seen = [contact("right", 1.0), contact("left", 1.55), contact("right", 2.1), contact("left", 2.65)]
    hidden = [*seen[:3], replace(seen[3], fc_gap=2 * HIDDEN_EVENT_GAP)]
    for contacts, ready in ((seen, 3), (hidden, 2), ([*hidden, contact("right", 3.2)], 4)):
        assert LiveFusion._ready_count(step_parameters(contacts), contacts) == ready
    out, result = _line_live_and_batch("sharp", "normal")
    live = {round(s.t, 3): s.foot_off_t for s in out.steps}
    checked = [s for s in result.steps if s.foot_off_inferred == 0 and round(s.t, 3) in live
               and abs(live[round(s.t, 3)] - s.foot_off_t) < 2e-3]
    assert len(checked) >= len(result.steps) - 4
    late = [round(s.t % 100, 3) for s in result.steps if round(s.t, 3) in live and abs(live[round(s.t, 3)] - s.foot_off_t) > 0.05]
    assert not late, late


def _confirmed(traj, peak_t: float, cfg) -> float:
    """When the speed of ``traj`` has fallen by min_prominence after its swing peak at
    ``peak_t`` (where a window that holds it to ``event_lag`` before its end finds the
    stance before that peak; inf: never)."""
    t = np.arange(peak_t, traj.t_end, 1.0 / cfg.rate_hz)
    speed = np.linalg.norm(traj.velocity(t), axis=1)
    fallen = np.flatnonzero(speed <= speed[0] - cfg.min_prominence)
    return float(t[fallen[0]]) if len(fallen) else np.inf


@pytest.mark.parametrize("member,speed", [("stop_mid", "fast"), ("shuffle", "slow")])
def test_a_stance_is_placed_while_its_next_swing_rises(member, speed):
    """A window whose cut lies in the next swing's rise past the landing swing's speed
    (steps.rising_peak) places the stance before the next swing peak is confirmed: its
    /gait/steps message goes out from an update whose newest observation comes less than
    ``event_lag`` after the batch spline's confirmation of that peak (without the rule a
    window finds the stance only once its event horizon, ``event_lag`` before its end, has
    passed the confirmation on its own spline, within a few ms of the batch's: 20 ms
    allowed), and every message is still the batch's contact within the stated tolerance,
    each once, no later than its release with final events (assert_placed_as_released).
    The walks of bench_gait_event_rules (8 m, seed 1) where a stance goes out that early."""
    walker = family_walker(member, Route((0.0, 0.0), 0.0, 8.0), speed, seed=1)
    obs = family_observations(walker, seed=1)
    cfg = FusionConfig()
    _, _, trajectories = fuse(combine(obs, identity_poses()), cfg)
    contacts, _, _ = gait_from_trajectories(trajectories, cfg.steps)
    window = WindowConfig()
    live = LiveFusion(window)
    live.set_poses(identity_poses())
    out = LiveOutput()
    sent: list[tuple[object, float]] = []
    for o in obs:
        live.add(o)
        if live.due():   # as gait_fusion_node
            u = live.update()
            out.take(u)
            sent += [(c, u.newest) for c in u.placed]
    out.finish(live)
    assert_placed_as_released(out, contacts)
    walking = [c for c in contacts if np.isfinite(c.fo_t) and np.isfinite(c.next_swing_t)]
    early = 0
    for b in walking:
        newest = next(n for c, n in sent if c.side == b.side and abs(c.t - b.t) < 2e-3)
        early += newest < _confirmed(trajectories[b.side], b.next_swing_t, cfg.steps) + window.event_lag - 0.02
    assert len(walking) >= 8 and early >= 1


def test_a_closing_step_reads_its_predecessors_landings_as_released():
    """variable fast on the line: a closing step lands one stride of the walk's rhythm after its
    foot's previous landing (core.double_support's closing step), the rhythm read from the walk's
    last landings.  A window's first kept contacts lack the context that placed them, so the live
    core read one of them otherwise and put the closing FC 37 ms from the batch's.  The landings
    of released steps are read as released (DoubleSupportHistory.released_fc): the same steps."""
    out, result = _line_live_and_batch("variable", "fast")
    _assert_same_steps(out.steps, result.steps)
