"""Gait events (core/events.py, steps.py, gait_parameters.py) against the walker
family's truth (lidar_driver.sim.gait_family: FC, FO, heel footprint, bouts, turns).

The observations are the family's exact shin centres seen by three unsynchronised
10 Hz sensors with 2 mm isotropic noise (testing.family_observations), fused and
smoothed by the batch chain (combine, associate, spline) as gait_offline does.

Tolerances.  A leg gets ~30 observations/s; the stance anchor is a weighted mean
over the ~0.2-0.4 s the shin dwells (6-12 observations): 2 mm / sqrt(6) ~ 0.8 mm,
so a step (difference of two anchors) ~1.2 mm sigma, plus how far the anchor's
offset from the heel changes from stance to stance with the family's 2 % (8 %
for ``variable``) step variability (1-3 mm measured noise-free): the issue's 8 mm
RMSE target is the bound.  FC and FO are level crossings of the tangential
acceleration, |a_t| 5-35 m/s^2 with slopes of ~300-1000 m/s^3 at the crossing,
so the acceleration's noise after smoothing (~0.3-1 m/s^2) moves them by ~1-3 ms;
the rest is the definition's distance from the walkway's (the family's FC lies at
the end of the landing's deceleration within 0-30 ms, its FO at the onset of the
swing's acceleration within 5-30 ms, measured): the issue's 25 ms RMSE target is
the bound on the steady stances.  Steady stances: those of a walking bout after
its first and before its last three (gait initiation and termination: their
swings are not the steady swing the definitions are made for; docs/gait_fusion.md
gives their figures)."""
import math

import numpy as np
import pytest

from gait_fusion.core.events import StanceIndex, stance_indices
from gait_fusion.core.steps import StepConfig
from gait_fusion.testing.family_observations import family_gait, match_footfalls
from lidar_driver.sim.gait_family import Route, family_walker

ROUTE = Route((0.0, 0.0), 0.0, 8.0)


def estimate(walker, **kw):
    return family_gait(walker, seed=1, **kw)


def steady_footfalls(walker):
    """The walking bouts' footfalls after the first and before the last three of each bout."""
    by_bout: dict[int, list] = {}
    for f in walker.footfalls():
        if f.bout >= 0 and not f.turn and math.isfinite(f.fc_t):
            by_bout.setdefault(f.bout, []).append(f)
    return [f for fs in by_bout.values() for f in sorted(fs, key=lambda f: f.fc_t)[1:-3]]


matched = match_footfalls


def in_span(t, walker, label):
    return any(sp.label == label and sp.t_begin <= t <= sp.t_end for sp in walker.spans())


@pytest.mark.parametrize("member,speed", [("sharp", "normal"), ("double", "slow"), ("plateau", "normal"),
                                          ("shuffle", "normal"), ("asymmetric", "normal"),
                                          ("variable", "normal")])
def test_steady_stances_events_and_footprints(member, speed):
    walker = family_walker(member, ROUTE, speed, seed=1)
    _, steps, _ = estimate(walker)
    steady = steady_footfalls(walker)
    pairs = matched(steps, steady)
    assert len(pairs) == len(steady) and len(steady) >= 6, (len(pairs), len(steady))
    fc = [pairs[id(f)].foot_contact_t - f.fc_t for f in steady]
    fo = [pairs[id(f)].foot_off_t - f.fo_t for f in steady]
    assert np.sqrt(np.mean(np.square(fc))) <= 0.025, np.round(fc, 3)
    assert np.sqrt(np.mean(np.square(fo))) <= 0.025, np.round(fo, 3)
    truth = {(s.side, round(s.t, 6)): s for s in walker.steps()}
    # a step between two steady stances (the first steady one's step starts at the initiation's footprint)
    err = [pairs[id(f)].step_length - truth[(f.side, round(f.fc_t, 6))].step_length for f in steady[1:]
           if (f.side, round(f.fc_t, 6)) in truth]
    assert len(err) == len(steady) - 1 and all(math.isfinite(e) for e in err), err
    assert np.sqrt(np.mean(np.square(err))) <= 0.008, np.round(err, 4)
    # the footprint sits a per-walker constant from the heel: its spread along the walk is small
    along = [pairs[id(f)].foot_x - f.foot_x for f in steady]
    assert np.std(along) <= 0.004, np.round(along, 4)
    # every estimate between the steady stances is one of them (none false inside the steady walk)
    lo, hi = min(f.fc_t for f in steady), max(f.fc_t for f in steady)
    assert len([s for s in steps if lo - 0.1 <= s.foot_contact_t <= hi + 0.1]) == len(steady)


