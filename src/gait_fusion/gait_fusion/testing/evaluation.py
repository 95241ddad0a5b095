"""Scoring gait estimates against simulator truth (lidar_driver.sim.walker):
contact matching, step-parameter errors, trajectory RMSE.  Used by the tests
and the bench scripts; the truth is only read, never fed back."""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gait_fusion.core.gait_parameters import StepParameters, walking_distance
from gait_fusion.core.spline import SplineTrajectory
from gait_fusion.core.steps import Contact
from leg_detector.shared.frames import Pose2D


@dataclass(frozen=True)
class Score:
    """A fusion run scored against the truth: contacts found and false, contact time, step length and trajectory errors."""
    true_contacts: int
    detected: int
    false_steps: int
    contact_time_rmse: float
    contact_time_max: float
    step_length_rmse: dict[str, float]
    stride_length_rmse: dict[str, float]
    step_width_rmse: dict[str, float]
    step_time_rmse: float
    walking_distance_error: float
    trajectory_rmse: dict[str, float]

    @property
    def detection_rate(self) -> float:
        """Fraction of the true contacts detected (NaN without any)."""
        return self.detected / self.true_contacts if self.true_contacts else float("nan")


EVENT_TOLERANCE = 0.025
"""s: the gait-events issue's FC / FO RMSE target, used as the bound of EventScore.fc_within / fo_within"""


def _within(v: Sequence[float], bound: float = EVENT_TOLERANCE) -> float:
    return float(np.mean(np.abs(v) <= bound)) if len(v) else float("nan")


def _rmse(v: Sequence[float]) -> float:
    a = np.asarray([x for x in v if np.isfinite(x)], dtype=float)
    return float(np.sqrt(np.mean(a**2))) if len(a) else float("nan")


def match(found: Sequence[Contact | StepParameters], truth: Sequence, max_dt: float) -> dict[int, int]:
    """truth index -> found index: nearest found contact of the same side within max_dt (one-to-one)."""
    pairs = {}
    used: set[int] = set()
    for i, tc in enumerate(truth):
        cands = [(abs(f.t - tc.t), j) for j, f in enumerate(found) if f.side == tc.side and j not in used]
        if cands:
            dt, j = min(cands)
            if dt <= max_dt:
                pairs[i] = j
                used.add(j)
    return pairs


def score(steps: Sequence[StepParameters], trajectories: dict[str, SplineTrajectory], walker, world_to_ref: Pose2D,
          max_dt: float = 0.15) -> Score:
    """Compare with a sim_walker.Walker; truth is mapped into the reference frame."""
    truth = walker.steps()
    contacts = walker.contacts()
    pairs = match(steps, contacts, max_dt)
    dts = [steps[j].t - contacts[i].t for i, j in pairs.items()]
    by_t = {round(s.t, 9): s for s in truth}
    err: dict[str, dict[str, list[float]]] = {k: {"left": [], "right": []} for k in ("L", "S", "W")}
    step_time = []
    for i, j in pairs.items():
        t = by_t.get(round(contacts[i].t, 9))
        if t is None:
            continue
        s = steps[j]
        err["L"][s.side].append(s.step_length - t.step_length)
        err["S"][s.side].append(s.stride_length - t.stride_length)
        err["W"][s.side].append(s.step_width - t.step_width)
        step_time.append(s.step_time - t.step_time)
    # walking distance between the first and last detected contacts that match truth
    matched = sorted(pairs.items(), key=lambda p: contacts[p[0]].t)
    dist_err = float("nan")
    if len(matched) >= 2:
        est = walking_distance([steps[j] for _, j in matched])
        dist_err = est - walking_distance([contacts[i] for i, _ in matched])
    traj = {}
    for side, tr in trajectories.items():
        t = np.linspace(tr.t_start + 0.05, tr.t_end - 0.05, 2000)
        p_true = world_to_ref.apply(walker.positions(t)[side])
        traj[side] = float(np.sqrt(np.mean(np.sum((tr.position(t) - p_true) ** 2, axis=1))))
    return Score(len(contacts), len(pairs), len(steps) - len(pairs), _rmse(dts), float(np.max(np.abs(dts))) if dts else float("nan"),
                 {k: _rmse(v) for k, v in err["L"].items()}, {k: _rmse(v) for k, v in err["S"].items()},
                 {k: _rmse(v) for k, v in err["W"].items()}, _rmse(step_time), dist_err, traj)


def sim_setup(scenario, sensors: Sequence[str] | None = None):
    """(SharedConfig with exact extrinsics, world->reference pose) for a sim_scene.Scenario."""
    from leg_detector.shared.config import SharedConfig

    world = {s.name: Pose2D(s.x, s.y, s.yaw) for s in scenario.sensors}
    names = list(sensors) if sensors is not None else [s.name for s in scenario.sensors]
    ref = scenario.reference_sensor if scenario.reference_sensor in names else names[0]
    to_ref = world[ref].inverse()
    ext = {s: to_ref.compose(world[s]) for s in names}
    return SharedConfig(sensors=names, reference_sensor=ref, extrinsics=ext), to_ref


