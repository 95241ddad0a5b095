"""Gait parameters and the walk summary against an exact zig-zag walk: contacts
placed analytically (step length L along a turning line of progression, step
width W), so every value is known in closed form."""
from __future__ import annotations

import math

import numpy as np
import pytest

from gait_fusion.core.gait_parameters import WalkTally, step_parameters, summarise, walking_distance
from gait_fusion.core.steps import Contact

L, W, T = 0.62, 0.11, 0.55   # step length, step width, step time


def zigzag(n: int, heading: float = 0.3) -> list[Contact]:
    """n alternating contacts along a straight line of progression at ``heading``."""
    d, normal = np.array([math.cos(heading), math.sin(heading)]), np.array([-math.sin(heading), math.cos(heading)])
    out = []
    for i in range(n):
        side = "left" if i % 2 == 0 else "right"
        p = i * L * d + (W / 2 if side == "left" else -W / 2) * normal
        out.append(Contact(side, 1.0 + i * T, float(p[0]), float(p[1]), 0.05))
    return out


def test_long_walk_every_step_exact():
    """10 000 contacts (about 1.5 hours of walking): every step after the first
    two has its exact length, width, times and stride."""
    steps = step_parameters(zigzag(10_000))
    inner = steps[2:]
    for k, want in (("step_length", L), ("step_width", W), ("step_time", T),
                    ("stride_length", 2 * L), ("stride_time", 2 * T)):
        v = np.array([getattr(s, k) for s in inner])
        assert np.max(np.abs(v - want)) < 1e-9, k


def test_missed_contact_makes_the_step_undefined():
    cs = zigzag(9)
    del cs[4]                   # one left contact missed: right, right in a row
    steps = step_parameters(cs)
    after = next(s for s in steps if s.t == cs[4].t)
    assert math.isnan(after.step_length) and after.stride_length == pytest.approx(2 * L)


def test_tally_so_far_equals_the_truth_after_every_step():
    """The live summary (constant memory) after each released step: n steps,
    cadence 60/T, distance (n - 1) L along the line (from 3 contacts on, when
    a stride gives the progression; two give the straight contact-to-contact
    distance), speed L/T, means exact."""
    steps = step_parameters(zigzag(40))
    tally, left = WalkTally(), WalkTally("left")
    for n, s in enumerate(steps, start=1):
        tally.add(s)
        left.add(s)
        got = tally.summary()
        assert got.steps == n
        if n == 2:
            assert got.walking_distance == pytest.approx(math.hypot(L, W), abs=1e-12)
        if n >= 2:
            assert got.cadence == pytest.approx(60.0 / T, rel=1e-12)
        if n >= 3:
            assert got.walking_distance == pytest.approx((n - 1) * L, abs=1e-9)
            assert got.speed == pytest.approx(L / T, rel=1e-9)
        if n >= 3:
            assert got.mean_step_length == pytest.approx(L, abs=1e-9)
            assert got.mean_step_width == pytest.approx(W, abs=1e-9)
    assert left.summary().cadence == pytest.approx(60.0 / T, rel=1e-12)   # 2 x strides/min
    assert left.summary().walking_distance == pytest.approx((left.n - 1) * 2 * L, abs=1e-9)
    assert summarise(steps) == tally.summary()


def test_walking_distance_follows_a_turn():
    """20 steps east, then 20 north (a right-angle turn of the line of
    progression): 39 L along it, the corner cut by less than half a step (the
    local progression is the chord over one stride)."""
    cs = []
    for i in range(40):
        centre, heading = (np.array([i * L, 0.0]), 0.0) if i < 20 else (np.array([19 * L, (i - 19) * L]), math.pi / 2)
        normal = np.array([-math.sin(heading), math.cos(heading)])
        p = centre + (W / 2 if i % 2 == 0 else -W / 2) * normal
        cs.append(Contact("left" if i % 2 == 0 else "right", i * T, float(p[0]), float(p[1]), 0.05))
    assert walking_distance(cs) == pytest.approx(39 * L, abs=L / 2)


def test_tally_refuses_steps_out_of_time_order():
    steps = step_parameters(zigzag(4))
    tally = WalkTally()
    tally.add(steps[2])
    with pytest.raises(ValueError, match="time order"):
        tally.add(steps[1])


def test_a_pause_ends_the_walk():
    """Two walks of 20 contacts 10 s apart: nothing is measured across the pause
    (the second walk's first contact has no step or stride, its second no stride),
    and the summary adds the walks' times and distances, the pause left out."""
    a = zigzag(20)
    b = [Contact(c.side, c.t + a[-1].t + 10.0, c.x + 5.0, c.y + 5.0, c.speed) for c in zigzag(20)]
    steps = step_parameters(a + b)
    first, second = steps[20], steps[21]
    assert math.isnan(first.step_length) and math.isnan(first.stride_length) and math.isnan(first.step_time)
    assert second.step_length == pytest.approx(L, abs=1e-9) and math.isnan(second.stride_length)
    assert all(s.step_length == pytest.approx(L, abs=1e-9) for s in steps[22:])
    got = summarise(steps)
    assert got.ambulation_time == pytest.approx(2 * 19 * T, abs=1e-9)
    assert got.cadence == pytest.approx(60.0 / T, rel=1e-12)
    assert got.walking_distance == pytest.approx(2 * 19 * L, abs=1e-9)
    assert got.speed == pytest.approx(L / T, rel=1e-9)


