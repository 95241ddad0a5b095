"""Every degenerate capture gives its own message and no result; the YAML
round-trips through the loader the other nodes use.  The captures are
lidar_driver simulator recordings through the full path (scans -> detection ->
capture); a sensor "not seeing" a position is its observation left out."""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Collection, Sequence

import numpy as np
import pytest

from leg_detector.shared.config import SharedConfig, load_yaml_params
from lidar_driver.sim.scene import Scenario, SensorSpec, preset
from multi_calib.calib_io import read_extrinsics_yaml, write_extrinsics_yaml
from multi_calib.calibration import SolveSettings, calibrate
from multi_calib.initialisation import initialise
from multi_calib.joint_gls import solve_extrinsics
from multi_calib.observation import CalibrationError, CylinderObservation
from multi_calib.position_capture import CapturedPosition
from multi_calib.testing.accuracy import pose_errors
from multi_calib.testing.sim_capture import PAPER_NOISE, SimCapture, capture_scenario

NOISE = PAPER_NOISE


def _with_positions(scen: Scenario, positions: Sequence[tuple[float, float]], **cyl: object) -> Scenario:
    cylinder = dataclasses.replace(scen.cylinder, positions=tuple(map(tuple, positions)), **cyl)
    return dataclasses.replace(scen, cylinder=cylinder, duration=cylinder.t_end - scen.t0 + 0.5)


def _capture(scen: Scenario) -> SimCapture:
    return capture_scenario(scen, NOISE)


def _observations(cap: SimCapture, visible: dict[int, Collection[str]] | None = None
                  ) -> list[CylinderObservation]:
    """The capture's observations; with ``visible``, only those positions and sensors."""
    obs = [o for p in cap.positions for o in p.observations]
    if visible is None:
        return obs
    return [o for o in obs if o.sensor in visible.get(o.position, ())]


def _positions(obs: Sequence[CylinderObservation]) -> list[CapturedPosition]:
    by: dict[int, list[CylinderObservation]] = {}
    for o in obs:
        by.setdefault(o.position, []).append(o)
    return [CapturedPosition(k, (0.0, 1.0), v) for k, v in sorted(by.items())]


@pytest.fixture(scope="module")
def triangle() -> SimCapture:
    return _capture(preset("triangle", "calib", seed=21))


@pytest.fixture(scope="module")
def four_sensors() -> SimCapture:
    """The triangle room with a fourth sensor on the far wall and a sixth position."""
    base = preset("triangle", "calib", seed=22)
    scen = dataclasses.replace(base, sensors=base.sensors + [SensorSpec("lidar4", 2.4, 2.6, -math.pi / 2,
                                                                        phase=0.053)])
    return _capture(_with_positions(scen, base.cylinder.positions + ((2.0, 0.0),)))


def test_fewer_than_two_positions_for_a_pair():
    cap = _capture(preset("line", "calib", seed=23))
    # every lidar1-lidar2 position, and only the first of the lidar1-lidar3 ones
    first = min(p.index for p in cap.positions if "lidar3" in p.sensors)
    obs = _observations(cap, {p.index: cap.sensors for p in cap.positions
                              if "lidar3" not in p.sensors or p.index == first})
    assert {o.sensor for o in obs if o.position == first} == {"lidar1", "lidar3"}
    with pytest.raises(CalibrationError, match="fewer than two positions for a sensor pair: lidar3"):
        initialise(obs, cap.sensors, "lidar1", cap.radius)


def test_collinear_positions():
    line = [(x, 0.3) for x in np.linspace(1.0, 3.8, 5)]
    cap = _capture(_with_positions(preset("triangle", "calib", seed=24), line))
    with pytest.raises(CalibrationError, match="collinear"):
        initialise(_observations(cap), cap.sensors, "lidar1", cap.radius)