def shipped_config(path, sensors: Sequence[str], effects=None):
    """The SharedConfig of the layout file ``path`` (a shipped config/<layout>.yaml) restricted
    to ``sensors``, its reference lidar1; with ``effects`` (lidar_driver.sim.effects), the noise
    model their sensors were given (the user knows the sensor model)."""
    import dataclasses

    from leg_detector.shared.config import SharedConfig, load_yaml_params

    shared = SharedConfig.from_params(load_yaml_params([path], "gait_fusion"))
    noise = {} if effects is None else {k: v for k, v in (("range_noise_per_m", effects.range_noise_per_m),
                                                           ("angle_noise_deg", effects.angle_noise_deg)) if v is not None}
    return dataclasses.replace(shared, sensors=list(sensors), reference_sensor="lidar1",
                               extrinsics={s: p for s, p in shared.extrinsics.items() if s in sensors}, **noise)


def observable(contacts: Sequence, observations, walker, world_to_ref: Pose2D, radius: float = 0.05) -> list[bool]:
    """Per true contact: did any sensor see that leg before and after it?  An
    observation belongs to the true leg within ``radius`` of it (truth, not the
    estimator's labels).  A contact after a leg's last sighting (the far leg
    hidden behind the near one for the rest of the walk) cannot be measured."""
    t = observations.t
    ref_to_world = world_to_ref.inverse()
    centre = ref_to_world.apply(observations.centre)
    true = walker.positions(t)
    seen = {side: t[np.linalg.norm(centre - true[side], axis=1) < radius] for side in ("left", "right")}
    return [bool(np.any(seen[c.side] < c.t) and np.any(seen[c.side] > c.t)) for c in contacts]


# ------------------------------------------------- walkway events (issue 13)
STANCE_CAP = 1.0
"""A stance that ends in standing (no foot off in the recording) is matched up to this long after its FC (s)."""


@dataclass(frozen=True)
class TrueStance:
    """One true stance in the estimator's frame: FC and FO times, footprint (heel at FC), bout and turn,
    and its walkway step length (heel to heel, NaN for a bout's first contact or a turn step)."""

    side: str
    fc_t: float
    fo_t: float
    foot_x: float
    foot_y: float
    bout: int
    turn: int
    step_length: float = float("nan")
    start_t: float = float("nan")
    """stance start for matching when it differs from FC (the classic walker: its heel-strike knot)"""
    seen: bool = True
    """within reach of the sensors used (``within_reach``); a stance out of reach is not counted"""

    @property
    def walking(self) -> bool:
        """A stance of a walking bout within reach (counted as a true stance to find)."""
        return self.bout >= 0 and not self.turn and bool(np.isfinite(self.fc_t)) and self.seen

    @property
    def window_end(self) -> float:
        """Last time an estimated contact may carry to be this stance's."""
        start = self.start_t if np.isfinite(self.start_t) else self.fc_t
        if np.isfinite(self.fo_t):
            return min(self.fo_t, start + 2.0 * STANCE_CAP)
        return start + STANCE_CAP


@dataclass(frozen=True)
class EventScore:
    """Estimated contacts against true stances: found, false (inside walking bouts / outside), FC and
    FO time RMSE, step length RMSE against the footprints, walking distance error."""

    true_stances: int
    found: int
    false_in_bouts: int
    false_outside: int
    other: int
    """estimates matched to a stance that is not a walking one (turn step, closing step of standing)"""
    fc_rmse: float
    fo_rmse: float
    fo_count: int
    step_length_rmse: float
    step_count: int
    distance_error: float
    fc_within: float = float("nan")
    """share of the found stances whose FC lies within EVENT_TOLERANCE of the truth (robust to the outliers
    an RMSE squares)"""
    fo_within: float = float("nan")
    """the same for FO, over the stances with a true and an estimated FO"""

    @property
    def found_rate(self) -> float:
        """Share of the true walking stances found."""
        return self.found / self.true_stances if self.true_stances else float("nan")


@dataclass(frozen=True)
class _Point:
    t: float
    x: float
    y: float


def _field(item: object, name: str, default: float = float("nan")) -> float:
    value = item.get(name, default) if isinstance(item, dict) else getattr(item, name, default)
    return float("nan") if value is None else float(value)


