"""The half steps at a walk's ends (core.initiation): the first from standing, slower
than min_swing_speed, lands a contact where the other leg then walks off, and nowhere
else; the last, closing beside the standing foot, lands the walk's last contact.

Analytic trajectories: each movement of a shin is a quintic (minimum-jerk) profile of
displacement D over duration T, peak speed 1.875 D / T, its states sampled exactly at
the spline's knots (the septic Hermite pieces reproduce a quintic exactly).  Family
walkers (lidar_driver.sim.gait_family) through the batch chain: every walk's first
stance is found (live = batch: test_gait_fusion_live_events.py, sharp slow)."""
import math

import numpy as np
import pytest

from gait_fusion.core.initiation import start_swings
from gait_fusion.core.spline import SplineTrajectory
from gait_fusion.core.steps import StepConfig, detect_contacts, speed_grid
from gait_fusion.testing.family_observations import family_gait, match_footfalls
from lidar_driver.sim.gait_family import Route, family_walker

CFG = StepConfig()
FORWARD = np.array([0.0, 1.0])


def moves(t0: float, t1: float, start: tuple[float, float], movements: list[tuple[float, float, np.ndarray]],
          dt: float = 0.05) -> SplineTrajectory:
    """A shin at ``start`` that makes the (t_begin, duration, displacement) movements."""
    knots = np.arange(t0, t1 + 1e-9, dt)
    states = np.zeros((len(knots), 4, 2))
    states[:, 0] = start
    for tb, dur, disp in movements:
        s = np.clip((knots - tb) / dur, 0.0, 1.0)
        inside = ((knots > tb) & (knots < tb + dur))[:, None]
        profile = (10 * s**3 - 15 * s**4 + 6 * s**5, (30 * s**2 - 60 * s**3 + 30 * s**4) / dur,
                   (60 * s - 180 * s**2 + 120 * s**3) / dur**2, (60 - 360 * s + 360 * s**2) / dur**3)
        for d, p in enumerate(profile):
            states[:, d] += (p[:, None] if d == 0 else p[:, None] * inside) * disp
    return SplineTrajectory(knots, states, data_t=knots.copy())


def walk_start(other_walks_off: bool = True, other_moves_too: bool = False):
    """Leg A's half step from standing (0.2 m in 0.7 s: 0.54 m/s, below min_swing_speed)
    at 1.0 s, then (B) a full swing at 2.0 s and A's next swing at 3.0 s."""
    a = moves(0.0, 5.0, (0.0, 0.0), [(1.0, 0.7, 0.2 * FORWARD), (3.0, 0.45, 0.7 * FORWARD)])
    b_moves = [(2.0, 0.45, 0.7 * FORWARD)] if other_walks_off else []
    if other_moves_too:   # a pivot: both shins turn about their midpoint
        b_moves.append((1.0, 0.7, -0.2 * FORWARD))
    b = moves(0.0, 5.0, (0.15, 0.0), b_moves)
    return a, b


def test_half_step_from_standing_lands_a_contact():
    a, b = walk_start()
    t = speed_grid(a.t_start, a.t_end, CFG.rate_hz)
    speed = np.linalg.norm(a.velocity(t), axis=1)
    assert CFG.rest_speed < speed[t < 2.0].max() < CFG.min_swing_speed
    contacts = detect_contacts(a, "left", CFG, other=b)
    first = contacts[0]
    assert first.from_rest and not first.in_place
    assert 1.35 < first.fc_t < 1.75                  # the half step's deceleration ends by 1.7 s
    assert first.fo_t == pytest.approx(3.0, abs=0.15)   # the push-off into A's next swing
    assert math.hypot(first.x - 0.0, first.y - 0.2) < 0.01   # it stands 0.2 m ahead


@pytest.mark.parametrize("case", ["other stays", "pivot"])
def test_no_contact_where_the_other_leg_does_not_walk_off(case):
    """A foot shifted while the other stays down (it never walks off), or both shins
    turning about their midpoint: no start swing, so no contact before A's swing."""
    a, b = walk_start(other_walks_off=case == "pivot", other_moves_too=case == "pivot")
    t = speed_grid(a.t_start, a.t_end, CFG.rate_hz)
    speed = np.linalg.norm(a.velocity(t), axis=1)
    assert start_swings(a, b, t, speed, np.array([int(np.argmax(speed))]), CFG, True) == []
    assert not [c for c in detect_contacts(a, "left", CFG, other=b) if c.fc_t < 2.9]