def test_standing_sway_makes_no_contact():
    walker = family_walker("standing", ROUTE, "normal", seed=1)
    contacts, steps, _ = estimate(walker)
    assert contacts == [] and steps == []


@pytest.mark.parametrize("swap", [False, True])
def test_pivot_turn_makes_no_contact_even_with_a_side_swap(swap):
    """The shins pivot about their midpoint and swap sides: nothing there is a stance.
    With ``swap`` the observations' side labels swap at the middle of the turn (a
    tracker that follows the positions, not the legs)."""
    walker = family_walker("pivot_turn", ROUTE, "normal", seed=1)
    turn = next(sp for sp in walker.spans() if sp.label == "turn")
    middle = 0.5 * (turn.t_begin + turn.t_end)
    other = {"left": "right", "right": "left"}
    side_of = (lambda side, t: other[side] if t > middle else side) if swap else None
    contacts, steps, _ = estimate(walker, side_of=side_of)
    assert not [c.t for c in contacts if turn.t_begin <= c.fc_t <= turn.t_end]
    walking = [s for s in steps if s.bout >= 0]
    assert len({s.bout for s in walking}) == 2   # the pass out and the pass back


def test_stepping_turn_steps_are_flagged_and_left_out():
    walker = family_walker("stepping_turn", ROUTE, "normal", seed=1)
    _, steps, summary = estimate(walker)
    turn = next(sp for sp in walker.spans() if sp.label == "turn")
    in_turn = [s for s in steps if turn.t_begin <= s.foot_contact_t <= turn.t_end]
    assert in_turn and all(s.turn == 1 and s.bout == -1 for s in in_turn)
    walking = [s for s in steps if s.bout >= 0]
    bouts = sorted({s.bout for s in walking})
    assert bouts == [0, 1]
    assert max(s.foot_contact_t for s in walking if s.bout == 0) < turn.t_begin
    assert min(s.foot_contact_t for s in walking if s.bout == 1) > turn.t_end
    # the summary is over the walking steps: the turn's steps change neither the distance nor the means
    assert summary["both"].steps == len(steps)
    plain = [s for s in steps if not s.turn]
    assert summary["both"].mean_step_length == pytest.approx(np.nanmean([s.step_length for s in plain]))


@pytest.mark.parametrize("member", ["sharp", "variable"])
def test_slow_walk_end_steps(member):
    """A slow walker (0.6 m/s) ends the walk with a half step whose shin never reaches
    min_swing_speed: the stance it leaves is a closing contact at its own rest, not at the
    rest after that half step (steps.closing_contact), so every step of the walk is within
    the steady bound but those of its ends: the last walking stance's (from a walking
    anchor to a rest one: the shin's lean at rest is not its mean lean in stance, measured
    10.6 / 8.4 mm) and the first from standing (core.initiation: its stance is found; the
    shin's pose in a stance that began with a push-off from standing is not the steady one,
    measured 13.1 / 18.7 mm) stay within the ends' bound.  With the rest average taken over
    the half step's start the walk's last step erred 24.3 / 16.9 mm."""
    walker = family_walker(member, ROUTE, "slow", seed=1)
    _, steps, _ = estimate(walker)
    truth = {(s.side, round(s.t, 6)): s for s in walker.steps()}
    falls = [f for f in walker.footfalls() if f.bout >= 0 and not f.turn and math.isfinite(f.fc_t)]
    pairs = matched(steps, falls, slack=0.2)   # the start's FC: up to 0.2 s late (test_every_walk_start_is_found)
    assert id(falls[0]) in pairs   # the start's half step lands a contact
    err = {k: pairs[id(f)].step_length - truth[(f.side, round(f.fc_t, 6))].step_length for k, f in enumerate(falls)
           if id(f) in pairs and (f.side, round(f.fc_t, 6)) in truth}
    err = {k: e for k, e in err.items() if math.isfinite(e)}
    assert len(err) >= len(falls) - 4, (len(err), len(falls))
    ends = {1, len(falls) - 2, len(falls) - 1}
    steady = [e for k, e in err.items() if k not in ends]
    assert max(map(abs, steady)) <= 0.010, np.round(steady, 4)
    assert all(abs(e) <= 0.025 for k, e in err.items() if k in ends), {k: round(e, 4) for k, e in err.items()}