def test_coincident_positions():
    blob = np.array([2.4, 0.1]) + np.random.default_rng(1).uniform(-0.02, 0.02, size=(5, 2))
    cap = _capture(_with_positions(preset("triangle", "calib", seed=25), blob))
    with pytest.raises(CalibrationError, match="coincident"):
        initialise(_observations(cap), cap.sensors, "lidar1", cap.radius)


def test_sensor_linked_to_no_other(triangle):
    visible = {k: ["lidar1", "lidar2"] for k in range(4)} | {4: ["lidar3"]}
    with pytest.raises(CalibrationError, match="sensor lidar3 is linked to no other"):
        initialise(_observations(triangle, visible), triangle.sensors, "lidar1", triangle.radius)


def test_sensor_never_seeing_the_cylinder(triangle):
    visible = {k: ["lidar1", "lidar2"] for k in range(5)}
    with pytest.raises(CalibrationError, match=r"\['lidar3'\] never saw the cylinder"):
        initialise(_observations(triangle, visible), triangle.sensors, "lidar1", triangle.radius)


def test_group_disconnected_from_reference(four_sensors):
    visible = {k: ["lidar1", "lidar2"] for k in range(3)} | {k: ["lidar3", "lidar4"] for k in range(3, 6)}
    with pytest.raises(CalibrationError,
                       match=r"sensors \['lidar3', 'lidar4'\] are linked only among themselves"):
        initialise(_observations(four_sensors, visible), four_sensors.sensors, "lidar1", four_sensors.radius)


def test_four_sensors_all_linked_solve(four_sensors):
    """The same capture with every observation kept calibrates all four sensors;
    3 mm / 0.1 deg is > 5 GLS sigmas (test_multi_calib_gls), far below a wrong link."""
    _, res = calibrate(four_sensors.positions, four_sensors.sensors, "lidar1", four_sensors.radius)
    for s, e in pose_errors(res.poses, four_sensors.truth).items():
        assert np.all(np.abs(e[:2]) < 3e-3) and abs(e[2]) < np.deg2rad(0.1), (s, e)


def test_non_convergence(triangle):
    obs = _observations(triangle)
    init = initialise(obs, triangle.sensors, "lidar1", triangle.radius)
    with pytest.raises(CalibrationError, match="did not converge in 1 iterations"):
        solve_extrinsics(obs, init, triangle.sensors, "lidar1", triangle.radius, gamma=1e-15,
                         max_iterations=1)


def test_radius_far_from_the_given_one():
    """A 6 mm tape error passes the detection (8 mm tolerance) and is refused by
    the solve's radius_tolerance (here 3 mm; r_e's sd is ~0.1 mm)."""
    cap = _capture(preset("triangle", "calib", seed=26, true_radius=0.106))
    with pytest.raises(CalibrationError, match=r"detected cylinder radius 0\.10[5-7]\d* m is far from the given"):
        calibrate(cap.positions, cap.sensors, "lidar1", cap.radius, SolveSettings(radius_tolerance=0.003))


def test_too_few_positions(triangle):
    with pytest.raises(CalibrationError, match="1 cylinder position"):
        calibrate(triangle.positions[:1], triangle.sensors, "lidar1", triangle.radius)


def test_yaml_round_trip_through_shared_loader(triangle, tmp_path):
    _, res = calibrate(_positions(_observations(triangle)), triangle.sensors, "lidar1", triangle.radius)
    path = write_extrinsics_yaml(tmp_path / "extrinsics.yaml", res.poses, "lidar1", comment="test")
    assert read_extrinsics_yaml(path) == res.poses
    cfg = SharedConfig.from_params(load_yaml_params([path]) | {"sensors": triangle.sensors})
    assert cfg.pose_of("lidar3") == res.poses["lidar3"]
    # > 5 GLS sigmas (see test_four_sensors_all_linked_solve)
    assert np.allclose(cfg.pose_of("lidar2").as_list(), triangle.truth["lidar2"].as_list(), atol=3e-3)
