"""Left/right against analytic walking truth (exact ray/circle scans with
occlusion): straight walks across, towards, away, diagonal, three speeds, with
a chair and a second person as clutter."""
import numpy as np
import pytest

from leg_detector.detection.detector import DetectorConfig, LegDetector
from leg_detector.shared.noise_model import NoiseModel
from leg_detector.sides.classifier import SideParams
from leg_detector.testing.synthetic import gait_legs, legs_scan

CLUTTER = {"none": np.zeros((0, 2)), "chair": np.array([[0.5, 2.6], [0.9, 2.6]]),
           "person2": np.array([[3.0, -2.0], [3.2, -2.05]])}
WALKS = {  # start, heading, speed, duration, clutter
    "across_slow": ((-3.0, 1.5), 0.0, 0.6, 9.0, "none"),
    "across_normal": ((-3.0, 1.5), 0.0, 1.2, 5.0, "chair"),
    "across_fast": ((-3.0, 1.5), 0.0, 1.8, 3.5, "person2"),
    "towards": ((5.0, 0.3), np.pi, 1.2, 4.0, "none"),
    "away": ((0.8, -0.3), 0.0, 1.2, 4.0, "none"),
    "diagonal": ((-2.0, -2.0), 0.8, 1.2, 4.0, "none"),
}


def _run(start, heading, speed, duration, clutter, seed=0):
    rng = np.random.default_rng(seed)
    det = LegDetector(DetectorConfig())
    extra = CLUTTER[clutter]

    def circles(t):
        legs = gait_legs(t, np.array(start), heading, speed)
        return np.concatenate([legs, np.broadcast_to(extra, (len(t),) + extra.shape)], axis=1)

    correct = wrong = unknown = 0
    for k in range(int(duration / 0.1)):
        for o in det.process(legs_scan(circles, 0.055, NoiseModel(), rng, stamp=k * 0.1)):
            truth = gait_legs(np.array([o.t]), np.array(start), heading, speed)[0]
            d = np.hypot(*(truth - o.centre).T)
            i = int(np.argmin(d))
            if o.side == "unknown":
                unknown += int(d[i] < 0.05)  # clutter left unknown is right
            elif d[i] < 0.05 and o.side == ("left", "right")[i]:
                correct += 1
            else:
                wrong += 1  # wrong side, or a labelled clutter/mixed cluster
    return correct, wrong, unknown


@pytest.mark.parametrize("name", WALKS)
def test_sides_while_walking(name: str) -> None:
    correct, wrong, unknown = _run(*WALKS[name])
    labelled = correct + wrong
    assert correct >= 0.99 * labelled, (name, correct, wrong, unknown)
    assert labelled >= 0.5 * (labelled + unknown), (name, correct, wrong, unknown)


def _observe(circles, truth_at, duration: float, seed: int = 0):
    """Per observation: (t, side, guess, confidence, index of the true leg or -1 for clutter)."""
    rng = np.random.default_rng(seed)
    det = LegDetector(DetectorConfig())
    rows = []
    for k in range(int(duration / 0.1)):
        for o in det.process(legs_scan(circles, 0.055, NoiseModel(), rng, stamp=k * 0.1)):
            d = np.hypot(*(truth_at(o.t) - o.centre).T)
            i = int(np.argmin(d))
            rows.append((o.t, o.side, o.guess, o.side_confidence, i if d[i] < 0.05 else -1))
    return rows


def test_turn_in_place_keeps_identities() -> None:
    """Walk 3 s towards +x, turn 180 deg in place over 1 s, walk back 3 s: the
    person-relative side must stay right through the turn.  The walking direction
    is stale while the person turns, and the legs' midpoint still drifts (0.14 m
    over the turn: the body turns about its centre mid-stride), so only the legs'
    own motion, across or back along the line, tells that the turn adds no
    geometric evidence; the gait check judges each scan in its own direction."""
    start, turn_at = np.array([-2.0, 1.5]), 3.0

    def truth(t):
        return gait_legs(np.atleast_1d(t), start, 0.0, 1.2, turn_at=turn_at)[0]

    rows = _observe(lambda t: gait_legs(t, start, 0.0, 1.2, turn_at=turn_at), truth, 7.0)
    legs = [r for r in rows if r[4] >= 0]
    labelled = [r for r in legs if r[1] != "unknown"]
    wrong = [r for r in labelled if r[1] != ("left", "right")[r[4]]]
    after = [r for r in labelled if r[0] > turn_at + 1.0]
    assert not wrong, f"{len(wrong)} of {len(labelled)} labels wrong, at t = {[round(r[0], 2) for r in wrong]}"
    observed = [r for r in legs if r[0] > turn_at + 1.0]
    assert len(after) >= 0.8 * len(observed), f"legs not labelled after the turn: {len(after)} of {len(observed)}"
    # from the first published leg on, every leg published (guess set), low-confidence guesses
    # included, but where one leg seen alone passing the other leaves the identities a guess
    # (below publish_confidence: measured 5 of 126, in the 0.3 s after the turn)
    first = next(r[0] for r in legs if r[2] is not None)
    since = [r for r in legs if r[0] >= first]
    unpublished = [round(r[0], 2) for r in since if r[2] not in ("left", "right")]
    assert len(unpublished) <= 0.05 * len(since), f"{len(unpublished)} of {len(since)} legs unpublished: {unpublished}"


