"""Events reconciled through the double support (core/double_support.py): analytic
cases of both rules, and the walker family's truth at the ends of a walk.

Family tolerances.  An inferred event is the other leg's event plus a double support
measured from two more events of the same walk, so its error is a sum of three
steady-stance event errors (FC within 0-40 ms late on these walkers, FO within
+-30 ms, measured with family_observations: exact shin centres, three 10 Hz sensors,
2 mm noise): 0.12 s.  The rule it replaces put the first contact of a walk
0.29-0.34 s early and the last push-off before a closing step 0.17-0.40 s early
(same walkers, before core.double_support)."""
import math
from dataclasses import replace

import numpy as np
import pytest

from gait_fusion.core.combination import combine
from gait_fusion.core.double_support import (
    HIDDEN_EVENT_GAP,
    HOVER_RATIO,
    MIN_DOUBLE_SUPPORT,
    SHARE_REACH,
    STEP_HISTORY,
    reconcile_events,
)
from gait_fusion.core.events import StanceIndex, mirrored_fo, speed_grid
from gait_fusion.core.gait_parameters import bouts_and_turns
from gait_fusion.core.steps import Contact
from gait_fusion.live.sliding_window import STEP_CONTEXT
from gait_fusion.offline.pipeline import FusionConfig, fuse, gait_from_trajectories
from gait_fusion.testing.family_observations import family_observations, identity_poses
from lidar_driver.sim.gait_family import Route, family_walker

ROUTE = Route((0.0, 0.0), 0.0, 8.0)
TOLERANCE = 0.12


def contact(side: str, fc: float, fo: float, lift: float = math.nan, from_rest: bool = False) -> Contact:
    return Contact(side, fc + 0.1, 0.0, 0.0, 0.1, fc_t=fc, fo_t=fo, lift_t=lift, from_rest=from_rest,
                   heading=(1.0, 0.0))


def reconciled(contacts: list[Contact]) -> list[Contact]:
    walk, turn = bouts_and_turns(contacts)
    return reconcile_events(contacts, walk, turn)


def test_a_foot_off_before_the_other_foots_contact_takes_the_walks_double_support() -> None:
    walk = [contact("left", 1.0, 1.72), contact("right", 1.6, 2.28), contact("left", 2.2, 2.9),
            contact("right", 2.8, 3.36), contact("left", 3.3, 3.2), contact("right", 3.9, 4.5)]
    out = reconciled(walk)
    # consistent double supports before the faulty FO: 0.12, 0.08, 0.10, 0.06 -> median of the last three 0.08
    assert out[4].fo_inferred and out[4].fo_t == pytest.approx(3.9 + 0.08)
    assert [k.fo_t for k in out[:4]] == [k.fo_t for k in walk[:4]] and not any(k.fo_inferred for k in out[:4])
    assert out[4].fc_t == walk[4].fc_t


def test_no_inference_across_a_missed_landing_of_the_other_foot() -> None:
    # the right's landing at 3.9 is missed: the left lands again (4.4) before the right's next
    # contact (5.0), whose FC is no end of the left's stance at 3.3 (its FO 3.2 stays as found)
    walk = [contact("left", 1.0, 1.72), contact("right", 1.6, 2.28), contact("left", 2.2, 2.9),
            contact("right", 2.8, 3.36), contact("left", 3.3, 3.2), contact("left", 4.4, 5.1),
            contact("right", 5.0, 5.6)]
    out = reconciled(walk)
    assert out[4].fo_t == 3.2 and not out[4].fo_inferred
    assert not any(k.fo_inferred or k.fc_inferred for k in out)