def test_foot_off_is_the_push_off_not_a_wobble_of_a_long_stance():
    """A stance of 2.7 s (a walker standing before a slow turn step) whose leg wobbles once
    1.5 s before the push-off, with a steeper acceleration than the slow push-off's: FO is
    the push-off into the next swing (events.stance_indices), within the half width of its
    acceleration."""
    t = np.arange(0.0, 4.0, 0.005)

    def bump(centre: float, height: float, width: float) -> np.ndarray:
        return height * np.exp(-0.5 * ((t - centre) / width) ** 2)

    speed = bump(0.3, 1.5, 0.08) + bump(1.4, 0.15, 0.03) + bump(3.0, 0.8, 0.2) + 0.01
    a_t = np.gradient(speed, t)
    assert np.max(a_t[(t > 1.2) & (t < 1.5)]) > np.max(a_t[(t > 2.3) & (t < 3.0)])   # the wobble is steeper
    peaks = np.array([int(np.argmin(abs(t - 0.3))), int(np.argmin(abs(t - 3.0)))])
    cfg = StepConfig()
    si = stance_indices(t, speed, a_t, peaks, cfg.min_swing_speed, cfg.min_prominence)[0]
    assert isinstance(si, StanceIndex)
    fo = float(np.interp(si.fo, np.arange(len(t)), t))
    assert 2.5 <= fo <= 2.9, fo    # the push-off's acceleration peaks at 3.0 - 0.2 = 2.8 s


def test_foot_off_ignores_a_wiggle_on_the_push_offs_shoulder():
    """The next swing's acceleration (a Gaussian of 10 m/s^2 peaking at 2.8 s, sigma 80 ms)
    with a narrow dip 25 ms before its peak, a local minimum of |a_t| at 85 % of the peak: FO
    is its half-height crossing (2.8 - 1.177 sigma = 2.706 s), not the dip, which is no onset
    (events.KNEE_DEPTH; a knee at any local minimum of |a_t| put FO at the dip, 2.774 s; on
    the walker family's slow first pass, triangle, such a minimum at 93 % put FO 80 ms late)."""
    t = np.arange(0.0, 4.0, 0.002)

    def bump(centre: float, height: float, width: float) -> np.ndarray:
        return height * np.exp(-0.5 * ((t - centre) / width) ** 2)

    acc = bump(2.8, 10.0, 0.08) - bump(2.775, 1.0, 0.004) - bump(3.1, 10.0, 0.08)
    speed = bump(0.3, 1.5, 0.08) + 0.01 + np.concatenate(([0.0], np.cumsum(0.5 * (acc[1:] + acc[:-1]) * np.diff(t))))
    a_t = np.gradient(speed, t)
    window = (t > 2.6) & (t < 2.8)
    dip = np.flatnonzero(window)[np.argmin(np.where(np.gradient(a_t[window]) > 0, np.inf, a_t[window]))]
    peaks = np.array([int(np.argmin(abs(t - 0.3))), int(np.argmax(np.where(t > 2.5, speed, 0.0)))])
    cfg = StepConfig()
    si = stance_indices(t, speed, a_t, peaks, cfg.min_swing_speed, cfg.min_prominence)[0]
    assert isinstance(si, StanceIndex)
    fo = float(np.interp(si.fo, np.arange(len(t)), t))
    assert abs(fo - (2.8 - 1.177 * 0.08)) <= 0.005, (fo, t[dip])


