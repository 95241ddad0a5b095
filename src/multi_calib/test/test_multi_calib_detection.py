"""Cylinder detection and position capture on rendered scans of a scene with
walls, a pole of another radius and a carried cylinder (truth by construction)."""
from __future__ import annotations

import numpy as np
import pytest

from leg_detector.noise_model import NoiseModel
from multi_calib.cylinder_detection import detect_cylinder
from multi_calib.cylinder_synth import render_scan, triangle_layout
from multi_calib.observation import CalibrationError
from multi_calib.position_capture import BlobTimeline, capture_position

R = 0.05
NOISE = NoiseModel(0.002, 0.1)
WALLS = [(np.array([-1.0, -1.5]), np.array([4.5, -1.5])), (np.array([4.5, -1.5]), np.array([4.5, 4.0]))]
POLE = (np.array([3.2, -0.6]), 0.09)


def _scans(sensor, pose, centre_at, times, rng, extra=()):
    return [render_scan(sensor, t, pose, [(centre_at(t), R), POLE, *extra], WALLS, NOISE, rng) for t in times]


def test_static_cylinder_found_among_walls_and_pole():
    poses, centres, _ = triangle_layout()
    rng = np.random.default_rng(1)
    for s, pose in poses.items():
        det = detect_cylinder(_scans(s, pose, lambda t: centres[0], np.arange(10) * 0.1, rng), R, NOISE)
        assert len(det.candidates) == 1, (s, det.rejections)
        truth = pose.inverse().apply(centres[0])
        # per-scan centre sd at ~2 m with 4 mm range noise and ~6 points is ~2 mm; the median of 10: < 1 mm
        assert np.hypot(*(det.candidates[0].centre - truth)) < 0.005
        assert abs(det.candidates[0].radius - R) < 0.005


def test_pole_of_other_radius_is_rejected_with_reason():
    poses, _, _ = triangle_layout()
    rng = np.random.default_rng(2)
    pose = poses["lidar1"]
    scans = [render_scan("lidar1", t, pose, [(np.array([1.5, 1.0]), 0.065)], [], NOISE, rng)
             for t in np.arange(10) * 0.1]
    det = detect_cylinder(scans, R, NOISE)
    assert not det.candidates
    assert any("radius 0.06" in r for r in det.rejections), det.rejections


def test_carried_cylinder_is_rejected_as_moving():
    poses, _, _ = triangle_layout()
    rng = np.random.default_rng(3)
    walk = lambda t: np.array([0.8 + 0.5 * t, 1.0])        # 0.5 m/s
    det = detect_cylinder(_scans("lidar1", poses["lidar1"], walk, np.arange(10) * 0.1, rng), R, NOISE)
    assert not det.candidates
    assert any("not stationary" in r for r in det.rejections), det.rejections


def test_capture_needs_two_sensors():
    poses, centres, _ = triangle_layout()
    rng = np.random.default_rng(4)
    times = np.arange(10) * 0.1
    scans = {"lidar1": _scans("lidar1", poses["lidar1"], lambda t: centres[1], times, rng),
             "lidar2": [render_scan("lidar2", t, poses["lidar2"], [], WALLS, NOISE, rng) for t in times]}
    with pytest.raises(CalibrationError, match="seen by lidar1 only"):
        capture_position(0, scans, R, NOISE)
    scans["lidar3"] = _scans("lidar3", poses["lidar3"], lambda t: centres[1], times, rng)
    pos = capture_position(0, scans, R, NOISE)
    assert pos.sensors == ["lidar1", "lidar3"] and "lidar2" in pos.notes[0]


def test_recording_segmented_into_stationary_episodes():
    """Three 2 s stops separated by 1 s carries; every sensor sees every stop."""
    poses, centres, _ = triangle_layout()
    rng = np.random.default_rng(5)
    stops = [(0.0, 2.0, centres[0]), (3.0, 5.0, centres[2]), (6.0, 8.0, centres[4])]

    def at(t):
        for k, (a, b, c) in enumerate(stops):
            if a <= t <= b:
                return c
            if k + 1 < len(stops) and b < t < stops[k + 1][0]:
                f = (t - b) / (stops[k + 1][0] - b)
                return (1 - f) * c + f * stops[k + 1][2]
        return stops[-1][2]

    tl = BlobTimeline(list(poses), R, NOISE)
    for t in np.arange(0.0, 8.0, 0.1):
        for s, pose in poses.items():
            tl.add(s, render_scan(s, t, pose, [(at(t), R)], WALLS, NOISE, rng))
    positions, notes = tl.segment(min_duration=1.0)
    assert len(positions) == 3, notes
    for pos, (a, b, c) in zip(positions, stops):
        assert a - 0.2 <= pos.window[0] and pos.window[1] <= b + 0.2
        assert sorted(pos.sensors) == sorted(poses)
    windows = tl.windows([(a, b) for a, b, _ in stops])
    assert [len(p.observations) for p in windows] == [3, 3, 3]
