"""Calibrate in one command, then measure with the result: a simulated triangle
calibration session (sim_record --kind calib) -> calibrate_bag -> extrinsics.yaml
-> gait_offline --params <config> --params extrinsics.yaml on the shipped
triangle walk (same sensor poses, the preset's), and the live graph
(gait_graph <config> --params extrinsics.yaml --source replay:<walk>).  The config the user starts
from has wrong extrinsics (a rough tape measure: 0.2-0.3 m, 0.2-0.3 rad off);
the calibration must replace them.

Tolerances.
* Extrinsics vs the simulator's sensor poses: calibrate_bag's joint GLS reports
  1-sigma <= 0.4 mm (x, y) and <= 0.008 deg (yaw) for this recording (~1400
  cylinder points at range noise 1 mm/m, bearing noise 0.001 deg; the
  multi_calib NEES tests check those sigmas are honest), so 2 mm and 0.04 deg
  are 5 sigma.
* Steps vs truth: the fusion issue's goals as in test_e2e_replay (every true
  contact found, no false step, step-length RMSE <= 10 mm, derived in
  test_gait_fusion_sim from ~6 mm contact error); a 5-sigma extrinsic error
  moves a contact by <= 2 mm + 4 m * 0.04 deg = 4.8 mm at the farthest range,
  inside that budget.
* The control: with the rough extrinsics alone gait_offline must fail the same
  truth check (so the check can fail and the calibration is what fixes it).
"""
from __future__ import annotations

import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml
from e2e_support import SHIPPED, TRIANGLE, finite, fresh_domain, pair_steps, run_live  # noqa: E402
from live_graph import lib_exe  # noqa: E402

from gait_fusion.report.tables import step_records  # noqa: E402
from lidar_driver.sim.truth import GroundTruth, relative_pose  # noqa: E402
from multi_calib.calib_io import read_extrinsics_yaml  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.ros]

ROUGH = {"lidar1": [0.0, 0.0, 0.0], "lidar2": [2.4, 3.2, -2.0], "lidar3": [2.8, -2.8, 2.4]}
POSITION_TOL = 0.002
YAW_TOL = math.radians(0.04)
STEP_GOAL = 0.010
MATCH_DT = 0.15  # a quarter of a step time


def run(cmd: list[str]) -> str:
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, f"{cmd}\n{done.stdout}\n{done.stderr}"
    return done.stdout


def offline_steps(params: list[Path], out: Path) -> list[dict]:
    run([str(lib_exe("gait_fusion", "gait_offline")), str(SHIPPED),
         *[a for p in params for a in ("--params", str(p))], "-o", str(out), "--quiet"])
    return step_records(out / "steps.csv")


def truth_problems(steps: list[dict], live: bool = False) -> list[str]:
    """What keeps ``steps`` from matching the shipped walk's truth (empty: they match).
    ``live``: the gait-initiation contact may be missing (test_e2e_replay's KNOWN BUG)."""
    truth = GroundTruth.load(SHIPPED)
    by_t = {round(s["t"], 9): s for s in truth.steps}
    true = [{**c, **by_t.get(round(c["t"], 9), {"step_length": math.nan})} for c in truth.contacts]
    pairs = pair_steps(true, steps, MATCH_DT)
    if live and len(pairs) == len(true) - 1 and not pair_steps(true[:1], steps, MATCH_DT):
        true = true[1:]
    problems = []
    if len(pairs) != len(true):
        problems.append(f"found {len(pairs)} of {len(true)} true contacts")
    if len(steps) != len(pairs):
        problems.append(f"{len(steps) - len(pairs)} false steps")
    err = [s["step_length"] - t["step_length"] for t, s in pairs
           if finite(t["step_length"]) and finite(s["step_length"])]
    rmse = float(np.sqrt(np.mean(np.square(err)))) if err else math.inf
    if len(err) < len(true) - 2 or rmse > STEP_GOAL:
        problems.append(f"step-length RMSE {rmse * 1000:.1f} mm over {len(err)} steps")
    return problems


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory) -> tuple[Path, Path]:
    """(rough config, extrinsics.yaml written by calibrate_bag from a calibration session)."""
    tmp = tmp_path_factory.mktemp("calib")
    config = yaml.safe_load(TRIANGLE.read_text())
    config["/**"]["ros__parameters"]["extrinsics"] = ROUGH
    rough = tmp / "lab.yaml"
    rough.write_text(yaml.safe_dump(config))
    session = tmp / "calib_session"
    run([str(lib_exe("lidar_driver", "sim_record")), "--layout", "triangle", "--kind", "calib", "--seed", "1",
         "-o", str(session), "--no-plot"])
    extrinsics = tmp / "extrinsics.yaml"
    run([str(lib_exe("multi_calib", "calibrate_bag")), str(session), "--params", str(rough),
         "-o", str(extrinsics)])
    return rough, extrinsics


def test_calibration_recovers_the_sensor_poses(calibrated):
    _, extrinsics = calibrated
    truth = GroundTruth.load(SHIPPED)
    poses = read_extrinsics_yaml(extrinsics)
    ref = truth.sensor_world_pose("lidar1")
    assert sorted(poses) == ["lidar1", "lidar2", "lidar3"]
    for name, pose in poses.items():
        x, y, yaw = relative_pose(ref, truth.sensor_world_pose(name))
        assert math.hypot(pose.x - x, pose.y - y) <= POSITION_TOL, (name, pose, (x, y))
        assert abs(math.remainder(pose.yaw - yaw, 2 * math.pi)) <= YAW_TOL, (name, pose.yaw, yaw)


def test_steps_with_the_calibration_match_truth(calibrated, tmp_path):
    rough, extrinsics = calibrated
    assert truth_problems(offline_steps([rough], tmp_path / "rough")), \
        "the rough extrinsics already match truth: this test would not see a bad calibration"
    assert truth_problems(offline_steps([rough, extrinsics], tmp_path / "calibrated")) == []


def test_live_graph_takes_the_calibration(calibrated, tmp_path, monkeypatch):
    """gait_graph <rough config> --params extrinsics.yaml: the live graph measures with the calibration."""
    monkeypatch.setenv("ROS_DOMAIN_ID", str(fresh_domain()))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    rough, extrinsics = calibrated
    run = run_live(rough, f"replay:{SHIPPED}", ["--params", str(extrinsics)], tmp_path / "graph.log")
    assert truth_problems(run.steps, live=True) == []