def _alternating(n: int) -> list[Contact]:
    """Left lands every 1.1 s from 1.0 s, right 0.6 s after each left landing (an
    asymmetric walk: the right lands at 6/11 of the left's step pair), FO 0.7 s after FC."""
    out = []
    for k in range(n):
        left = 1.0 + 1.1 * (k // 2)
        fc = left if k % 2 == 0 else left + 0.6
        out.append(contact("left" if k % 2 == 0 else "right", fc, fc + 0.7))
    return out


def test_a_hidden_landing_lands_at_the_walks_share_between_the_other_foots_landings() -> None:
    walk = _alternating(12)
    hidden = 9                                       # right, true FC 5.4 + 0.6 = 6.0; the rule put it 0.15 s late
    walk[hidden] = replace(walk[hidden], fc_t=6.15, fc_gap=HIDDEN_EVENT_GAP + 0.25)
    out = reconciled(walk)
    assert out[hidden].fc_inferred and out[hidden].fc_t == pytest.approx(6.0, abs=1e-9)
    assert [k.fc_t for k in out[:hidden]] == [k.fc_t for k in walk[:hidden]]
    assert not any(k.fc_inferred for i, k in enumerate(out) if i != hidden)
    # the double support that the hidden landing opens is not measured from its rule FC: no FO moves
    assert [k.fo_t for k in out] == [k.fo_t for k in walk] and not any(k.fo_inferred for k in out)


def test_a_hidden_foot_off_is_the_mirrored_one() -> None:
    walk = _alternating(8)
    # left FC 3.2, true FO 3.9; the spline across a 0.5 s gap of the leg put it at 3.85, after the right
    # landing at 3.8 (the alternation holds): the mirrored FO stands in
    walk[4] = replace(walk[4], fo_t=3.85, fo_gap=HIDDEN_EVENT_GAP + 0.35, fo_mirrored_t=3.9)
    out = reconciled(walk)
    assert out[4].fo_inferred and out[4].fo_t == 3.9
    assert [k.fo_t for i, k in enumerate(out) if i != 4] == [k.fo_t for i, k in enumerate(walk) if i != 4]
    # seen, it stays
    walk[4] = replace(walk[4], fo_gap=0.05)
    assert reconciled(walk)[4].fo_t == 3.85 and not reconciled(walk)[4].fo_inferred


@pytest.mark.parametrize("member", ["sharp", "plateau", "double", "asymmetric"])
def test_hidden_foot_offs_against_the_family_truth(member: str) -> None:
    # the left leg unseen for 0.7 s around three steady foot offs (a line layout's far leg behind the
    # near one): the spline across the gap put FO 0.18-0.27 s early (sharp, double, asymmetric at
    # 0.6 m/s); the mirrored FO's error is the swing's asymmetry about its peak (6-25 ms) plus the
    # landing's FC error and the peak's shift across the gap: 0.06 s
    w = family_walker(member, ROUTE, "slow", seed=1)
    falls = sorted((f for f in w.footfalls() if f.bout >= 0 and not f.turn and math.isfinite(f.fc_t)),
                   key=lambda f: f.fc_t)
    hidden = [f for f in falls[2:-3] if f.side == "left" and math.isfinite(f.fo_t)][:3]
    obs = [o for o in family_observations(w, seed=1)
           if not (o.side == "left" and any(abs(o.t - f.fo_t) <= 0.35 for f in hidden))]
    _, _, trajectories = fuse(combine(obs, identity_poses()), FusionConfig())
    _, steps, _ = gait_from_trajectories(trajectories, FusionConfig().steps)
    for f in hidden:
        near = [s for s in steps if s.side == f.side and abs(s.foot_contact_t - f.fc_t) <= 0.1]
        assert len(near) == 1, (member, f)
        assert abs(near[0].foot_off_t - f.fo_t) <= 0.06, (member, f, near[0])


@pytest.mark.parametrize("member", ["sharp", "double", "asymmetric", "variable", "stop_mid"])
def test_a_hidden_last_walking_landing_against_the_family_truth(member: str) -> None:
    # the leg unseen for 0.5 s around each walk's last walking landing at fast speed (the 20 m line's
    # far end, the landing leg behind the other): steps.mirrored_landing mirrors the swing's start
    # about its peak, and the FO rule puts that start early where the push-off merges with the
    # stance's acceleration: +122 / +221 / +207 ms (double, asymmetric, stop_mid). Its foot's
    # previous peak-to-FC time (double_support._hidden_closing_landing): measured -41...+14 ms;
    # the tolerance is the hidden foot off's (the swings' difference, the previous landing's FC
    # error on these shins, the peak's shift across the gap): 0.06 s
    w = family_walker(member, ROUTE, "fast", seed=1)
    falls = sorted((f for f in w.footfalls() if f.bout >= 0 and not f.turn and math.isfinite(f.fc_t)),
                   key=lambda f: (f.bout, f.fc_t))
    lasts = [b for a, b in zip(falls, falls[1:]) if math.isfinite(a.fo_t) and math.isnan(b.fo_t)]
    assert lasts
    for last in lasts:
        obs = [o for o in family_observations(w, seed=1) if not (o.side == last.side and abs(o.t - last.fc_t) <= 0.25)]
        _, _, trajectories = fuse(combine(obs, identity_poses()), FusionConfig())
        _, steps, _ = gait_from_trajectories(trajectories, FusionConfig().steps)
        near = [s for s in steps if s.side == last.side and abs(s.foot_contact_t - last.fc_t) <= 0.3]
        assert len(near) == 1, (member, last, near)
        assert near[0].foot_contact_inferred and abs(near[0].foot_contact_t - last.fc_t) <= 0.06, (member, last, near[0])


def test_a_hidden_landing_uses_only_the_contacts_a_live_window_keeps() -> None:
    walk = _alternating(12)
    hidden = 9
    walk[hidden] = replace(walk[hidden], fc_t=6.15, fc_gap=HIDDEN_EVENT_GAP + 0.25)
    assert SHARE_REACH + 1 <= STEP_CONTEXT
    kept = walk[hidden - SHARE_REACH - 1:]           # what the live fusion keeps before an unreleased step
    assert reconciled(kept)[SHARE_REACH + 1].fc_t == reconciled(walk)[hidden].fc_t
    # no seen landing of the same foot among the SHARE_REACH contacts before: the rule's FC stays
    lost = [replace(k, fc_gap=1.0) if 2 < i < hidden and k.side == "right" else k for i, k in enumerate(walk)]
    out = reconciled(lost)
    assert out[hidden].fc_t == 6.15 and not out[hidden].fc_inferred


def test_no_history_the_earliest_foot_off_the_alternation_allows() -> None:
    walk = [contact("left", 1.0, 1.5), contact("right", 1.6, 2.3)]
    out = reconciled(walk)
    assert out[0].fo_inferred and out[0].fo_t == pytest.approx(1.6 + MIN_DOUBLE_SUPPORT)
    assert out[1].fo_t == 2.3 and not out[1].fo_inferred


def test_the_mirrored_foot_off_comes_before_the_walks_double_support() -> None:
    walk = [contact("left", 1.0, 1.72), contact("right", 1.6, 2.28), contact("left", 2.2, 2.9),
            contact("right", 2.8, 3.36), replace(contact("left", 3.3, 3.2), fo_mirrored_t=4.05),
            contact("right", 3.9, 4.5)]
    out = reconciled(walk)
    assert out[4].fo_inferred and out[4].fo_t == 4.05        # not 3.9 + the median 0.08
    # a mirror before the other foot's landing (a short closing swing next): the median stands in
    walk[4] = replace(walk[4], fo_mirrored_t=3.85)
    out = reconciled(walk)
    assert out[4].fo_inferred and out[4].fo_t == pytest.approx(3.9 + 0.08)


def test_mirrored_foot_off_of_an_analytic_swing() -> None:
    # two Gaussian swing bumps peaking off the 200 Hz grid; the landing swing's FC 0.19 s after its peak
    t = speed_grid(0.0, 3.0, 200.0)
    p0, p1 = 1.0023, 2.0047
    speed = 3.0 * (np.exp(-0.5 * ((t - p0) / 0.1) ** 2) + np.exp(-0.5 * ((t - p1) / 0.1) ** 2))
    s = StanceIndex(int(np.argmax(t >= p0)), 0, 0.0, 0, 0, 0.0, int(np.argmax(t >= p1)), 0, 0.0)
    # the parabola through three samples 5 ms apart of a bump of 0.1 s SD errs by < 0.1 ms
    assert mirrored_fo(t, speed, s, p0 + 0.19) == pytest.approx(p1 - 0.19, abs=1e-4)


def test_first_step_from_standing_lands_one_double_support_before_the_trailing_foot_lifts() -> None:
    # the rule's FC of the leading foot at 2.10 (the end of its push-off), the trailing foot lifts at 2.50,
    # the stance closes with a double support of 0.10 (FO 3.12 - the trailing foot's FC 3.02)
    walk = [contact("right", 2.10, 3.12, from_rest=True), contact("left", 3.02, 3.66, lift=2.50),
            contact("right", 3.55, 4.21, lift=3.12)]
    out = reconciled(walk)
    assert out[0].fc_inferred and out[0].fc_t == pytest.approx(2.40)
    assert not out[1].fc_inferred and out[1].fc_t == 3.02


def test_first_contact_is_its_foot_off_mirrored_about_the_other_foots_swing_peak() -> None:
    # the leading foot's rule FC 2.10 is the end of its push-off; its foot off 2.81 (seen) and the
    # trailing foot's swing peak 2.545 between them: FC = 2 * 2.545 - 2.81 = 2.28
    lead = replace(contact("right", 2.10, 2.81, from_rest=True), fo_gap=0.05)
    trail = replace(contact("left", 2.75, 3.30, lift=2.42, from_rest=True), swing_top_t=2.545, fo_gap=0.05)
    nxt = replace(contact("right", 3.22, 3.73, lift=2.81), swing_top_t=3.01)
    out = reconciled([lead, trail, nxt])
    assert out[0].fc_inferred and out[0].fc_t == pytest.approx(2.28)
    # the trailing foot started from standing too, but the walk's first landing was the other foot's
    assert out[1].fc_t == 2.75 and not out[1].fc_inferred
    # a foot off not seen (in a gap of the leg's observations): the double support's rule
    out = reconciled([replace(lead, fo_gap=HIDDEN_EVENT_GAP + 0.1), trail, nxt])
    assert out[0].fc_t == pytest.approx(2.42 - (2.81 - 2.75))   # lift less the closing double support
    # a foot off before the other foot's swing peak is no end of the stance it swings in (a leg whose
    # data begin in the walk): the double support's rule
    out = reconciled([replace(lead, fo_t=2.50), trail, nxt])
    assert out[0].fc_t == pytest.approx(2.42 - MIN_DOUBLE_SUPPORT)


@pytest.mark.parametrize("speed", ["slow", "normal", "fast"])
@pytest.mark.parametrize("member", ["sharp", "plateau", "double", "shuffle", "variable", "stop_mid"])
def test_first_contact_of_every_walk_against_the_family_truth(member: str, speed: str) -> None:
    # the mirror's error is the foot off's (+-30 ms), the swing's asymmetry about its speed peak (6-25 ms)
    # and the difference of the stance's two double supports: 0.06 s; the double support's rule put these
    # up to 0.23 s off (sharp slow +56 ms, plateau fast -164 ms, variable slow +173 ms).  Limit: the
    # asymmetric walker's double supports differ, its first FC comes 56-85 ms late
    steps, bouts = _walk_events(member, speed)
    for footfalls in bouts:
        first = footfalls[0]
        near = [s for s in steps if s.side == first.side and abs(s.foot_contact_t - first.fc_t) <= 0.5]
        assert near, (member, first)
        assert min(abs(s.foot_contact_t - first.fc_t) for s in near) <= 0.06, (member, first, near)


def test_first_contact_kept_where_it_agrees_with_the_double_support() -> None:
    # a slow start whose leading swing was not found: the first contact is the trailing foot's, its FC holds
    walk = [contact("left", 3.56, 4.61, from_rest=True), contact("right", 4.36, 5.40, lift=3.74)]
    out = reconciled(walk)
    assert not out[0].fc_inferred and out[0].fc_t == 3.56


def _walk_events(member: str, speed: str):
    w = family_walker(member, ROUTE, speed, seed=1)
    _, _, trajectories = fuse(combine(family_observations(w, seed=1), identity_poses()), FusionConfig())
    _, steps, _ = gait_from_trajectories(trajectories, FusionConfig().steps)
    bouts: dict[int, list] = {}
    for f in w.footfalls():
        if f.bout >= 0 and not f.turn and math.isfinite(f.fc_t):
            bouts.setdefault(f.bout, []).append(f)
    return steps, [sorted(fs, key=lambda f: f.fc_t) for fs in bouts.values()]


@pytest.mark.parametrize("member,speed", [("sharp", "normal"), ("double", "normal"), ("stop_mid", "normal"),
                                          ("asymmetric", "fast")])
def test_walk_ends_against_the_family_truth(member: str, speed: str) -> None:
    steps, bouts = _walk_events(member, speed)
    for footfalls in bouts:
        first, last_pushed = footfalls[0], footfalls[-3]   # the last stance before the closing step
        lead = [s for s in steps if s.side == first.side and abs(s.foot_contact_t - first.fc_t) <= 0.5]
        assert lead, (member, first)
        assert min(abs(s.foot_contact_t - first.fc_t) for s in lead) <= TOLERANCE, (member, first, lead)
        closing = [s for s in steps if s.side == last_pushed.side and abs(s.foot_contact_t - last_pushed.fc_t) <= 0.15]
        assert len(closing) == 1, (member, last_pushed)
        assert abs(closing[0].foot_off_t - last_pushed.fo_t) <= TOLERANCE, (member, last_pushed, closing[0])


@pytest.mark.parametrize("member", ["sharp", "plateau", "double"])
def test_fast_walkers_foot_off_against_the_family_truth(member: str) -> None:
    # at 1.7 m/s the level rule's FO comes before the other foot's landing in most steady stances
    # (the push-off merges with the stance's acceleration: 50-200 ms early); the double support
    # flags it and the mirrored FO stands in
    steps, bouts = _walk_events(member, "fast")
    steady = [f for footfalls in bouts for f in footfalls[2:-3]]
    assert steady
    for f in steady:
        near = [s for s in steps if s.side == f.side and abs(s.foot_contact_t - f.fc_t) <= 0.1]
        assert len(near) == 1, (member, f)
        assert abs(near[0].foot_off_t - f.fo_t) <= TOLERANCE, (member, f, near[0])


def test_trailing_first_landing_after_the_leading_fo_at_the_next_stances_time_from_peak() -> None:
    # the trailing foot's first landing: swing peak 2.75, the rule's FC 3.17 after the leading foot's
    # FO 3.12; the leading foot's next stance lands 0.20 s after its swing peak (3.20 -> 3.40)
    walk = [contact("right", 2.10, 3.12, from_rest=True),
            replace(contact("left", 3.17, 3.66, lift=2.50), swing_peak_t=2.75),
            replace(contact("right", 3.40, 4.21, lift=3.12), swing_peak_t=3.20)]
    out = reconciled(walk)
    assert out[1].fc_inferred and out[1].fc_t == pytest.approx(2.95)
    # the first contact's double support is measured with the rule's FC (unmeasured: MIN_DOUBLE_SUPPORT)
    assert out[0].fc_t == pytest.approx(2.50 - MIN_DOUBLE_SUPPORT)
    # a trailing FC before the leading FO (the alternation holds): the rule's FC stays
    walk[1] = replace(walk[1], fc_t=3.02)
    assert reconciled(walk)[1].fc_t == 3.02 and not reconciled(walk)[1].fc_inferred


@pytest.mark.parametrize("member", ["sharp", "plateau", "double", "variable"])
def test_fast_trailing_first_landing_against_the_family_truth(member: str) -> None:
    # at 1.7 m/s the trailing foot's swing from standing decelerates no harder than its loading
    # response after FC: the level rule put its FC at the end of both, after the leading foot's FO,
    # 90-102 ms late (plateau, double); its swing peak plus the next stance's peak-to-FC time carries
    # that stance's FC error (0-40 ms late) and the two swings' difference (5-12 ms): 0.06 s
    steps, bouts = _walk_events(member, "fast")
    for footfalls in bouts:
        second = footfalls[1]
        near = [s for s in steps if s.side == second.side and abs(s.foot_contact_t - second.fc_t) <= 0.2]
        assert len(near) == 1, (member, second)
        assert abs(near[0].foot_contact_t - second.fc_t) <= 0.06, (member, second, near[0])


def _closing(n: int, closing_fc: float, closing_peak: float = 4.45) -> list[Contact]:
    """``_alternating(n)`` ending standing: its last two landings without a foot off, the
    closing step's FC by the rule at ``closing_fc``, its swing peak at ``closing_peak``;
    every other swing peaks 0.2 s before its FC."""
    walk = [replace(c, swing_peak_t=c.fc_t - 0.2) for c in _alternating(n)]
    walk[-2] = replace(walk[-2], fo_t=math.nan)
    walk[-1] = replace(walk[-1], fc_t=closing_fc, fo_t=math.nan, t=closing_fc + 0.1, swing_peak_t=closing_peak)
    return walk


def test_a_closing_step_lands_one_stride_after_its_foots_previous_landing() -> None:
    # steps 0.6 / 0.5 s (asymmetric): the median of four is the mean of one of each, the stride 1.1 s;
    # the closing step's foot landed last at 3.8 s, so it lands at 4.9 s, not at the rule's 5.02 s
    walk = _closing(8, 5.02)
    out = reconciled(walk)
    assert out[-1].fc_inferred and out[-1].fc_t == pytest.approx(4.9)
    assert out[-2].fc_t == walk[-2].fc_t and not out[-2].fc_inferred   # the last walking stance keeps its FC
    # only the contacts a live window keeps before the closing step, less the first (it reads as a
    # walk's start: a from-standing landing there is placed otherwise than in the whole walk)
    assert STEP_HISTORY + 2 <= STEP_CONTEXT - 1
    assert reconciled(walk[-(STEP_HISTORY + 3):])[-1].fc_t == pytest.approx(4.9)
    # a closing contact whose foot's previous stance has no foot off either (a slow walker's closing
    # half step, found as a stance of its own): the rule's FC stays
    walk[-3] = replace(walk[-3], fo_t=math.nan)
    assert reconciled(walk)[-1].fc_t == 5.02 and not reconciled(walk)[-1].fc_inferred
    # the other foot still walking (an FO): no closing step, the rule's FC stays
    walk = _closing(8, 5.02)
    walk[-2] = replace(walk[-2], fo_t=5.0)
    assert not reconciled(walk)[-1].fc_inferred
    # a closing swing that peaks 0.2 s before the rhythm's landing (a full swing into the floor,
    # not over HOVER_RATIO times the walk's 0.2 s peak-to-FC): its own FC stays
    assert 0.2 < HOVER_RATIO * 0.2 < 4.9 - 4.45
    walk = _closing(8, 4.95, closing_peak=4.7)
    assert reconciled(walk)[-1].fc_t == 4.95 and not reconciled(walk)[-1].fc_inferred


@pytest.mark.parametrize("speed", ["normal", "fast"])
@pytest.mark.parametrize("member", ["sharp", "plateau", "double", "asymmetric", "variable", "stop_mid"])
def test_closing_step_against_the_family_truth(member: str, speed: str) -> None:
    # the closing half step hovers into its landing: the level rule's FC is 48-119 ms off (sharp normal
    # -119, plateau normal +112, double normal +107); one stride after its foot's previous landing
    # carries that landing's FC error (0-40 ms late) and the walk's rhythm against the closing step's
    # (14-26 ms RMSE on the family's truth): 0.06 s.  At slow speed the closing half step is found
    # as a stance of its own (core.initiation.stop_swing) and keeps its FC
    steps, bouts = _walk_events(member, speed)
    for footfalls in bouts:
        last = footfalls[-1]
        near = [s for s in steps if s.side == last.side and abs(s.foot_contact_t - last.fc_t) <= 0.3]
        assert len(near) == 1, (member, last)
        assert abs(near[0].foot_contact_t - last.fc_t) <= 0.06, (member, last, near[0])
