"""Walking legs in the simulator (lidar_driver.sim.raycast, triangle and line
layouts, three speeds), each observation against the true shin centre at the
observation's own time (lidar_driver.sim.truth).  A few seconds of walk per
case; the longer table is in bench/bench_leg_detector.py."""
import numpy as np
import pytest

from leg_detector.detection.detector import DetectorConfig
from leg_detector.testing.sim_evaluation import evaluate
from lidar_driver.sim.raycast import simulate
from lidar_driver.sim.scene import preset
from lidar_driver.sim.truth import GroundTruth

SHORT = {"triangle": dict(n_strides=2, standing_before=0.5, standing_after=0.5),
         "line": dict(start=(7.0, 0.0), distance=6.0, standing_before=0.5, standing_after=0.5)}


@pytest.mark.parametrize("layout", ["triangle", "line"])
@pytest.mark.parametrize("speed", ["slow", "normal", "fast"])
def test_walking_legs_against_simulator_truth(layout: str, speed: str) -> None:
    scenario = preset(layout, "walk", speed, seed=1, **SHORT[layout])
    truth = GroundTruth.from_scenario(scenario)
    jitter = scenario.sensors[0].stamp_jitter_std
    # the simulated leg has exactly the configured radius: no radius error to model
    rows = evaluate(simulate(scenario), truth, DetectorConfig(radius_error_var=0.0))
    legs = [r for r in rows if r.true_side >= 0]
    assert len(legs) > 100
    # nothing but the legs is ever published: the pole and wall pieces get no side
    assert not [r for r in rows if r.true_side < 0 and r.guess is not None]
    # side correct for >= 99 % of the confident labels, and most legs labelled
    # while walking (occluded legs are missing, not mislabelled)
    labelled = [r for r in legs if r.side != "unknown"]
    correct = sum(r.side == ("left", "right")[r.true_side] for r in labelled)
    assert correct >= 0.99 * len(labelled), f"{len(labelled) - correct} of {len(labelled)} wrong"
    assert len(labelled) >= 0.5 * len(legs)
    # accuracy: the error's mean square against tr P plus the stamp jitter seen
    # through the leg's speed (|v| sigma_jit)^2.  Sample mean square of N
    # Gaussian errors has relative std <= sqrt(2/N) (~0.1 at N = 150); 3 sigma;
    # the shear of a leg moving during its ~1 ms sweep is not in P, measured
    # ratio RMSE / expected 0.9-1.1.
    e2 = np.array([r.error @ r.error for r in legs])
    expected = np.array([np.trace(r.covariance) + (r.speed * jitter) ** 2 for r in legs])
    ratio = np.sqrt(e2.mean() / expected.mean())
    tol = 3 * np.sqrt(2 / len(legs))
    assert abs(ratio - 1.0) < tol, f"RMSE / expected {ratio:.3f}, tolerance {tol:.3f}"
    # line-of-sight bias within 4 standard errors
    los = np.array([r.error @ r.line_of_sight for r in legs])
    assert abs(los.mean()) < 4 * los.std() / np.sqrt(len(los))


@pytest.mark.parametrize("layout", ["triangle", "line"])
def test_standing_start_backfilled_on_its_true_sides(layout: str) -> None:
    """The legs of a new track (standing, first swing) are held until the sides are
    known and then published as a backfill: each published one on its true side
    (simulator truth; line: lidar2 also releases two unsure legs of the walker leaving
    its view with no best guess, not published), none older than backfill_window at release, covering the standing
    legs before the first step, and a sensor's published stamps never go back
    by more than one scan (left and right of one scan)."""
    from leg_detector.detection.detector import LegDetector
    from leg_detector.testing.sim_evaluation import _row
    scenario = preset(layout, "walk", "normal", seed=1, **SHORT[layout])
    truth = GroundTruth.from_scenario(scenario)
    t_go = scenario.t0 + scenario.walker.spec.standing_before
    cfg = DetectorConfig(radius_error_var=0.0)
    detectors: dict[str, LegDetector] = {}
    backfilled, last = [], {}
    for scan in simulate(scenario):
        det = detectors.setdefault(scan.frame_id, LegDetector(cfg)).detect(scan)
        for o in det.backfill:
            assert scan.stamp - o.t <= cfg.sides.backfill_window + scan.scan_time
            if o.guess is not None:     # published (publications(): a leg without a best guess is not)
                backfilled.append(_row(o, truth))
        for _, o in det.publications():
            assert o.t > last.get(scan.frame_id, -np.inf) - scan.scan_time
            last[scan.frame_id] = max(o.t, last.get(scan.frame_id, -np.inf))
    # the gait check confirms a pair once its legs have passed each other (SideParams.gait_window), so
    # the backfill_window reaches back only into the last standing moments: measured 63 legs from
    # 0.47 s before the first step (triangle), 18 from 0.17 s before it (line)
    assert len(backfilled) >= 10
    assert any(r.t < t_go for r in backfilled)  # the standing legs before the first step
    assert all(r.true_side >= 0 and r.guess == ("left", "right")[r.true_side] for r in backfilled)