def test_no_start_swing_without_the_other_leg():
    a, _ = walk_start()
    t = speed_grid(a.t_start, a.t_end, CFG.rate_hz)
    speed = np.linalg.norm(a.velocity(t), axis=1)
    assert start_swings(a, None, t, speed, np.array([int(np.argmax(speed))]), CFG, True) == []


ROUTE = Route((0.0, 0.0), 0.0, 8.0)


@pytest.mark.parametrize("member,speed", [("sharp", "slow"), ("double", "slow"), ("asymmetric", "slow"),
                                          ("shuffle", "normal"), ("stop_mid", "slow")])
def test_every_walk_start_is_found(member, speed):
    """Each walking bout's first stance is found, its FC within 0.2 s: the leading
    foot's landing leaves no sharp mark on its shin (a slow walker's shin creeps from the
    push-off into the stance), so where the rule's FC opens a double support outside half
    to twice the one that closes the stance its FC comes from the trailing foot's lift
    less that double support (core.double_support); measured 0.01-0.2 s after the
    walkway's on these members (stop_mid slow: +0.195 s, its rule's FC kept at a ratio
    of 0.63)."""
    walker = family_walker(member, ROUTE, speed, seed=1)
    _, steps, _ = family_gait(walker)
    firsts = {}
    for f in walker.footfalls():
        if f.bout >= 0 and not f.turn and math.isfinite(f.fc_t) and f.bout not in firsts:
            firsts[f.bout] = f
    pairs = match_footfalls(steps, list(firsts.values()), slack=0.2)
    assert len(pairs) == len(firsts) >= 1, (len(pairs), len(firsts))


def walk_end(other_moves_too: bool = False):
    """A's last swing at 1.0 s and B's at 2.0 s (0.7 m each), then A's closing half step
    (0.2 m in 0.7 s: 0.54 m/s) at 2.6 s, both standing until 6 s."""
    a = moves(0.0, 6.0, (0.0, 0.0), [(1.0, 0.45, 0.7 * FORWARD), (2.6, 0.7, 0.2 * FORWARD)])
    b_moves = [(2.0, 0.45, 0.7 * FORWARD)]
    if other_moves_too:   # both shins turn about their midpoint as A steps
        b_moves.append((2.6, 0.7, -0.2 * FORWARD))
    b = moves(0.0, 6.0, (0.15, 0.35), b_moves)
    return a, b


def test_closing_half_step_lands_the_last_contact():
    a, b = walk_end()
    contacts = [c for c in detect_contacts(a, "left", CFG, other=b) if c.t > 1.2]
    assert len(contacts) == 2, [(c.t, c.x, c.y) for c in contacts]
    stood, last = contacts
    assert math.hypot(stood.x, stood.y - 0.7) < 0.01       # the stance before the half step
    assert math.hypot(last.x, last.y - 0.9) < 0.01         # where the half step closes
    assert 3.1 < last.fc_t < 3.35 and math.isnan(last.fo_t)  # it comes to rest as the half step ends (3.3 s)


def test_no_closing_half_step_where_both_shins_turn():
    a, b = walk_end(other_moves_too=True)
    assert len([c for c in detect_contacts(a, "left", CFG, other=b) if c.t > 1.2]) == 1


@pytest.mark.parametrize("member,speed", [("sharp", "slow"), ("double", "slow"), ("asymmetric", "slow"),
                                          ("shuffle", "normal"), ("pivot_turn", "slow"), ("passes", "slow")])
def test_every_walk_end_is_found(member, speed):
    """The walk's last stance -- the landing of the slow closing half step -- is found
    (FC within 0.15 s of the walkway's).  The slow walkers that stop before a turn end
    with a half step in two humps that creeps to rest 0.85 s after its peak
    (steps.HALF_STEP_SAMPLES; with the standing contact's 1.2 s of samples pivot_turn
    found 1 of its 2 walk ends, passes 1 of 6).  Limit: a walker who stops mid-walk
    (stop_mid) stands on both feet without a closing half step; that stance is not found."""
    walker = family_walker(member, ROUTE, speed, seed=1)
    _, steps, _ = family_gait(walker)
    lasts = {}
    for f in walker.footfalls():
        if f.bout >= 0 and not f.turn and math.isfinite(f.fc_t):
            lasts[f.bout] = f
    pairs = match_footfalls(steps, list(lasts.values()), slack=0.15)
    assert len(pairs) == len(lasts) >= 1, (len(pairs), len(lasts))


