"""The physics of a clock offset (bench/bench_clock_offset.py injects it): a sensor
whose stamps are late by delta places each leg where it was delta earlier, so its
observations' error against the simulator truth at their stamps is -v * delta
(v the true leg velocity).  Estimated by least squares over every observation of
the swing-speed legs; the noise bound follows from the detector's ~2 mm error."""

import numpy as np
import pytest
from bench_clock_offset import shift_sensor  # noqa: E402

from gait_fusion.offline.pipeline import detect_all, detectors_for, run
from gait_fusion.testing.evaluation import score, sim_setup
from leg_detector.shared.frames import Pose2D
from lidar_driver.sim.raycast import simulate
from lidar_driver.sim.scene import preset

SENSOR = "lidar2"


@pytest.fixture(scope="module")
def walk():
    sc = preset("triangle", "walk", "normal", seed=0)
    return sc, list(simulate(sc))


def offset_estimate(sc, scans, delta: float) -> tuple[float, float, int]:
    """(estimated delta, its standard error, observations used) from SENSOR's observations."""
    shared, _ = sim_setup(sc)
    obs, _, _ = detect_all(shift_sensor(scans, SENSOR, delta), detectors_for(shared, [SENSOR]))
    pose = next(Pose2D(s.x, s.y, s.yaw) for s in sc.sensors if s.name == SENSOR)
    t = np.array([o.t for o in obs])
    world = pose.apply(np.array([o.centre for o in obs]))
    true_p, true_v = sc.walker.positions(t), sc.walker.velocities(t)
    side = np.linalg.norm(world - true_p["left"], axis=1) < np.linalg.norm(world - true_p["right"], axis=1)
    p = np.where(side[:, None], true_p["left"], true_p["right"])
    v = np.where(side[:, None], true_v["left"], true_v["right"])
    err = world - p
    ok = np.linalg.norm(err, axis=1) < 0.05 + np.linalg.norm(v, axis=1) * abs(delta)   # the person's legs only
    err, v = err[ok], v[ok]
    vv = float(np.sum(v * v))
    est = -float(np.sum(err * v)) / vv
    resid = err + est * v
    se = float(np.sqrt(np.sum(resid**2) / max(2 * len(err) - 1, 1) / vv))
    return est, se, int(ok.sum())


@pytest.mark.parametrize("delta", [0.0, 0.02])
def test_late_stamps_place_the_legs_velocity_times_offset_back(walk, delta: float) -> None:
    sc, scans = walk
    est, se, n = offset_estimate(sc, scans, delta)
    assert n > 50
    # bias of the zero-offset detector (the beam sweep time within a turn) is part of the
    # estimate: it must be below a millisecond; the offset adds on top of it
    assert abs(est - delta) <= max(4 * se, 0.001), (est, se, n)


def test_zero_offset_is_the_baseline(walk) -> None:
    sc, scans = walk
    shared, to_ref = sim_setup(sc)
    assert shift_sensor(scans, SENSOR, 0.0) == scans
    s = score(run(scans, shared).steps, {}, sc.walker, to_ref)
    assert s.detected >= s.true_contacts - 1
    assert all(v <= 0.010 for v in s.step_length_rmse.values() if np.isfinite(v))