def true_stances(footfalls: Sequence, world_to_frame: Pose2D, fc_field: str = "fc_t") -> list[TrueStance]:
    """TrueStance per footfall with an FC (gait_family.Footfall objects or truth.json dicts), footprints
    mapped into the estimator's frame, each walking stance's walkway step length from the previous
    opposite footprint of its bout (along the line of progression of the opposite foot, as
    walker.steps_from_contacts).  ``fc_field`` names the event time to score against (the classic
    walker: 'min_speed_t', its contact; the stance still starts at fc_t); a footfall without a
    footprint (the classic walker has no foot) stands on its shin position."""
    from lidar_driver.sim.walker import Contact as TrueContact
    from lidar_driver.sim.walker import steps_from_contacts

    rows = []
    for f in footfalls:
        start = _field(f, "fc_t")
        if not np.isfinite(start):
            continue
        side = f["side"] if isinstance(f, dict) else f.side
        foot = np.array([_field(f, "foot_x"), _field(f, "foot_y")])
        if not np.all(np.isfinite(foot)):
            foot = np.array([_field(f, "shin_x"), _field(f, "shin_y")])
        x, y = world_to_frame.apply(foot)
        rows.append(TrueStance(side, _field(f, fc_field), _field(f, "fo_t"), float(x), float(y),
                               int(_field(f, "bout", -1)), int(_field(f, "turn", 0)), start_t=start))
    rows.sort(key=lambda s: s.fc_t)
    lengths: dict[float, float] = {}
    for bout in sorted({s.bout for s in rows if s.walking}):
        prints = [TrueContact(s.side, s.fc_t, s.foot_x, s.foot_y) for s in rows if s.walking and s.bout == bout]
        if all(np.isfinite([p.x for p in prints])):
            lengths.update({st.t: st.step_length for st in steps_from_contacts(prints)})
    return [TrueStance(**{**s.__dict__, "step_length": lengths.get(s.fc_t, float("nan"))}) for s in rows]


def within_reach(stances: Sequence[TrueStance], sensors_xy: np.ndarray, reach: float) -> list[TrueStance]:
    """The stances with ``seen`` set: footprint within ``reach`` of a sensor at ``sensors_xy`` (k, 2),
    the same frame (a single LiDAR of the line layout covers only its stretch of the walk)."""
    xy = np.asarray(sensors_xy, dtype=float).reshape(-1, 2)
    out = []
    for s in stances:
        d = np.min(np.hypot(xy[:, 0] - s.foot_x, xy[:, 1] - s.foot_y)) if len(xy) else np.inf
        out.append(TrueStance(**{**s.__dict__, "seen": bool(d <= reach)}))
    return out


def event_time(estimate: object) -> float:
    """The estimate's FC time: ``foot_contact_t`` where the estimator reports it, else its contact time ``t``."""
    fc = _field(estimate, "foot_contact_t")
    return fc if np.isfinite(fc) else _field(estimate, "t")


def match_stances(estimates: Sequence, stances: Sequence[TrueStance], slack: float = 0.1) -> dict[int, int]:
    """estimate index -> stance index: each estimate goes to a stance of its side whose window
    [start - slack, window_end + slack] holds its contact time ``t`` or its FC time (``event_time``),
    the stance with the nearest FC first; one estimate per stance (later ones are duplicates, i.e. false)."""
    taken: set[int] = set()
    out: dict[int, int] = {}
    order = sorted(range(len(estimates)), key=lambda i: event_time(estimates[i]))
    for i in order:
        est = estimates[i]
        te, tc = event_time(est), _field(est, "t")
        side = est["side"] if isinstance(est, dict) else est.side
        cands = []
        for j, s in enumerate(stances):
            if s.side != side or j in taken:
                continue
            lo = min(s.fc_t, s.start_t if np.isfinite(s.start_t) else s.fc_t) - slack
            hi = s.window_end + slack
            if lo <= te <= hi or lo <= tc <= hi:
                cands.append((abs(te - s.fc_t), j))
        if cands:
            j = min(cands)[1]
            out[i] = j
            taken.add(j)
    return out


def in_spans(t: float, spans: Sequence, label: str = "walk") -> bool:
    """Whether time ``t`` lies in a span (dicts or gait_family.Span) of ``label``."""
    for s in spans:
        lab = s["label"] if isinstance(s, dict) else s.label
        if lab == label and _field(s, "t_begin") <= t <= _field(s, "t_end"):
            return True
    return False


def contact_view(estimates: Sequence) -> list[dict]:
    """The estimates as the contact-only estimator reported them: side, t, x, y, step_length (no FC/FO
    events, no footprint): scoring this view gives the former figures beside the events'."""
    return [{"side": e["side"] if isinstance(e, dict) else e.side, "t": _field(e, "t"), "x": _field(e, "x"),
             "y": _field(e, "y"), "step_length": _field(e, "step_length")} for e in estimates]