def test_chair_in_view_at_start_up_yields_at_once() -> None:
    """A chair's two legs in view from the first scan, a person walking past:
    the tracker may start on the chair but hands over to the moving pair within
    ``static_time`` plus the scans the direction needs, never labels the chair."""
    start, chair = np.array([-2.5, 1.5]), CLUTTER["chair"]

    def circles(t):
        legs = gait_legs(t, start, 0.0, 1.2)
        return np.concatenate([legs, np.broadcast_to(chair, (len(t),) + chair.shape)], axis=1)

    rows = _observe(circles, lambda t: gait_legs(np.atleast_1d(t), start, 0.0, 1.2)[0], 3.0)
    assert not [r for r in rows if r[4] < 0 and r[1] != "unknown"], "the chair was labelled"
    first = min(r[0] for r in rows if r[4] >= 0 and r[1] != "unknown")
    sp = SideParams()
    static_time = sp.static_time
    # hand-over after static_time; then the line of progression is the midpoints'
    # least-squares velocity over progression_window, which must first forget the
    # chair's midpoint: static_time + progression_window
    assert first <= static_time + sp.progression_window, f"first confident label at {first:.2f} s"
    # the hand-over needs both of the person's legs off the background: a leg in
    # stance is still, so up to one stance phase (0.6 / 0.9 Hz = 0.67 s) more
    stance = 0.6 / 0.9
    chair_published_late = [r for r in rows if r[4] < 0 and r[2] is not None and r[0] > static_time + stance]
    assert not chair_published_late, "the chair still tracked as the person after the hand-over"


@pytest.mark.parametrize("speed", [0.5, 1.0])
def test_a_gap_in_the_scans_keeps_the_person_and_the_sides(speed: float) -> None:
    """A sensor that stalls or reconnects (no scans for 1.5 s, longer than track_timeout)
    while a person walks on: the classifier keeps the person (same generation, still
    confirmed) and labels the legs on their true sides from the second scan after the
    gap (the first, its identities a guess after 1.5 s unseen, may have none), where
    the gait check would otherwise hold them back until the legs pass each other
    again.  The same 1.5 s of scans that do not see the legs (the person out of
    view) still loses the person: only time without scans is forgiven."""
    from leg_detector.sides import SideClassifier
    from leg_detector.testing.synthetic import gait_legs
    rng = np.random.default_rng(1)
    for occluded in (False, True):
        sc = SideClassifier()
        t_all = np.arange(0.0, 8.0, 0.1)
        legs = gait_legs(t_all, np.array([-2.0, 1.0]), 0.0, speed)
        generation, after = None, []
        for t, pair in zip(t_all, legs):
            if 3.0 <= t < 4.5:
                if generation is None:
                    generation = sc.generation
                    assert sc.confirmed
                if occluded:
                    sc.classify(np.zeros((0, 2)), float(t))
                continue
            labels = sc.classify(pair + rng.normal(0.0, 0.003, (2, 2)), float(t))
            if 4.6 <= t < 5.0:
                after.append([lab[2] for lab in labels])
        if occluded:
            assert sc.generation > generation   # lost: a new person
        else:
            assert sc.generation == generation and sc.confirmed
            assert after and all(a == ["left", "right"] for a in after), after


def _post_after_a_walker(post_from: float) -> None:
    """A post 0.2 m from the sensor (1 cm scatter) in every scan from ``post_from`` on, a person
    walking towards the sensor for 5.6 s who then leaves the view 0.8-0.9 m from the post, seeds
    0-2: the post is never published, and the walk's legs are (once the gait check has passed:
    two steps, ~1.5 s)."""
    from leg_detector.sides import SideClassifier
    from leg_detector.testing.synthetic import gait_legs
    post, start, gone = np.array([-0.17, -0.09]), np.array([6.2, 0.3]), 5.6
    for seed in range(3):
        rng = np.random.default_rng(seed)
        sc = SideClassifier()
        post_published, walker_published, walker_seen = 0, 0, 0
        for t in np.arange(0.0, 8.0, 0.1):
            seen_post = t >= post_from
            centres = [post + rng.normal(0.0, 0.01, 2)] if seen_post else []
            if t < gone:
                legs = gait_legs(np.array([t]), start, np.pi, 1.0)[0] + rng.normal(0.0, 0.003, (2, 2))
                centres += list(legs)
            labels = sc.classify(np.array(centres).reshape(-1, 2), float(t))
            if seen_post:
                post_published += labels[0][2] is not None
            walker_seen += len(labels) - seen_post
            walker_published += sum(lab[2] is not None for lab in labels[int(seen_post):])
        assert post_published == 0, (seed, post_published)
        assert walker_published >= 0.75 * walker_seen, (seed, walker_published, walker_seen)


