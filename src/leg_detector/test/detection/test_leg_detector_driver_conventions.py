"""Legs from scans written the way other drivers write them (lidar_driver.sim.drivers, an
independent implementation of their conventions), brought back by
lidar_driver.scan_msg.to_project_convention, against the simulator's walker truth.

Tolerance: the project-convention scans' own RMSE plus what the conversion cannot know -- the
driver's stamp latency (4 ms after the first sample for rplidar_ros / sllidar_ros2) times the
legs' peak swing speed (4 m/s); read as they are (reverse sample order), the errors are several
times larger."""
import numpy as np
import pytest

from leg_detector.detection.detector import DetectorConfig, LegDetector
from leg_detector.shared.frames import Pose2D
from lidar_driver.scan_msg import ScanPeriodTracker, recognise_convention, to_project_convention
from lidar_driver.sim.drivers import CONVENTIONS, to_driver
from lidar_driver.sim.raycast import simulate
from lidar_driver.sim.scene import preset

SCENE = preset("triangle", "walk", seed=1)
SENSOR = SCENE.sensors[0]
POSE = Pose2D(SENSOR.x, SENSOR.y, SENSOR.yaw)
PEAK_SPEED = 4.0


@pytest.fixture(scope="module")
def scans() -> list:
    return [s for s in simulate(SCENE) if s.frame_id == SENSOR.name][:60]


def _rmse(scans: list) -> float:
    errors = []
    for found in LegDetector(DetectorConfig()).detect_many(scans):
        for o in found.observations:
            if o.guess is None:
                continue
            world = POSE.apply(o.centre[None])[0]
            truth = SCENE.walker.positions(np.array([o.t]))
            errors.append(min(np.hypot(*(truth[side][0] - world)) for side in ("left", "right")))
    assert len(errors) > 30
    return float(np.sqrt(np.mean(np.square(errors))))


def _converted(scans: list, order: str = "auto") -> list:
    tracker = ScanPeriodTracker()
    return [to_project_convention(s, order, tracker.add(s.stamp)) for s in scans]


@pytest.mark.parametrize("driver", ["rplidar_ros", "sllidar_ros2"])
def test_slamtec_scans_recognised_and_reordered(scans: list, driver: str) -> None:
    conv = CONVENTIONS[driver]
    written = [to_driver(s, conv) for s in scans]
    assert all(recognise_convention(s) == "sllidar" for s in written)
    base, as_is, back = _rmse(scans), _rmse(written), _rmse(_converted(written))
    assert back <= base + conv.stamp_latency * PEAK_SPEED, (base, back)
    assert back < 0.5 * as_is, (as_is, back)


def test_ydlidar_order_from_the_override(scans: list) -> None:
    """A clockwise sensor through ydlidar_ros2's angle bins: the message does not say the sense of
    rotation, so scan_order reversed is the user's override (docs/sensor_conventions.md)."""
    written = [to_driver(s, CONVENTIONS["ydlidar_ros2"]) for s in scans]
    base, as_is, back = _rmse(scans), _rmse(written), _rmse(_converted(written, "reversed"))
    assert back <= base + 0.002, (base, back)
    assert back < 0.5 * as_is, (as_is, back)