def test_closing_contacts_are_paired_by_their_landing():
    """The end of a walk: the last step (L / 2) lands, then the other foot closes beside it.
    Both feet come to rest, and a closing contact's time is its settle time: here the closing
    foot's comes before the last step's (the walker family's fast passes: t 14.30 / 14.15 s, FC
    13.55 / 13.65 s).  The steps follow the landings (FC): the last step is L / 2 long and the
    closing one 0, not -L / 2 and +L / 2 (t order)."""
    def contact(i: int, x: float, fc: float, fo: float, t: float) -> Contact:
        side = "left" if i % 2 == 0 else "right"
        return Contact(side, t, x, W / 2 if side == "left" else -W / 2, 0.05, fc_t=fc, fo_t=fo)
    walk = [contact(i, i * L, 1.0 + i * T, 1.0 + i * T + 0.7, 1.0 + i * T + 0.25) for i in range(6)]
    fc_last = 1.0 + 6 * T
    last = contact(6, 5.5 * L, fc_last, math.nan, fc_last + 0.9)
    closing = contact(7, 5.5 * L, fc_last + 0.45, math.nan, fc_last + 0.75)
    steps = {(s.side, s.t): s for s in step_parameters([*walk, last, closing])}
    got_last, got_closing = steps[(last.side, last.t)], steps[(closing.side, closing.t)]
    assert got_last.step_length == pytest.approx(L / 2, abs=1e-9), got_last
    assert got_closing.step_length == pytest.approx(0.0, abs=1e-9), got_closing
    assert got_closing.step_time == pytest.approx(0.45, abs=1e-9)
    assert got_last.bout == got_closing.bout == steps[(walk[-1].side, walk[-1].t)].bout


@pytest.mark.parametrize("t_order", ["right", "reversed"])
def test_closing_contacts_with_fcs_together_follow_their_swings(t_order):
    """The end of a walk where the closing contacts' FCs come 10 ms apart in the wrong order
    (each put at its swing's first deceleration before a slow creep to rest: the family's
    pivot_turn fast on the line, FC 30.56 / 30.55 s, and passes normal with one LiDAR, FC
    16.29 / 16.30 s, against true landings 0.45-0.54 s apart), and their settle times in
    either order: the landing swings' peaks order them (gait_parameters.LANDING_APART), so
    the last step is L / 2 long and the closing one 0."""
    def contact(i: int, x: float, fc: float, fo: float, t: float, peak: float) -> Contact:
        side = "left" if i % 2 == 0 else "right"
        return Contact(side, t, x, W / 2 if side == "left" else -W / 2, 0.05, fc_t=fc, fo_t=fo,
                       swing_peak_t=peak)
    walk = [contact(i, i * L, 1.0 + i * T, 1.0 + i * T + 0.7, 1.0 + i * T + 0.25, 1.0 + i * T - 0.15)
            for i in range(6)]
    land = 1.0 + 6 * T
    t_last, t_closing = (land + 0.3, land + 0.7) if t_order == "right" else (land + 0.7, land + 0.3)
    last = contact(6, 5.5 * L, land + 0.01, math.nan, t_last, land - 0.15)
    closing = contact(7, 5.5 * L, land, math.nan, t_closing, land + 0.3)
    steps = {(s.side, s.t): s for s in step_parameters([*walk, last, closing])}
    got_last, got_closing = steps[(last.side, last.t)], steps[(closing.side, closing.t)]
    assert got_last.step_length == pytest.approx(L / 2, abs=1e-9), got_last
    assert got_closing.step_length == pytest.approx(0.0, abs=1e-9), got_closing


def test_a_walk_ended_by_a_standing_stance_stays_ended_when_that_stance_is_forgotten():
    """A walk ends at a standing stance: that foot's next contact starts the next walk.  A live
    window keeps STEP_CONTEXT contacts before its first unreleased step, so a later call may begin
    after the standing stance, where the boundary cannot be read again: the first decision, kept
    once its step is released (BoutNumbers.settle), holds (the live core numbered shuffle slow on
    the line 0,0,0,1,1,2,2,3,...,3,0,0 where the batch has 0,...,0,1,...,1)."""
    from dataclasses import replace

    from gait_fusion.core.gait_parameters import BoutNumbers

    cs = [replace(c, fc_t=c.t - 0.1, fo_t=c.t + 0.5) for c in zigzag(10)]
    cs[3] = replace(cs[3], fo_t=math.nan)      # it stands (a closing contact); the other foot lands once more
    batch = [s.bout for s in step_parameters(cs)]
    assert batch == [0, 0, 0, 0, 0, 1, 1, 1, 1, 1]
    for keep in (True, False):
        numbers = BoutNumbers()
        first = step_parameters(cs[:8], numbers)
        numbers.settle(first[6].t)
        if not keep:
            numbers.decided = {}
        later = [s.bout for s in step_parameters(cs[4:], numbers)]    # the standing stance forgotten
        assert (later == batch[4:]) == keep, later