def score_events(estimates: Sequence, stances: Sequence[TrueStance], spans: Sequence,
                 slack: float = 0.1) -> EventScore:
    """EventScore of estimated steps/contacts (anything with side, t and optionally foot_contact_t,
    foot_off_t, step_length, foot_x, foot_y, x, y; in the stances' frame) against ``stances``."""
    pairs = match_stances(estimates, stances, slack)
    walking = [j for j, s in enumerate(stances) if s.walking]
    found = {i: j for i, j in pairs.items() if stances[j].walking}
    unmatched = [i for i in range(len(estimates)) if i not in pairs]
    false_in = sum(in_spans(event_time(estimates[i]), spans) for i in unmatched)
    fc_err = [event_time(estimates[i]) - stances[j].fc_t for i, j in found.items()]
    fo_err = [_field(estimates[i], "foot_off_t") - stances[j].fo_t for i, j in found.items()]
    fo_err = [e for e in fo_err if np.isfinite(e)]
    step_err = [_field(estimates[i], "step_length") - stances[j].step_length for i, j in found.items()]
    step_err = [e for e in step_err if np.isfinite(e)]
    dist_err = 0.0
    bouts = sorted({stances[j].bout for j in found.values()})
    counted = False
    for b in bouts:
        mine = sorted(((stances[j].fc_t, i, j) for i, j in found.items() if stances[j].bout == b))
        if len(mine) < 2:
            continue
        est_xy = []
        for _, i, _ in mine:
            fx, fy = _field(estimates[i], "foot_x"), _field(estimates[i], "foot_y")
            est_xy.append((fx, fy) if np.isfinite(fx) and np.isfinite(fy) else
                          (_field(estimates[i], "x"), _field(estimates[i], "y")))
        est = walking_distance([_Point(t, x, y) for (t, _, _), (x, y) in zip(mine, est_xy)])
        true = walking_distance([_Point(stances[j].fc_t, stances[j].foot_x, stances[j].foot_y) for _, _, j in mine])
        if np.isfinite(est) and np.isfinite(true):
            dist_err += est - true
            counted = True
    return EventScore(len(walking), len(found), int(false_in), len(unmatched) - int(false_in),
                      len(pairs) - len(found), _rmse(fc_err), _rmse(fo_err), len(fo_err), _rmse(step_err),
                      len(step_err), dist_err if counted else float("nan"), _within(fc_err), _within(fo_err))


@dataclass(frozen=True)
class EventAgreement:
    """Two runs' contacts paired by side within ``max_dt``: how many pair, how many are only in either,
    and the largest differences of FC time (s), position and step length (m) over the pairs; FO and
    the walk labels (bout, turn) beside them."""

    paired: int
    only_first: int
    only_second: int
    max_dt: float
    max_position: float
    max_step_length: float
    max_unseen_time: float = float("nan")
    """largest difference of ``unseen_time`` (s) over the pairs where both have it"""
    max_fo_dt: float = float("nan")
    """largest difference of ``foot_off_t`` (s) over the pairs where both have it; inf where only one has it"""
    labels_differ: int = 0
    """pairs whose ``bout`` or ``turn`` differ"""


def compare_events(first: Sequence, second: Sequence, max_dt: float = 0.2) -> EventAgreement:
    """Pair ``first`` and ``second`` (e.g. live and batch steps) one to one by side and nearest
    ``event_time`` within ``max_dt``."""
    used: set[int] = set()
    dts, dps, dls, dus, dfo = [], [], [], [], []
    labels = 0
    for a in sorted(first, key=event_time):
        side_a = a["side"] if isinstance(a, dict) else a.side
        cands = [(abs(event_time(b) - event_time(a)), j) for j, b in enumerate(second)
                 if j not in used and (b["side"] if isinstance(b, dict) else b.side) == side_a]
        if not cands or min(cands)[0] > max_dt:
            continue
        dt, j = min(cands)
        used.add(j)
        b = second[j]
        dts.append(dt)
        dps.append(float(np.hypot(_field(a, "x") - _field(b, "x"), _field(a, "y") - _field(b, "y"))))
        dl = abs(_field(a, "step_length") - _field(b, "step_length"))
        if np.isfinite(dl):
            dls.append(dl)
        du = abs(_field(a, "unseen_time") - _field(b, "unseen_time"))
        if np.isfinite(du):
            dus.append(du)
        fo_a, fo_b = _field(a, "foot_off_t"), _field(b, "foot_off_t")
        if np.isfinite(fo_a) or np.isfinite(fo_b):
            dfo.append(abs(fo_a - fo_b) if np.isfinite(fo_a) and np.isfinite(fo_b) else float("inf"))
        labels += any(_field(a, k, -2) != _field(b, k, -2) for k in ("bout", "turn"))
    n = len(dts)
    return EventAgreement(n, len(first) - n, len(second) - n, max(dts, default=float("nan")),
                          max(dps, default=float("nan")), max(dls, default=float("nan")),
                          max(dus, default=float("nan")), max(dfo, default=float("nan")), labels)
