"""The walker family against the gait it was commanded and the physics it models: walkway steps
heel to heel, cadence and stance share from the published relations, the foot/shank geometry at
heel strike (eq. 1), C1 shin motion, the stance shapes, turns, standing, labels and truth files."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from lidar_driver.sim.gait_family import (
    ANKLE_AHEAD,
    ANKLE_HEIGHT,
    MEMBERS,
    SHIN_HEIGHT,
    Angles,
    Choreographer,
    FamilySpec,
    FamilyWalker,
    Gait,
    Route,
    cadence_for_speed,
    family_walker,
    stance_fraction_for_speed,
    step_length_for_speed,
)
from lidar_driver.sim.record import main as sim_record
from lidar_driver.sim.scene import ROUTES, preset
from lidar_driver.sim.walker import SIDES

LINE = Route((0.0, 0.0), 0.0, 12.0)


def walker_of(gait: Gait, script, seed: int = 0) -> FamilyWalker:
    ch = Choreographer(LINE, gait, 100.0, seed)
    script(ch)
    return ch.build(FamilySpec("test", gait.speed, gait.step_length, gait.stance_left, gait.step_width, gait.shape,
                               gait.variability, seed))


def steady_falls(w: FamilyWalker) -> list:
    """Footfalls with FC and FO between the initiation (first two) and termination (last three)."""
    falls = [f for f in w.footfalls() if math.isfinite(f.fc_t)]
    return falls[2:-3]


@pytest.mark.parametrize("speed", [0.5, 1.2, 1.7])
def test_steady_gait_follows_the_commanded_relations(speed: float) -> None:
    gait = Gait.for_speed(speed, variability=0.0)
    w = walker_of(gait, lambda ch: ch.stand(1.0).walk(LINE.length).stand(1.0))
    steps = w.steps()[2:-3]
    assert len(steps) >= 6
    for s in steps:
        assert s.step_length == pytest.approx(step_length_for_speed(speed), abs=1e-9)
        assert s.step_time == pytest.approx(60.0 / cadence_for_speed(speed), abs=1e-9)
        assert s.step_width == pytest.approx(gait.step_width, abs=1e-9)
    for f in steady_falls(w):
        stride = 2 * 60.0 / cadence_for_speed(speed)
        assert (f.fo_t - f.fc_t) / stride == pytest.approx(stance_fraction_for_speed(speed), abs=1e-9)
    # walk ratio constant: step length / cadence
    assert step_length_for_speed(speed) / cadence_for_speed(speed) == pytest.approx(0.0060, rel=1e-12)


def test_shin_at_heel_strike_is_the_foot_and_shank_geometry() -> None:
    gait = Gait.for_speed(1.2, variability=0.0)
    w = walker_of(gait, lambda ch: ch.stand(1.0).walk(LINE.length).stand(1.0))
    ang = Angles.for_speed(1.2)
    b = ang.beta_hs
    ankle_u = ANKLE_AHEAD * math.cos(b) - ANKLE_HEIGHT * math.sin(b)
    ankle_z = ANKLE_AHEAD * math.sin(b) + ANKLE_HEIGHT * math.cos(b)
    expected = ankle_u + (SHIN_HEIGHT - ankle_z) * math.tan(ang.theta_hs)           # eq. (1), along x
    for f in steady_falls(w):
        # the grid spline reproduces the model at its knots up to its smoothing of the C1 joins
        # (acceleration steps of tens of m/s^2 over the 2 ms grid: ~ a dt^2 / 8 = tens of micrometres)
        assert f.shin_x - f.foot_x == pytest.approx(expected, abs=5e-5)
        sign = 1.0 if f.side == "left" else -1.0
        assert f.shin_y - f.foot_y == pytest.approx(0.0, abs=1e-6) and sign * f.foot_y > 0


def test_shin_motion_is_smooth_and_its_velocity_is_the_derivative() -> None:
    w = family_walker("passes", ROUTES["triangle"], "fast", seed=2, passes=2)
    t = np.arange(w.t0, w.t_end, 1e-3)
    pos, vel = w.positions(t), w.velocities(t)
    for side in SIDES:
        dv = np.abs(np.diff(vel[side], axis=0)).max()
        assert dv < 0.2           # 1 ms apart: C1 (a jump would be metres per second)
        mid = (pos[side][2:] - pos[side][:-2]) / 2e-3
        # central difference: exact up to h^2/6 v''' and, across a C1 join, h/4 of the acceleration step
        assert np.abs(mid - vel[side][1:-1]).max() < 1e-2
        assert np.linalg.norm(vel[side], axis=1).max() < 4.0 * w.spec.speed + 1.0


def _stance_speed(w: FamilyWalker, f) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(f.fc_t, f.fo_t, 400)
    return (t - f.fc_t) / (f.fo_t - f.fc_t), np.linalg.norm(w.velocities(t)[f.side], axis=1)


def test_the_three_stance_shapes() -> None:
    falls = {name: (w, steady_falls(w)) for name, w in
             ((n, family_walker(n, LINE, 1.2, seed=1)) for n in ("sharp", "plateau", "double"))}
    w, fs = falls["sharp"]
    for f in fs:
        tau, v = _stance_speed(w, f)
        assert 0.25 < tau[np.argmin(v)] < 0.42
        assert np.mean(v < 3 * v.min() + 0.02) < 0.2          # a narrow valley
    w, fs = falls["plateau"]
    for f in fs:
        tau, v = _stance_speed(w, f)
        assert np.mean(v < 1.5 * v.min()) > 0.3               # a flat stretch of a third of stance
    w, fs = falls["double"]
    for f in fs:
        tau, v = _stance_speed(w, f)
        inner = np.flatnonzero((v[1:-1] < v[:-2]) & (v[1:-1] < v[2:])) + 1
        inner = inner[tau[inner] < 0.9]            # a shallow dip of a few % at toe off is not a minimum of the shape
        assert len(inner) >= 2 and 0.1 < tau[inner[0]] < 0.3 and 0.4 < tau[inner[-1]] < 0.6


def test_pivot_turn_swaps_the_shins_without_contacts() -> None:
    w = family_walker("pivot_turn", ROUTES["triangle"], 1.2, seed=0)
    turn = next(s for s in w.spans() if s.label == "turn")
    left, right = w.positions(np.array([turn.t_begin, turn.t_end]))["left"], \
        w.positions(np.array([turn.t_begin, turn.t_end]))["right"]
    assert np.linalg.norm(left[1] - right[0]) < 1e-6 and np.linalg.norm(right[1] - left[0]) < 1e-6
    assert not [f for f in w.footfalls() if turn.t_begin <= f.fc_t <= turn.t_end]
    bouts = [s for s in w.spans() if s.label == "walk"]
    assert len(bouts) == 2 and w.distance() == pytest.approx(sum(w.bout_distances()))
    assert all(d == pytest.approx(ROUTES["triangle"].length, abs=0.35) for d in w.bout_distances())


def test_stepping_turn_steps_are_flagged_and_turn_the_walker_round() -> None:
    w = family_walker("stepping_turn", ROUTES["triangle"], 1.2, seed=0)
    turn = next(s for s in w.spans() if s.label == "turn")
    turning = [f for f in w.footfalls() if f.turn]
    assert len(turning) == 5 and all(turn.t_begin <= f.fc_t <= turn.t_end for f in turning)
    assert all(f.bout == -1 for f in turning)
    assert turning[-1].heading == pytest.approx(math.pi, abs=1e-9)
    last = [f for f in w.footfalls() if f.bout == 1]
    assert last and all(math.cos(f.heading) < -0.999 for f in last)        # walking back


def test_standing_sway_is_small_and_makes_no_contact() -> None:
    w = family_walker("standing", LINE, 1.2, seed=3, duration=20.0)
    assert not w.contacts() and not w.steps() and [s.label for s in w.spans()] == ["stand"]
    t = np.arange(w.t0, w.t_end, 0.01)
    for side in SIDES:
        p = w.positions(t)[side]
        rms = float(np.sqrt(np.mean(np.sum((p - p.mean(axis=0)) ** 2, axis=1))))
        # sway 0.4 deg AP, 0.25 deg ML RMS on a (0.3 - 0.08) m lever, windowed at the ends: 1-2 mm
        lever = SHIN_HEIGHT - ANKLE_HEIGHT
        assert 0.4 * lever * math.radians(0.47) < rms < 1.2 * lever * math.radians(0.47)


def test_asymmetric_and_variable_members() -> None:
    w = family_walker("asymmetric", LINE, 1.2, seed=0)
    share = {s: np.mean([(f.fo_t - f.fc_t) for f in steady_falls(w) if f.side == s]) for s in SIDES}
    length = {s: np.mean([st.step_length for st in w.steps()[2:-3] if st.side == s]) for s in SIDES}
    assert share["right"] < share["left"] - 0.03 and length["right"] < 0.9 * length["left"]
    w = family_walker("variable", Route((0.0, 0.0), 0.0, 60.0), 1.2, seed=5)
    lengths = np.array([s.step_length for s in w.steps()[2:-3]])
    cv = lengths.std(ddof=1) / lengths.mean()
    # 0.08 CV on each step; the sample CV of ~80 steps lies within +-35 % of it with high probability
    assert 0.05 < cv < 0.11


def test_stop_mid_pass_gives_two_bouts_and_no_contact_while_standing() -> None:
    w = family_walker("stop_mid", LINE, 1.2, seed=0, pause=2.5)
    labels = [s.label for s in w.spans()]
    assert labels == ["stand", "walk", "stand", "walk", "stand"]
    pause = w.spans()[2]
    assert pause.t_end - pause.t_begin == pytest.approx(2.5, abs=1e-9)
    assert not [f for f in w.footfalls() if pause.t_begin < f.fc_t < pause.t_end]
    assert {f.bout for f in w.footfalls() if math.isfinite(f.fc_t)} == {0, 1}


def test_spans_cover_the_recording_and_contacts_fall_in_bouts_or_turns() -> None:
    for name in MEMBERS:
        w = family_walker(name, ROUTES["triangle"], "normal", seed=4, passes=3)
        spans = w.spans()
        assert spans[0].t_begin == pytest.approx(w.t0) and spans[-1].t_end == pytest.approx(w.t_end)
        assert all(a.t_end == pytest.approx(b.t_begin) for a, b in zip(spans, spans[1:]))
        for f in w.footfalls():
            if not math.isfinite(f.fc_t):
                continue
            span = next(s for s in spans if s.t_begin - 1e-9 <= f.fc_t <= s.t_end + 1e-9)
            assert span.label == ("turn" if f.turn else "walk") and (f.turn or span.bout == f.bout)
            assert not math.isfinite(f.fo_t) or f.fo_t > f.fc_t


def test_passes_member_turns_between_passes() -> None:
    w = family_walker("passes", ROUTES["triangle"], "fast", seed=0)
    labels = [s.label for s in w.spans()]
    assert labels.count("walk") == 6 and labels.count("turn") == 5


def test_preset_and_sim_record_carry_the_family_truth(tmp_path) -> None:
    scen = preset("triangle", "walk", "slow", seed=1, walker="double")
    assert isinstance(scen.walker, FamilyWalker) and scen.duration == pytest.approx(scen.walker.duration)
    with pytest.raises(ValueError, match="classic walker only"):
        preset("triangle", "walk", walker="sharp", n_strides=3)
    out = tmp_path / "rec"
    assert sim_record(["--walker", "stop_mid", "--walker-seed", "2", "--duration", "4", "--no-plot",
                       "-o", str(out)]) == 0
    truth = json.loads((out / "truth.json").read_text())
    assert truth["walker"] == "stop_mid" and truth["footfalls"] and truth["spans"]
    keys = {"side", "fc_t", "fo_t", "foot_x", "foot_y", "shin_x", "shin_y", "bout", "turn", "min_speed_t"}
    assert keys <= set(truth["footfalls"][0])
    assert sim_record(["--walker", "passes", "--walker-option", "passes", "-o", str(tmp_path / "x")]) == 2
