"""Other drivers' LaserScan conventions against the simulator's truth: a
simulated turn (the project's convention) written the way sllidar_ros2 /
rplidar_ros, ydlidar_ros2_driver and urg_node write it comes back to the
same samples, bearings and sample times; topic maps."""
import numpy as np
import pytest

from lidar_driver.scan import Scan
from lidar_driver.scan_msg import ScanPeriodTracker, recognise_convention, to_project_convention
from lidar_driver.sim.raycast import simulate
from lidar_driver.sim.scene import preset
from lidar_driver.topic_map import parse_topic_arguments, sensor_topics, topics_from_params


def _sim_scans(n: int = 6) -> list[Scan]:
    scans = [s for s in simulate(preset("triangle", "walk", seed=2), None, None) if s.frame_id == "lidar1"]
    return scans[:n]


def _as_sllidar(s: Scan, read_time: float) -> Scan:
    """What sllidar_ros2 publishes for this turn (docs/sensor_conventions.md): nodes ascending in the
    device's clockwise angle, ranges[N-1-i] = node i, angle_min = pi - theta_last, a positive increment,
    scan_time = the read's duration, time_increment = scan_time / (N-1), range_min 0.15, 0 = no return."""
    n = s.size
    r = np.where(np.isfinite(s.ranges), s.ranges, 0.0)[::-1]
    return Scan(s.frame_id, s.stamp, s.angle_min + (n - 1) * s.angle_increment, -s.angle_increment,
                read_time / (n - 1), read_time, 0.15, s.range_max, r)


def test_sllidar_scan_comes_back_to_acquisition_order() -> None:
    scans = _sim_scans()
    tracker = ScanPeriodTracker()
    for s in scans:
        foreign = _as_sllidar(s, read_time=0.88 * s.scan_time)     # the RPLIDAR A3: 12 % short
        assert recognise_convention(foreign) == "sllidar"
        back = to_project_convention(foreign, period=tracker.add(foreign.stamp))
        assert back.angle_increment == pytest.approx(s.angle_increment)
        np.testing.assert_allclose(back.angles(), s.angles(), atol=1e-12)
        np.testing.assert_array_equal(back.ranges, np.where(s.ranges >= 0.15, s.ranges, np.inf))
        if tracker.period is not None:      # from the second scan: the stamps' period, not the read's
            assert back.scan_time == pytest.approx(s.scan_time, rel=0.01)
            np.testing.assert_allclose(back.sample_times(), s.sample_times(), atol=0.01 * s.scan_time)


def test_override_and_project_scans_untouched() -> None:
    s = _sim_scans(1)[0]
    assert recognise_convention(s) == "project"
    same = to_project_convention(s)
    np.testing.assert_array_equal(same.ranges, s.ranges)
    assert same.angle_increment == s.angle_increment
    flipped = to_project_convention(s, scan_order="reversed")
    np.testing.assert_array_equal(flipped.ranges, s.ranges[::-1])
    np.testing.assert_allclose(flipped.angles(), s.angles()[::-1], atol=1e-12)
    with pytest.raises(ValueError, match="scan_order"):
        to_project_convention(s, scan_order="backwards")


def test_urg_and_ydlidar_no_returns_become_inf() -> None:
    urg = Scan("laser", 0.0, -2.35, 0.00614, 2.5e-5, 0.025, 0.02, 30.0, np.array([1.0, np.nan, 2.0, np.nan]))
    assert recognise_convention(urg) == "urg_node"
    assert np.isinf(to_project_convention(urg).ranges[[1, 3]]).all()
    n = 720
    yd = Scan("laser", 0.0, -np.pi, 2 * np.pi / (n - 1), 1e-4, 0.1, 0.1, 12.0, np.r_[np.zeros(10), np.ones(n - 10)])
    assert recognise_convention(yd) == "ydlidar"
    assert np.isinf(to_project_convention(yd).ranges[:10]).all()


def test_period_tracker_counts_missed_turns() -> None:
    t = ScanPeriodTracker()
    for stamp in (0.0, 0.08, 0.16, 0.32, 0.40):
        t.add(stamp)
    assert t.period == pytest.approx(0.08) and t.missed_turns == 1


def test_topic_maps() -> None:
    assert parse_topic_arguments(["/hog/scan0:=hog", "right_scan:=front"]) == {"hog": "/hog/scan0",
                                                                               "front": "right_scan"}
    assert sensor_topics(["hog", "lidar2"], {"hog": "/hog/scan0"}) == {"/hog/scan0": "hog", "/lidar2/scan": "lidar2"}
    assert topics_from_params({"topics.hog": "/hog/scan0", "sensors": ["hog"]}) == {"hog": "/hog/scan0"}
    for bad in ("hog", "/hog/scan0:=2x", "/hog/scan0=hog", ":=hog"):
        with pytest.raises(ValueError, match="--topic"):
            parse_topic_arguments([bad])
    with pytest.raises(ValueError, match="not one of sensors"):
        sensor_topics(["lidar1"], {"hog": "/hog/scan0"})