def test_a_lost_walker_does_not_hand_its_track_to_a_fixture() -> None:
    """The post in every scan (a robot's own mount): the lone leg track (reach: a leg separation,
    0.9 m) would take the post as the person's leg and publish it until the post's own track
    timed out; the post has been a fixture since 5 s, so it is never published, and the walk's
    legs are published as before (measured: the post published in 24 of the 24 scans after the
    walker left with ``fixture_time`` 0, 94 of the walker's 112 legs published either way)."""
    _post_after_a_walker(0.0)


def test_a_walker_standing_longer_than_fixture_time_keeps_the_sides() -> None:
    """A person walks 3 s and stands 11 s, one leg hidden 0.5 s after 6 s of standing: the
    standing legs become fixtures, their tracks (within FIXTURE_JUMP) keep them, and every
    standing leg after the first 0.5 s is published on its true side (measured 203 of 203;
    with a FIXTURE_JUMP of 0 the person is lost and 86 are)."""
    from leg_detector.sides import SideClassifier
    from leg_detector.testing.synthetic import gait_legs
    rng = np.random.default_rng(0)
    sc, stop = SideClassifier(), 3.0
    standing = on_side = 0
    for t in np.arange(0.0, 14.0, 0.1):
        legs = gait_legs(np.array([min(t, stop)]), np.array([-2.0, 1.0]), 0.0, 1.0)[0] + rng.normal(0.0, 0.003, (2, 2))
        if 9.0 <= t < 9.5:
            legs = legs[:1]                   # the right leg hidden
        labels = sc.classify(legs, float(t))
        if t > stop + 0.5:
            standing += len(legs)
            on_side += sum(lab[2] == ("left", "right")[i] for i, lab in enumerate(labels))
    assert sc.generation == 0 and on_side == standing, (sc.generation, on_side, standing)


def test_a_still_pair_picked_before_the_walker_came_yields_to_the_walker() -> None:
    """A pair of objects 4.5 m away picked at the first scan (no history tells it from a person
    yet), each seen in 70 % of the scans and scattered 2 cm (so never static clutter as a pair in
    one scan); a person walks into view at 1.5 s.  The pair has never walked and stands still
    for a progression window: it yields to the moving pair.  Seeds 0-19: the walker's first leg
    published on its true side 0.9 s after entering (the gait check's two steps) in 17, 2.0 / 2.6
    / 3.7 s in the others; without the rule the objects keep the tracks and the walker is
    published in 9 of 20 only, 0.9-5.4 s after entering.  The objects are never published."""
    from leg_detector.sides import SideClassifier
    from leg_detector.testing.synthetic import gait_legs
    objects, start, enter = np.array([[3.0, -2.0], [3.2, -2.05]]), np.array([-2.5, 1.0]), 1.5
    delays = []
    for seed in range(20):
        rng = np.random.default_rng(seed)
        sc = SideClassifier()
        first, objects_published = None, 0
        for t in np.arange(0.0, 7.0, 0.1):
            seen = list((objects + rng.normal(0.0, 0.02, (2, 2)))[rng.random(2) < 0.7])
            n_objects = len(seen)
            if t >= enter:
                seen += list(gait_legs(np.array([t - enter]), start, 0.0, 1.0)[0] + rng.normal(0.0, 0.003, (2, 2)))
            labels = sc.classify(np.array(seen).reshape(-1, 2), float(t))
            objects_published += sum(lab[2] is not None for lab in labels[:n_objects])
            if first is None and any(lab[2] == side for lab, side in zip(labels[n_objects:], ("left", "right"))):
                first = float(t) - enter
        assert objects_published == 0, (seed, objects_published)
        delays.append(np.inf if first is None else first)
    assert max(delays) <= 4.0 and sum(d <= 1.0 for d in delays) >= 15, delays


def test_a_lost_walker_does_not_hand_its_track_to_a_still_object() -> None:
    """The post of the test above seen only from 1 s before the walker leaves (uncovered as the
    walker comes near: never a fixture): it has stood still for ``static_time`` when the lone
    leg track (reach 0.9 m) looks for the lost leg, 0.6-0.9 m away, and a track takes a still
    candidate only within ``gate`` of its last place, so the post is never published
    (measured, seeds 0-2: 0 scans; without the rule 24 of the 24 after the walker left; 94 of
    the walker's 112 legs published either way)."""
    _post_after_a_walker(5.6 - 1.0)