def test_a_stance_ending_in_a_closing_half_step_leaves_before_its_next_landing():
    """A slow walker's last stance of a pass rolls on into the closing half step without
    resting, then the walker stands and turns (passes slow, triangle, three LiDARs, realistic
    sensor effects, scan simulator): its stance ends at the half step's onset
    (steps.until_half_step), not at the next swing after the turn (FO 8.6 s late before).
    Every walking stance's FO lies between its FC and the foot's next true landing, and the
    foot-off RMSE of the walking stances with one stays below 0.2 s (the half step's onset
    comes before its toe off: that stance's FO is 0.49 s early)."""
    from gait_fusion.offline.pipeline import FusionConfig, run
    from gait_fusion.testing.evaluation import sim_setup
    from lidar_driver.sim.effects import parse_effects
    from lidar_driver.sim.raycast import simulate
    from lidar_driver.sim.scene import preset

    scen = preset("triangle", "walk", "slow", seed=0, walker="passes", walker_options={"passes": 3}) \
        .with_effects(parse_effects("realistic", []))
    shared, _ = sim_setup(scen)
    steps = run(list(simulate(scen)), shared, FusionConfig()).steps
    falls = sorted((f for f in scen.walker.footfalls() if math.isfinite(f.fc_t)), key=lambda f: f.fc_t)
    walking = [f for f in falls if f.bout >= 0 and not f.turn]
    errors = []
    for f in walking:
        est = [s for s in steps if s.side == f.side and abs(s.foot_contact_t - f.fc_t) < 0.2]
        if not est or not math.isfinite(est[0].foot_off_t):
            continue
        nxt = min((g.fc_t for g in falls if g.side == f.side and g.fc_t > f.fc_t), default=math.inf)
        assert f.fc_t < est[0].foot_off_t < nxt, (f.side, f.fc_t - scen.t0, est[0].foot_off_t - scen.t0, nxt - scen.t0)
        if math.isfinite(f.fo_t):
            errors.append(est[0].foot_off_t - f.fo_t)
    assert len(errors) >= 2 * len(walking) / 3, (len(errors), len(walking))   # measured 26 of 36 (closing ones: no FO)
    assert math.sqrt(np.mean(np.square(errors))) < 0.2, np.round(errors, 3)


def shipped_run(layout: str, scen, sensors: tuple[str, ...], effects=None):
    """The offline pipeline on the scene's scans of ``sensors`` with the shipped
    config/<layout>.yaml restricted to them, and the effects' noise model where given
    (evaluation.shipped_config, as bench_gait_events runs it)."""
    from pathlib import Path

    from gait_fusion.offline.pipeline import FusionConfig, run
    from gait_fusion.testing.evaluation import shipped_config
    from lidar_driver.sim.raycast import simulate

    shared = shipped_config(Path(__file__).resolve().parents[4] / "config" / f"{layout}.yaml", sensors, effects)
    return run([s for s in simulate(scen) if s.frame_id in sensors], shared, FusionConfig())


def test_a_step_hidden_in_a_gap_after_a_turn_is_not_the_turns_landing():
    """After each in-place turn (passes slow, triangle, three LiDARs, realistic sensor
    effects, scan simulator, shipped_run) the legs' detections are withheld for 2.6-3.2 s
    while their sides are in doubt, and the walk's first step is hidden in that gap: the
    leg's stance observed before it (a turn step's) and the one after it are two stances
    (steps.step_in_gap), not one from the turn's landing on (its FC 4.7 s early without).
    Every walking stance whose contact lies in it (from 0.1 s before its FC, match_stances'
    slack) has its FC, where known, within 0.3 s of the true one, and every walking stance
    is found."""
    from lidar_driver.sim.effects import parse_effects
    from lidar_driver.sim.scene import preset

    effects = parse_effects("realistic", [])
    scen = preset("triangle", "walk", "slow", seed=0, walker="passes", walker_options={"passes": 3}) \
        .with_effects(effects)
    steps = shipped_run("triangle", scen, ("lidar1", "lidar2", "lidar3"), effects).steps
    falls = sorted((f for f in scen.walker.footfalls() if math.isfinite(f.fc_t)), key=lambda f: f.fc_t)
    walking = [f for f in falls if f.bout >= 0 and not f.turn]
    found = 0
    for f in walking:
        end = f.fo_t if math.isfinite(f.fo_t) else f.fc_t + 1.5
        est = [s for s in steps if s.side == f.side and f.fc_t - 0.1 <= s.t <= end]   # match_stances' slack
        found += bool(est)
        for s in est:
            if math.isfinite(s.foot_contact_t):
                assert abs(s.foot_contact_t - f.fc_t) < 0.3, (f.side, f.fc_t - scen.t0, s.foot_contact_t - scen.t0)
    assert found == len(walking), (found, len(walking))


