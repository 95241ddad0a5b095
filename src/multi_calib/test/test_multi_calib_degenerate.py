"""Every degenerate capture gives its own message and no result; the YAML
round-trips through the loader the other nodes use."""
from __future__ import annotations

import numpy as np
import pytest

from leg_detector.frames import Pose2D
from leg_detector.noise_model import NoiseModel
from leg_detector.shared_config import SharedConfig, load_yaml_params
from multi_calib.calib_io import read_extrinsics_yaml, write_extrinsics_yaml
from multi_calib.calibration import SolveSettings, calibrate
from multi_calib.cylinder_synth import line_layout, synthetic_observations, triangle_layout
from multi_calib.initialisation import initialise
from multi_calib.joint_gls import solve_extrinsics
from multi_calib.observation import CalibrationError
from multi_calib.position_capture import CapturedPosition

R = 0.05
NOISE = NoiseModel(0.001, 0.001)


def _obs(poses, centres, visible=None, true_radius=R, seed=0):
    return synthetic_observations(poses, centres, true_radius, NOISE, np.random.default_rng(seed),
                                  visible=visible, angle_step=np.deg2rad(0.45))


def _positions(obs):
    by = {}
    for o in obs:
        by.setdefault(o.position, []).append(o)
    return [CapturedPosition(k, (0.0, 1.0), v) for k, v in sorted(by.items())]


def test_fewer_than_two_positions_for_a_pair():
    poses, centres, visible = line_layout()
    keep = [0, 1, 2, 3, 4]                 # only one position between lidar2 and lidar3
    obs = _obs(poses, centres[keep], [visible[k] for k in keep])
    with pytest.raises(CalibrationError, match="fewer than two positions for a sensor pair: lidar3"):
        initialise(obs, list(poses), "lidar1", R)


def test_collinear_positions():
    poses, _, _ = triangle_layout()
    line = np.column_stack((np.linspace(0.8, 2.2, 5), np.full(5, 1.0)))
    with pytest.raises(CalibrationError, match="collinear"):
        initialise(_obs(poses, line), list(poses), "lidar1", R)


def test_coincident_positions():
    poses, _, _ = triangle_layout()
    blob = np.array([1.5, 1.0]) + np.random.default_rng(1).normal(scale=0.02, size=(5, 2))
    with pytest.raises(CalibrationError, match="coincident"):
        initialise(_obs(poses, blob), list(poses), "lidar1", R)


def test_sensor_linked_to_no_other():
    poses, centres, _ = triangle_layout()
    visible = [["lidar1", "lidar2"]] * 4 + [["lidar3"]]
    with pytest.raises(CalibrationError, match="sensor lidar3 is linked to no other"):
        initialise(_obs(poses, centres, visible), list(poses), "lidar1", R)


def test_sensor_never_seeing_the_cylinder():
    poses, centres, _ = triangle_layout()
    with pytest.raises(CalibrationError, match=r"\['lidar3'\] never saw the cylinder"):
        initialise(_obs(poses, centres, [["lidar1", "lidar2"]] * 5), list(poses), "lidar1", R)


def test_group_disconnected_from_reference():
    poses, centres, _ = triangle_layout()
    poses = poses | {"lidar4": Pose2D(0.2, 2.5, -0.9)}
    visible = [["lidar1", "lidar2"]] * 3 + [["lidar3", "lidar4"]] * 2
    centres = np.vstack((centres, [[1.3, 1.2]]))
    visible.append(["lidar3", "lidar4"])
    with pytest.raises(CalibrationError, match=r"sensors \['lidar3', 'lidar4'\] are linked only among themselves"):
        initialise(_obs(poses, centres, visible), list(poses), "lidar1", R)


def test_non_convergence():
    poses, centres, _ = triangle_layout()
    obs = _obs(poses, centres)
    init = initialise(obs, list(poses), "lidar1", R)
    with pytest.raises(CalibrationError, match="did not converge in 1 iterations"):
        solve_extrinsics(obs, init, list(poses), "lidar1", R, gamma=1e-15, max_iterations=1)


def test_radius_far_from_the_given_one():
    poses, centres, _ = triangle_layout()
    with pytest.raises(CalibrationError, match=r"detected cylinder radius 0\.0[67]\d+ m is far from the given"):
        calibrate(_positions(_obs(poses, centres, true_radius=0.07)), list(poses), "lidar1", R)


def test_too_few_positions():
    poses, centres, _ = triangle_layout()
    with pytest.raises(CalibrationError, match="1 cylinder position"):
        calibrate(_positions(_obs(poses, centres[:1])), list(poses), "lidar1", R)


def test_yaml_round_trip_through_shared_loader(tmp_path):
    poses, centres, _ = triangle_layout()
    _, res = calibrate(_positions(_obs(poses, centres)), list(poses), "lidar1", R, SolveSettings())
    path = write_extrinsics_yaml(tmp_path / "extrinsics.yaml", res.poses, "lidar1", comment="test")
    assert read_extrinsics_yaml(path) == res.poses
    params = load_yaml_params([path]) | {"sensors": list(poses)}
    cfg = SharedConfig.from_params(params)
    assert cfg.pose_of("lidar3") == res.poses["lidar3"]
    assert np.allclose(cfg.pose_of("lidar2").as_list(), poses["lidar2"].as_list(), atol=2e-3)
