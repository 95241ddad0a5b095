"""A static target of several cylinders: correspondences from the constellation,
then the joint GLS, against the simulator's truth."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from leg_detector.shared.frames import Pose2D
from lidar_driver.sim.raycast import simulate
from lidar_driver.sim.scene import Pole, Scenario, preset
from lidar_driver.sim.truth import GroundTruth
from multi_calib.calibration import calibrate
from multi_calib.observation import CalibrationError
from multi_calib.position_capture import BlobTimeline
from multi_calib.target import (
    capture_static_scans,
    capture_static_target,
    match_constellations,
    static_target_positions,
)
from multi_calib.testing.accuracy import pose_errors
from multi_calib.testing.sim_capture import PAPER_NOISE

TARGET = [(0.0, 0.0), (0.9, 0.25), (0.35, 1.1), (-0.5, 0.6)]
"""Cylinder centres of the target (m, target frame): all pairwise distances differ."""


def _target_session(layout: str, seed: int, centre: tuple[float, float], yaw: float,
                    target: list[tuple[float, float]] = TARGET,
                    range_noise: dict[str, float] | None = None) -> tuple[Scenario, float]:
    base = preset(layout, "calib", seed=seed)
    assert base.cylinder is not None
    radius = base.cylinder.radius
    pose = Pose2D(centre[0], centre[1], yaw)
    poles = [Pole(float(x), float(y), radius) for x, y in pose.apply(np.array(target))]
    k = range_noise or {}
    sensors = [dataclasses.replace(s, range_noise_per_m=k.get(s.name, PAPER_NOISE.range_noise_per_m),
                                   angle_noise_deg=PAPER_NOISE.angle_noise_deg) for s in base.sensors]
    scen = Scenario(sensors, base.reference_sensor, poles=poles, walls=base.walls, t0=base.t0, duration=2.0,
                    seed=seed, name="static_target")
    return scen, radius


def _timeline(scen: Scenario, radius: float) -> BlobTimeline:
    """The blobs of one simulated session."""
    tl = BlobTimeline([s.name for s in scen.sensors], radius, PAPER_NOISE)
    for scan in simulate(scen, scen.t0, scen.t0 + scen.duration):
        tl.add(scan.frame_id, scan)
    return tl


def test_constellation_matching_recovers_the_permutation() -> None:
    rng = np.random.default_rng(0)
    anchor = np.array(TARGET)
    for _ in range(20):
        pose = Pose2D(*rng.uniform(-3, 3, 2), rng.uniform(-np.pi, np.pi))
        perm = rng.permutation(len(TARGET))
        seen = perm[:3 + int(rng.integers(0, 2))]                       # 3 or 4 of the 4 cylinders
        other = pose.inverse().apply(anchor[seen]) + rng.normal(0, 0.002, (len(seen), 2))
        assert match_constellations(anchor, other) == {i: int(j) for i, j in enumerate(seen)}


def test_a_symmetric_constellation_is_refused() -> None:
    square = np.array([(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)])
    found = match_constellations(square, Pose2D(0.3, -0.2, 0.7).apply(square))
    assert isinstance(found, str) and "symmetric" in found


@pytest.mark.parametrize("layout,seed,placements", [
    ("triangle", 0, [((2.4, 0.3), 0.4)]),
    ("line", 1, [((6.6, -0.2), 0.3), ((13.4, -0.2), -0.5)]),     # between each pair in turn
])
def test_static_target_calibrates_the_sensors(layout: str, seed: int,
                                              placements: list[tuple[tuple[float, float], float]]) -> None:
    """The target placed once (triangle) or once per sensor pair (line): each
    placement's cylinders become positions, the joint GLS solves all of them."""
    windows, tl, scen = [], None, None
    for k, (centre, yaw) in enumerate(placements):
        scen, radius = _target_session(layout, seed + 10 * k, centre, yaw)
        scen = dataclasses.replace(scen, t0=scen.t0 + 10.0 * k)
        tl = tl or BlobTimeline([s.name for s in scen.sensors], radius, PAPER_NOISE)
        for scan in simulate(scen, scen.t0, scen.t0 + scen.duration):
            tl.add(scan.frame_id, scan)
        windows.append((scen.t0, scen.t0 + scen.duration))
    assert tl is not None and scen is not None
    positions, _notes = static_target_positions(tl, windows)
    assert len(positions) >= 3 * len(placements)
    assert len({p.index for p in positions}) == len(positions)
    sensors = [s.name for s in scen.sensors]
    _, res = calibrate(positions, sensors, scen.reference_sensor, tl.radius)
    truth = {s: Pose2D.from_sequence(p) for s, p in GroundTruth.from_scenario(scen).extrinsics.items()}
    err = pose_errors(res.poses, truth)
    for s in res.solved_sensors:
        sd = np.sqrt(np.diag(res.pose_covariance(s)))
        assert np.all(np.abs(err[s]) < 4.5 * sd), (s, err[s], sd)
        assert np.hypot(*err[s][:2]) < 0.005