def closing_creep(creep: float, start: float = 2.35, duration: float = 0.5):
    """A's last swing at 1.0 s; B's at 2.0 s (0.7 m in 0.45 s), which (``creep`` > 0) does
    not land but goes on ``creep`` m in ``duration`` from ``start``, the family's termination
    hover; both stand until 6 s."""
    a = moves(0.0, 6.0, (0.0, 0.0), [(1.0, 0.45, 0.7 * FORWARD)])
    b_moves = [(2.0, 0.45, 0.7 * FORWARD)] + ([(start, duration, creep * FORWARD)] if creep else [])
    return a, moves(0.0, 6.0, (0.15, 0.35), b_moves)


def test_a_closing_swing_that_creeps_on_lands_at_its_end():
    """FC of the closing contact: where the creep decelerates into the rest (the
    half-level crossing after its strongest deceleration: the creep's quintic alone puts
    it at 2.35 + 0.5 x 0.93 = 2.81 s, the overlap with the swing's end a little earlier),
    not at the swing's first deceleration (2.0 + 0.45 x 0.93 = 2.42 s), which is where it
    lands when there is no creep.  Fails without steps.creep_landing (FC 2.42 s)."""
    for creep, (lo, hi) in ((0.15, (2.7, 2.85)), (0.0, (2.39, 2.45))):
        a, b = closing_creep(creep)
        last = [c for c in detect_contacts(b, "right", CFG, other=a) if c.t > 2.0]
        assert len(last) == 1, [(c.t, c.fc_t) for c in last]
        assert lo < last[0].fc_t < hi, (creep, last[0].fc_t)
        assert abs(last[0].y - (0.35 + 0.7 + creep)) < 0.01


def test_a_closing_swing_whose_hover_only_levels_off_lands_at_its_end():
    """A hover without a speed maximum (steps.hover_end): the creep (0.2 m in 0.7 s from
    2.1 s) overlaps the swing's deceleration, so the speed falls to a shoulder at ~0.5 m/s
    and on into the rest without rising (on the 20 m line, a closing step seen at 10 Hz
    from one far sensor: sharp normal's at 19.40 s, FC 0.31 s early by the first
    deceleration).  FC where the creep decelerates into the rest: its quintic's strongest
    deceleration at 2.1 + 0.7 x 0.79 = 2.65 s, before its end at 2.8 s.  Fails without
    the shoulder (FC 2.40 s, the swing's first deceleration)."""
    a, b = closing_creep(0.2, start=2.1, duration=0.7)
    t = speed_grid(2.0, 3.5, CFG.rate_hz)
    speed = np.linalg.norm(b.velocity(t), axis=1)
    after_peak = speed[int(np.argmax(speed)):]
    assert np.all(np.diff(after_peak[after_peak > CFG.rest_speed]) < 0)   # no speed maximum: it only levels off
    last = [c for c in detect_contacts(b, "right", CFG, other=a) if c.t > 2.0]
    assert len(last) == 1, [(c.t, c.fc_t) for c in last]
    assert 2.6 < last[0].fc_t < 2.75, last[0].fc_t
    assert abs(last[0].y - (0.35 + 0.7 + 0.2)) < 0.01


@pytest.mark.parametrize("member,speed", [("sharp", "normal"), ("sharp", "fast"), ("plateau", "normal"),
                                          ("stop_mid", "normal"), ("sharp", "slow"), ("pivot_turn", "slow"),
                                          ("passes", "slow"), ("pivot_turn", "fast"), ("passes", "fast")])
def test_closing_contacts_fc_at_the_heel_strike(member, speed):
    """The family's termination swing hovers (0.4-0.6 m/s, 0.13-0.22 m) before its heel strike:
    every walk's closing contact has its FC within 0.2 s of the walkway's (measured within
    0.12 s; 0.27-0.35 s early at the first deceleration).  A slow walker's last walking
    stance ends standing too (its next swing is the slow half step): a closing contact whose
    shin rests after it first slowed (the stance shin's roll over the foot), with its FC at
    the landing's deceleration like any observed landing (without it: no FC, and the
    event time its settle time, 0.39-0.43 s late)."""
    walker = family_walker(member, ROUTE, speed, seed=1)
    _, steps, _ = family_gait(walker)
    closing = [f for f in walker.footfalls() if f.bout >= 0 and not f.turn and math.isfinite(f.fc_t)
               and math.isnan(f.fo_t)]
    assert closing
    pairs = match_footfalls(steps, closing, slack=0.4)
    errors = [pairs[id(f)].foot_contact_t - f.fc_t for f in closing if id(f) in pairs]
    assert len(errors) == len(closing) and max(map(abs, errors)) < 0.2, errors


