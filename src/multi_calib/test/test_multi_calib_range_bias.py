"""Per-sensor range bias estimated jointly with the poses, against the simulator's truth.

Each sensor's ranges read b_s too long (|b_s| <= 10 mm, as units of one model
differ); the pose-only GLS then errs by several mm, the range model recovers
the poses and the biases within the reported covariance (4.5 sigma per
component: false-alarm rate < 1e-4 for each checked quantity)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from multi_calib.calibration import SolveSettings, calibrate
from multi_calib.joint_gls import NO_RANGE_MODEL, RangeModel
from multi_calib.position_capture import CapturedPosition
from multi_calib.testing.accuracy import pose_errors
from multi_calib.testing.sim_capture import PAPER_NOISE, SimCapture, capture_preset

BIAS_MODEL = SolveSettings(range_model=RangeModel(bias_sigma=0.02))


def with_range_bias(cap: SimCapture, biases: dict[str, float]) -> list[CapturedPosition]:
    """The capture as sensors with a range bias would have seen it (every range + b_s)."""
    out = []
    for pos in cap.positions:
        obs = []
        for o in pos.observations:
            r = np.hypot(o.points[:, 0], o.points[:, 1])
            obs.append(dataclasses.replace(o, points=o.points * ((r + biases[o.sensor]) / r)[:, None]))
        out.append(dataclasses.replace(pos, observations=obs))
    return out


@pytest.mark.parametrize("layout,seed", [("triangle", 1), ("line", 2)])
def test_range_bias_is_estimated_with_the_poses(layout: str, seed: int) -> None:
    cap = capture_preset(layout, PAPER_NOISE, seed=seed)
    rng = np.random.default_rng(seed)
    biases = {s: float(rng.choice([-1, 1]) * rng.uniform(0.005, 0.01)) for s in cap.sensors}
    positions = with_range_bias(cap, biases)
    _, plain = calibrate(positions, cap.sensors, "lidar1", cap.radius, SolveSettings(range_model=NO_RANGE_MODEL))
    _, res = calibrate(positions, cap.sensors, "lidar1", cap.radius, BIAS_MODEL)
    plain_err = pose_errors(plain.poses, cap.truth)
    err = pose_errors(res.poses, cap.truth)
    # the bias matters: the pose-only model errs by more than 2 mm on some sensor
    assert max(np.hypot(*plain_err[s][:2]) for s in plain.solved_sensors) > 0.002
    for s in res.solved_sensors:
        sd = np.sqrt(np.diag(res.pose_covariance(s)))
        assert np.all(np.abs(err[s]) < 4.5 * sd), (s, err[s], sd)
        assert np.hypot(*err[s][:2]) < 0.002 and abs(np.degrees(err[s][2])) < 0.05
    for s in cap.sensors:
        assert abs(res.range_bias[s] - biases[s]) < 4.5 * res.range_bias_sd[s], (s, res.range_bias[s], biases[s])


def test_unbiased_sensors_give_zero_bias_within_its_sigma() -> None:
    cap = capture_preset("triangle", PAPER_NOISE, seed=4)
    _, res = calibrate(cap.positions, cap.sensors, "lidar1", cap.radius, BIAS_MODEL)
    for s in cap.sensors:
        assert abs(res.range_bias[s]) < 4.5 * res.range_bias_sd[s]
    assert all(0 < res.range_bias_sd[s] < 0.005 for s in cap.sensors)


def test_pose_only_model_reports_no_bias() -> None:
    cap = capture_preset("triangle", PAPER_NOISE, seed=4)
    _, res = calibrate(cap.positions, cap.sensors, "lidar1", cap.radius, SolveSettings(range_model=NO_RANGE_MODEL))
    assert res.range_bias == {} and res.range_scale == {}


def test_a_bias_the_positions_do_not_determine_is_held_by_its_prior() -> None:
    """A prior far tighter than the data can resolve leaves the posterior at the prior: the
    solve says so, the biases stay within 4.5 prior sigmas of 0 and the poses agree with the
    pose-only solve within 4.5 sigma of the pose-only covariance."""
    cap = capture_preset("triangle", PAPER_NOISE, seed=4)
    tight = SolveSettings(range_model=RangeModel(bias_sigma=1e-5))
    _, res = calibrate(cap.positions, cap.sensors, "lidar1", cap.radius, tight)
    _, plain = calibrate(cap.positions, cap.sensors, "lidar1", cap.radius, SolveSettings(range_model=NO_RANGE_MODEL))
    assert any("not determined by these positions" in w for w in res.warnings)
    assert all(abs(b) < 4.5e-5 for b in res.range_bias.values())
    for s in res.solved_sensors:
        sd = np.sqrt(np.diag(plain.pose_covariance(s)))
        diff = np.array(res.poses[s].as_list()) - np.array(plain.poses[s].as_list())
        assert np.all(np.abs(diff) < 4.5 * sd), (s, diff, sd)