def test_too_few_cylinders_is_refused_with_a_reason() -> None:
    scen, radius = _target_session("triangle", 2, (0.0, 1.5), 0.0, target=[(0.0, 0.0)])
    with pytest.raises(CalibrationError, match="static target"):
        capture_static_target(_timeline(scen, radius), (scen.t0, scen.t0 + scen.duration))


def test_live_capture_of_a_static_target_numbers_on() -> None:
    """calib_node's capture with target:=static: the recent scans of each sensor, positions numbered after the earlier ones."""
    scen, radius = _target_session("triangle", 3, (2.4, 0.3), -0.2)
    scans: dict[str, list] = {s.name: [] for s in scen.sensors}
    for scan in simulate(scen, scen.t0, scen.t0 + 1.0):
        scans[scan.frame_id].append(scan)
    positions, _ = capture_static_scans(5, scans, radius, PAPER_NOISE)
    assert len(positions) == len(TARGET)
    assert sorted(p.index for p in positions) == list(range(5, 5 + len(TARGET)))
    assert all(len(p.observations) >= 2 for p in positions)


def test_calibrate_bag_static_target(tmp_path) -> None:
    """calibrate_bag --static-target on a recording of the target, lidar3 a noisier model
    (k = 0.0022, an RPLIDAR A3, vs 0.001): every cylinder a position, the poses within 5 mm of the truth,
    range_bias.<s> and each sensor's measured noise.<s> in the YAML."""
    import subprocess
    from pathlib import Path

    from lidar_driver.recording import RecordingWriter
    from multi_calib.calib_io import read_extrinsics_yaml

    scen, radius = _target_session("triangle", 6, (2.4, 0.3), 0.9, range_noise={"lidar3": 0.0022})
    scen = dataclasses.replace(scen, duration=6.0)      # a few windows of static returns for the noise
    rec = tmp_path / "target"
    with RecordingWriter(rec) as writer:
        for s in scen.sensors:
            writer.add_topic(f"/{s.name}/scan", "sensor_msgs/msg/LaserScan")
        for scan in simulate(scen, scen.t0, scen.t0 + scen.duration):
            writer.write_scan(f"/{scan.frame_id}/scan", scan)
    params = tmp_path / "p.yaml"
    params.write_text("/**:\n  ros__parameters:\n    sensors: [lidar1, lidar2, lidar3]\n"
                      f"    cylinder_radius: {radius}\n    range_noise_per_m: 0.001\n    angle_noise_deg: 0.001\n")
    out = tmp_path / "extrinsics.yaml"
    exe = Path(__file__).resolve().parents[3] / "install/multi_calib/lib/multi_calib/calibrate_bag"
    proc = subprocess.run([str(exe), str(rec), "--params", str(params), "-o", str(out), "--static-target"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.count("position ") >= len(TARGET)
    truth = {s: Pose2D.from_sequence(p) for s, p in GroundTruth.from_scenario(scen).extrinsics.items()}
    err = pose_errors(read_extrinsics_yaml(out), truth)
    assert all(np.hypot(*err[s][:2]) < 0.005 for s in ("lidar2", "lidar3")), err
    assert "range_bias:" in out.read_text()
    import yaml

    noise = yaml.safe_load(out.read_text())["/**"]["ros__parameters"]["noise"]
    k = {s: v[0] for s, v in noise.items()}
    assert 0.0007 < k["lidar1"] < 0.0014 and 0.0007 < k["lidar2"] < 0.0014, k   # 0.001 within the estimate's spread
    assert 0.0018 < k["lidar3"] < 0.0027, k          # the RPLIDAR A3 level measured on real scans