def test_a_start_swing_is_no_closing_half_step():
    """A slow shuffler (0.27 m/s) stands over 1.75 s in some stances, and its next swing
    stays below min_swing_speed: a start swing (core.initiation.start_swings) lands that
    stance's contact, so the same swing taken as a closing half step would land it twice
    (steps.with_half_step's ``peaks``; without that rule seeds 0 and 1 give 26 contacts
    with a repeat 0.01-0.02 s apart).  One contact per stance; 22 of its 24 stances
    found with FC within 0.15 s (the first landing off standing is not found, the closing
    contact has no FC: the limits of test_every_walk_start_is_found's shuffle normal)."""
    walker = family_walker("shuffle", ROUTE, "slow", seed=0)
    contacts, steps, _ = family_gait(walker)
    for side in ("left", "right"):
        times = np.sort([c.t for c in contacts if c.side == side])
        assert np.all(np.diff(times) > 0.5), times
    stances = [f for f in walker.footfalls() if f.bout >= 0 and math.isfinite(f.fc_t)]
    assert len(match_footfalls(steps, stances, slack=0.15)) >= len(stances) - 2
    assert len(contacts) <= len(stances)


def parted_start(b_from: float = 1.65, b_swings_early: bool = False):
    """A standing pair seen as one blob until A's first swing parts it: A's data begin at
    1.85 s inside that swing (0.35 m from 1.5 to 2.2 s), B's at ``b_from``, standing until
    its own swing at 2.6 s (or, ``b_swings_early``, swinging from 1.6 s as A does), A's
    next swing at 3.3 s."""
    a = moves(1.85, 6.0, (0.0, 0.0), [(1.5, 0.7, 0.35 * FORWARD), (3.3, 0.45, 0.7 * FORWARD)])
    b_moves = [(1.6, 0.45, 0.7 * FORWARD)] if b_swings_early else [(2.6, 0.45, 0.7 * FORWARD)]
    return a, moves(b_from, 6.0, (0.15, 0.0), b_moves)


@pytest.mark.parametrize("b_from", [1.65, 1.85])
def test_a_start_swing_where_the_pressed_pair_parts(b_from):
    """Both legs' data begin in the LOOKBACK before A's start swing, B's 0.2 s before A's
    or in the same instant (the blob parts into two candidates in one scan): B's stand is
    shown by its data up to A's landing (initiation.PARTED_TIME), not by ``rest_time``
    before the swing.  A's first stance is found, FC as its swing ends (2.2 s), FO at its
    next swing (3.3 s), 0.35 m ahead; none where B swings meanwhile (a walk already under
    way, its start unseen).  Fails without the rule (no contact before 3.7 s)."""
    a, b = parted_start(b_from)
    first = detect_contacts(a, "right", CFG, other=b)[0]
    assert first.from_rest and 2.1 < first.fc_t < 2.25, (first.t, first.fc_t)
    assert first.fo_t == pytest.approx(3.33, abs=0.05)
    assert math.hypot(first.x, first.y - 0.35) < 0.01
    a, b = parted_start(b_from, b_swings_early=True)
    assert not [c for c in detect_contacts(a, "right", CFG, other=b) if c.fc_t < 3.0]


def test_a_closing_half_steps_landing_is_one_contact():
    """plateau slow through the scan simulator (triangle, three LiDARs, seed 0): the walk's last
    half step (left, FC 11.51 s) was found both as the landing after the stance it left and
    as the closing contact of its own swing peak, two contacts at one FC, the second a false
    contact in a bout of its own.  One landing is one contact (steps.once_per_landing)."""
    from gait_fusion.offline.pipeline import run
    from gait_fusion.testing.evaluation import sim_setup
    from lidar_driver.sim.raycast import simulate
    from lidar_driver.sim.scene import preset

    scen = preset("triangle", "walk", "slow", seed=0, walker="plateau")
    shared, _ = sim_setup(scen)
    contacts = run(list(simulate(scen)), shared).contacts
    twice = [(a.side, round(a.fc_t - scen.t0, 3)) for i, a in enumerate(contacts) for b in contacts[i + 1:]
             if a.side == b.side and abs(a.fc_t - b.fc_t) < 0.01]
    assert len(contacts) >= 12 and not twice, twice
