"""Cylinder detection and position capture on lidar_driver simulator scans of
scenes with walls, poles of other radii, an occluder and a carried cylinder,
against the simulator's truth (harsh noise: angle 0.1 deg, range 0.002 d)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from leg_detector.shared.frames import Pose2D
from lidar_driver.sim.raycast import simulate
from lidar_driver.sim.scene import Cylinder, MovingCircle, Pole, Scenario, Wall, preset
from multi_calib.cylinder_detection import Candidate, Detection, detect_cylinder
from multi_calib.observation import CalibrationError
from multi_calib.position_capture import BlobTimeline, capture_position
from multi_calib.testing.sim_capture import HARSH_NOISE

NOISE = HARSH_NOISE


def _scene(**overrides: object) -> Scenario:
    return preset("triangle", "calib", seed=5, range_noise_per_m=NOISE.range_noise_per_m,
                  angle_noise_deg=NOISE.angle_noise_deg, **overrides)


def _scans_by_sensor(scen: Scenario, t0: float, t1: float) -> dict[str, list]:
    out: dict[str, list] = {s.name: [] for s in scen.sensors}
    for scan in simulate(scen, t0, t1):
        out[scan.frame_id].append(scan)
    return out


def _sensor_frame(scen: Scenario, sensor: str, world: np.ndarray) -> np.ndarray:
    spec = scen.sensor(sensor)
    return Pose2D(spec.x, spec.y, spec.yaw).inverse().apply(np.asarray(world, dtype=float))


def _centre_sd_bound(cand: Candidate, centre: np.ndarray) -> float:
    """Largest 1-sigma of the candidate's centre implied by the noise model: the
    known-radius information sum u u^T / q over its points at the TRUE centre
    (eq. 5-9), times 1.25 because Candidate.centre is a median of per-scan fits
    (asymptotic efficiency of the median 2/pi)."""
    u = cand.points - centre
    u /= np.hypot(u[:, 0], u[:, 1])[:, None]
    q = np.einsum("ni,nij,nj->n", u, cand.covariances, u)
    info = np.einsum("ni,nj,n->ij", u, u, 1.0 / q)
    return 1.25 * float(np.sqrt(np.linalg.eigvalsh(np.linalg.inv(info)).max()))


def test_static_cylinder_found_among_walls_and_poles():
    scen = _scene()
    scen = dataclasses.replace(scen, poles=scen.poles + [Pole(3.9, -1.6, 0.16)])
    t0, t1 = scen.cylinder.windows()[0]
    for sensor, scans in _scans_by_sensor(scen, t0, t1).items():
        det = detect_cylinder(scans, scen.cylinder.radius, NOISE)
        assert len(det.candidates) == 1, (sensor, det.rejections)
        truth = _sensor_frame(scen, sensor, scen.cylinder.positions[0])
        err = float(np.hypot(*(det.candidates[0].centre - truth)))
        # 5 sigma of the median centre (one-sided bound on the error norm, false alarm < 1e-5)
        assert err < 5.0 * _centre_sd_bound(det.candidates[0], truth), (sensor, err)


def _lidar1_detection(**scene: object) -> Detection:
    """lidar1's verdict on the first second of the triangle room without the
    calibration cylinder but with ``scene`` (poles, movers) added."""
    scen = dataclasses.replace(_scene(), cylinder=None, **scene)
    return detect_cylinder(_scans_by_sensor(scen, scen.t0, scen.t0 + 1.0)["lidar1"], 0.10, NOISE)


def test_pole_of_other_radius_is_rejected_with_reason():
    det = _lidar1_detection(poles=[Pole(2.2, 0.3, 0.125)])
    assert not det.candidates
    assert any("radius 0.12" in r for r in det.rejections), det.rejections


def test_carried_cylinder_is_rejected_as_moving():
    det = _lidar1_detection(movers=[MovingCircle(1.4, 0.3, 0.5, 0.0, 0.10, t_ref=1_700_000_000.0)])
    assert not det.candidates
    assert any("not stationary" in r for r in det.rejections), det.rejections


def test_capture_needs_two_sensors():
    scen = _scene()
    # a 0.3 m board 0.5 m in front of lidar2, across its line of sight to position 0
    lidar2, target = np.array([-0.6, 1.2]), np.array(scen.cylinder.positions[0])
    ahead = (target - lidar2) / np.hypot(*(target - lidar2))
    mid, across = lidar2 + 0.5 * ahead, 0.15 * np.array([-ahead[1], ahead[0]])
    board = Wall(*(mid - across), *(mid + across))
    scen = dataclasses.replace(scen, walls=scen.walls + [board])
    scans = _scans_by_sensor(scen, *scen.cylinder.windows()[0])
    with pytest.raises(CalibrationError, match="seen by lidar1 only"):
        capture_position(0, {s: scans[s] for s in ("lidar1", "lidar2")}, scen.cylinder.radius, NOISE)
    pos = capture_position(0, scans, scen.cylinder.radius, NOISE)
    assert pos.sensors == ["lidar1", "lidar3"] and "lidar2" in pos.notes[0]


def test_recording_segmented_into_stationary_episodes():
    """Three 2 s stops; between them the cylinder is carried in view for 1 s at ~1.5 m/s."""
    base = _scene()
    cyl = Cylinder(base.cylinder.radius, base.cylinder.positions[:3], base.cylinder.t_start, hold=2.0,
                   gap=1.0, carried=True)
    scen = dataclasses.replace(base, cylinder=cyl, duration=cyl.t_end - base.t0 + 0.5)
    mid_gap = 0.5 * (cyl.windows()[0][1] + cyl.windows()[1][0])
    assert np.allclose(cyl.centre(np.array([mid_gap]))[0], np.mean(cyl.positions[:2], axis=0))
    names = [s.name for s in scen.sensors]
    tl = BlobTimeline(names, cyl.radius, NOISE)
    for scan in simulate(scen):
        tl.add(scan.frame_id, scan)
    positions, notes = tl.segment(min_duration=1.0)
    assert len(positions) == 3, notes
    for pos, (a, b) in zip(positions, cyl.windows()):
        # one scan period (0.1 s) of slack each side, plus the stamp jitter
        assert a - 0.2 <= pos.window[0] and pos.window[1] <= b + 0.2
        assert sorted(pos.sensors) == sorted(names)
    # explicit windows end one turn (0.1 s) early: a scan stamped at b - 0.05 still sweeps past b
    held = [(a, b - 0.1) for a, b in cyl.windows()]
    assert [len(p.observations) for p in tl.windows(held)] == [3, 3, 3]
