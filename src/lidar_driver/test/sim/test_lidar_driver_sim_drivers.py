"""Driver conventions of the written LaserScans against the simulated turn they come from: bins,
span, sense, order, stamps and scan_time as each driver publishes them, and the same points."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from lidar_driver.recording import read_scans
from lidar_driver.sim.drivers import CONVENTIONS, to_driver
from lidar_driver.sim.raycast import sensor_scans
from lidar_driver.sim.record import main as sim_record
from lidar_driver.sim.scene import preset


def one_scan(clockwise: bool = True):
    scen = preset("triangle", "walk", dropout_prob=0.0, clockwise=clockwise,
                  angle_start=math.pi if clockwise else -math.pi)
    return next(sensor_scans(scen, 0, scen.t0 + 3.0, scen.t0 + 3.2))


@pytest.mark.parametrize("name", ["rplidar_ros", "sllidar_ros2"])
def test_rplidar_layout(name: str) -> None:
    raw = one_scan()
    out = to_driver(raw, CONVENTIONS[name])
    assert out.ranges.size == 1440 and out.angle_increment > 0
    assert out.angle_increment == pytest.approx(math.radians(359.0) / 1439)
    assert out.angle_min == pytest.approx(math.pi - math.radians(359.0))
    assert out.scan_time == pytest.approx(0.88 * raw.scan_time) and out.time_increment == pytest.approx(out.scan_time / 1439)
    assert out.stamp == pytest.approx(raw.stamp + 0.004)
    # every bin holds the raw sample nearest its bearing (720 raw samples fill 1440 bins: angle
    # compensation copies each into its neighbouring bins), at the bin's bearing
    raw_b = raw.angle_min + raw.angle_increment * np.arange(raw.ranges.size)
    bins = out.angle_min + out.angle_increment * np.arange(1440)
    idx = np.argmin(np.abs((bins[:, None] - raw_b[None, :] + math.pi) % (2 * math.pi) - math.pi), axis=1)
    assert np.array_equal(out.ranges, raw.ranges[idx])
    assert len(set(idx)) >= raw.ranges.size - 2          # all but the 1° gap the 359° span leaves
    # reverse acquisition order: the raw index behind consecutive bins decreases (clockwise sensor)
    steps = np.diff(idx)
    assert np.mean(steps <= 0) > 0.99


def test_urg_node_crops_the_field_of_view_in_acquisition_order() -> None:
    raw = one_scan(clockwise=False)
    out = to_driver(raw, CONVENTIONS["urg_node"])
    assert out.angle_increment == raw.angle_increment > 0
    assert out.angle_min == pytest.approx(-math.radians(135.0), abs=raw.angle_increment)
    assert out.ranges.size == pytest.approx(270 / 360 * raw.ranges.size, abs=2)
    first = int(round((out.angle_min - raw.angle_min) / raw.angle_increment))
    assert out.stamp == pytest.approx(raw.stamp + first * raw.time_increment)
    assert np.array_equal(out.ranges, raw.ranges[first:first + out.ranges.size])
    with pytest.raises(ValueError, match="counter-clockwise"):
        to_driver(one_scan(), CONVENTIONS["urg_node"])


def test_ydlidar_bins_by_angle_with_holes() -> None:
    raw = one_scan()
    out = to_driver(raw, CONVENTIONS["ydlidar_ros2"])
    assert out.angle_min == pytest.approx(-math.pi) and out.angle_increment == pytest.approx(2 * math.pi / 720)
    assert out.ranges.size == 720 and out.stamp == raw.stamp and out.scan_time == raw.scan_time
    # same bin count and grid as the raw turn: every raw return lands in its own bin, in ascending angle
    assert np.sort(out.ranges[np.isfinite(out.ranges)]).tolist() == np.sort(raw.ranges[np.isfinite(raw.ranges)]).tolist()


def test_sim_record_writes_the_driver_layout(tmp_path) -> None:
    out = tmp_path / "rec"
    assert sim_record(["--driver", "rplidar_ros", "--duration", "1.5", "--no-plot", "-o", str(out)]) == 0
    scans = [s[-1] for s in read_scans(out)]
    assert scans and all(s.ranges.size == 1440 and s.angle_increment > 0 for s in scans)
    assert sim_record(["--driver", "urg_node", "--duration", "1.5", "--no-plot", "-o", str(tmp_path / "u")]) == 0
    urg = [s[-1] for s in read_scans(tmp_path / "u")]
    assert urg and all(s.angle_increment > 0 and s.ranges.size < 720 for s in urg)
    assert dataclasses.is_dataclass(CONVENTIONS["urg_node"])
