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