def test_no_stance_spans_a_leg_unseen_for_longer_than_the_bridge():
    """A walker on the 20 m line seen by one LiDAR (pivot_turn slow, lidar1 alone,
    shipped_run) leaves its reach for ~20 s and comes back: the legs' contacts on either
    side of such a gap (> steps.MAX_BRIDGE) are detected apart, each side's end a real end
    of the data, so no stance reaches across it (a stance from the last landing before
    the gap to the first after it had its FC 20.5 s early).  Every walking stance found
    has its FC within 1 s of the true one."""
    from gait_fusion.core.steps import MAX_BRIDGE
    from gait_fusion.testing.evaluation import match_stances, sim_setup, true_stances
    from lidar_driver.sim.scene import preset
    from lidar_driver.sim.truth import walker_events

    scen = preset("line", "walk", "slow", seed=0, walker="pivot_turn")
    result = shipped_run("line", scen, ("lidar1",))
    for c in result.contacts:
        if math.isfinite(c.fc_t):
            assert result.trajectories[c.side].longest_gap(c.fc_t, c.t) <= MAX_BRIDGE, (c.side, c.fc_t - scen.t0, c.t - scen.t0)
    _, world_to_ref = sim_setup(scen)
    falls, _ = walker_events(scen.walker)
    stances = true_stances(falls, world_to_ref, "fc_t")
    pairs = match_stances(result.steps, stances, 0.1)
    errors = [result.steps[i].foot_contact_t - stances[j].fc_t for i, j in pairs.items()
              if stances[j].walking and math.isfinite(result.steps[i].foot_contact_t)]
    assert len(errors) >= 30, len(errors)   # measured 39 of 47 found (the rest out of reach)
    assert max(map(abs, errors)) < 1.0, np.round(errors, 3)


@pytest.mark.parametrize("member", ["pivot_turn", "passes"])
def test_a_fast_walkers_closing_contact_is_decided_from_its_rest(member):
    """A fast walker's closing half step hovers at ~0.45 m/s before its heel strike, so its
    shin rests 0.57 s after the swing peak and its rest average ends 1.22 s after it
    (pivot_turn and passes fast, line, three LiDARs, shipped_run): the standing contact is
    decided from the samples up to steps.STAND_SAMPLES after the peak, which must hold
    them (1.2 s left it without a rest, and the stance ran on to the turn's swing with
    its contact time mid-stand: a false contact and a missed stance).  Every walking
    stance that stood (over 1.5 s, or to the end of a walk) before the recording's last
    2 s is found with its FC, where known, within 0.2 s, and no contact is false inside a
    walking bout."""
    from gait_fusion.testing.evaluation import in_spans, match_stances, sim_setup, true_stances
    from lidar_driver.sim.scene import preset
    from lidar_driver.sim.truth import walker_events

    options = {"passes": 2} if member == "passes" else {}
    scen = preset("line", "walk", "fast", seed=0, walker=member, walker_options=options)
    steps = shipped_run("line", scen, ("lidar1", "lidar2", "lidar3")).steps
    _, world_to_ref = sim_setup(scen)
    falls, spans = walker_events(scen.walker)
    stances = true_stances(falls, world_to_ref, "fc_t")
    pairs = match_stances(steps, stances, 0.1)
    stood = [j for j, s in enumerate(stances) if s.walking and s.fc_t < scen.t0 + scen.duration - 2.0
             and not s.fo_t - s.fc_t <= 1.5]
    matched = {j: i for i, j in pairs.items()}
    assert stood and all(j in matched for j in stood), [stances[j].fc_t - scen.t0 for j in stood if j not in matched]
    errors = [steps[matched[j]].foot_contact_t - stances[j].fc_t for j in stood]
    assert max(abs(e) for e in errors if math.isfinite(e)) < 0.2, np.round(errors, 3)
    false_in = [steps[i].t - scen.t0 for i in range(len(steps)) if i not in pairs and in_spans(steps[i].t, spans)]
    assert not false_in, false_in


def test_a_hidden_closing_landing_is_mirrored_from_its_swing_start():
    """With one LiDAR (asymmetric normal, triangle, lidar1 alone, shipped_run) the walk's
    closing landing of the left leg falls in a gap of its observations: its FC is the
    swing's observed start mirrored about the swing's speed peak (steps.mirrored_landing,
    ``fc_inferred``), within 0.1 s of the true one (measured +0.05 s; without it FC was
    unknown and the contact time, 0.51 s after the landing, its only event time)."""
    from gait_fusion.testing.evaluation import match_stances, sim_setup, true_stances
    from lidar_driver.sim.scene import preset
    from lidar_driver.sim.truth import walker_events

    scen = preset("triangle", "walk", "normal", seed=0, walker="asymmetric")
    steps = shipped_run("triangle", scen, ("lidar1",)).steps
    _, world_to_ref = sim_setup(scen)
    falls, _ = walker_events(scen.walker)
    stances = true_stances(falls, world_to_ref, "fc_t")
    matched = {j: i for i, j in match_stances(steps, stances, 0.1).items()}
    closing = [j for j, s in enumerate(stances) if s.walking and math.isnan(s.fo_t) and s.side == "left"]
    assert closing and all(j in matched for j in closing)
    for j in closing:
        est = steps[matched[j]]
        assert math.isfinite(est.foot_contact_t) and abs(est.foot_contact_t - stances[j].fc_t) < 0.1, \
            (est.foot_contact_t - scen.t0, stances[j].fc_t - scen.t0)


def test_a_landing_hidden_in_a_gap_lands_between_the_other_foots_landings():
    """On the 20 m line (sharp slow, three LiDARs, scan simulator, shipped_run) the landing
    leg is often hidden behind the stance leg from one sensor while the others are far: no
    observation of it within 0.2 s of its landing.  The spline's FC across such a gap came
    0.13-0.17 s late; it is now placed between the other foot's landings at the walk's
    share of that step pair (core.double_support, ``foot_contact_inferred``).  Its error is
    that of the two neighbouring FCs by the rule (sd ~25 ms at this sampling, weighted ~0.5
    each) plus the share's change from step to step (the family's 2 % step variability
    ~10 ms): 60 ms is ~2.5 sigma.  Measured: 5 hidden landings, 4 inferred, errors -6 to
    +17 ms; the fifth has no seen landing of its foot among the contacts before it."""
    from gait_fusion.core.double_support import HIDDEN_EVENT_GAP
    from gait_fusion.testing.evaluation import match_stances, sim_setup, true_stances
    from lidar_driver.sim.scene import preset
    from lidar_driver.sim.truth import walker_events

    scen = preset("line", "walk", "slow", seed=0, walker="sharp")
    result = shipped_run("line", scen, ("lidar1", "lidar2", "lidar3"))
    _, world_to_ref = sim_setup(scen)
    falls, _ = walker_events(scen.walker)
    stances = true_stances(falls, world_to_ref, "fc_t")
    hidden = []
    for i, j in match_stances(result.steps, stances, 0.1).items():
        step, truth = result.steps[i], stances[j]
        if truth.walking and result.trajectories[step.side].data_gap(np.array([truth.fc_t]))[0] > HIDDEN_EVENT_GAP:
            hidden.append((step.foot_contact_inferred, step.foot_contact_t - truth.fc_t))
    inferred = [e for flag, e in hidden if flag]
    assert len(hidden) >= 4 and len(inferred) >= 3, hidden
    assert max(map(abs, inferred)) <= 0.06, hidden
