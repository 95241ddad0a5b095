"""The node over real DDS: synthetic walking scans in, left/right legs out,
matching the truth; bad parameters rejected with a reason."""
import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PoseWithCovarianceStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import LaserScan

from leg_detector.ros.node import LegDetectorNode
from leg_detector.ros.observation_msg import observation_from_msg
from leg_detector.shared.noise_model import NoiseModel
from leg_detector.testing.synthetic import gait_legs, legs_scan
from lidar_driver.node_runtime import ParameterError
from lidar_driver.scan_msg import scan_to_msg

pytestmark = pytest.mark.ros
START, HEADING, SPEED = np.array([-2.5, 1.5]), 0.0, 1.2


def _truth(t: float) -> np.ndarray:
    return gait_legs(np.array([t]), START, HEADING, SPEED)[0]


def _as_sllidar(scan):
    """The turn as sllidar_ros2 publishes it (docs/sensor_conventions.md): reversed samples with a
    positive increment, its own frame name, scan_time = the read's duration (here 88 % of the turn),
    time_increment = scan_time / (N - 1), range_min 0.15."""
    from lidar_driver.scan import Scan

    n, read = scan.size, 0.88 * scan.scan_time
    return Scan("laser_frame", scan.stamp, scan.angle_min + (n - 1) * scan.angle_increment, -scan.angle_increment,
                read / (n - 1), read, 0.15, scan.range_max, scan.ranges[::-1].copy())


def _reversed_unrecognised(scan):
    """The sllidar turn with range_min 0.05 (a driver variant ``auto`` does not recognise): the node
    must be told ``scan_order:=reversed``."""
    from dataclasses import replace

    return replace(_as_sllidar(scan), range_min=0.05)


WRITERS = {"project": lambda s: s, "sllidar": _as_sllidar, "reversed_unrecognised": _reversed_unrecognised}


@pytest.mark.parametrize("driver", list(WRITERS))
def test_node_publishes_sides_matching_truth(ros_context, driver: str) -> None:
    """The node's legs against the walker's truth, from the project's scans, from the same turns
    written the way sllidar_ros2 writes them (recognised, reordered, retimed, renamed), and from a
    reversed variant it cannot recognise, with the ``scan_order`` override."""
    order = [Parameter("scan_order", value="reversed")] if driver == "reversed_unrecognised" else []
    node = LegDetectorNode(context=ros_context, parameter_overrides=[Parameter("sensor", value="lidar2"),
                                                                Parameter("sensors", value=["lidar2"]), *order])
    probe = rclpy.create_node("probe", context=ros_context)
    got: dict[str, list] = {"left": [], "right": []}
    for side in got:
        probe.create_subscription(PoseWithCovarianceStamped, f"/lidar2/legs/{side}",
                                  lambda m, s=side: got[s].append(m), 50)
    pub = probe.create_publisher(LaserScan, "/lidar2/scan", rclpy.qos.qos_profile_sensor_data)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    ex.add_node(probe)
    try:
        for _ in range(100):  # discovery
            ex.spin_once(timeout_sec=0.05)
            if pub.get_subscription_count() and probe.count_publishers("/lidar2/legs/left"):
                break
        rng = np.random.default_rng(0)
        for k in range(40):
            scan = legs_scan(lambda t: gait_legs(t - 100.0, START, HEADING, SPEED), 0.055, NoiseModel(), rng,
                             stamp=100.0 + k * 0.1, frame_id="lidar2")
            pub.publish(scan_to_msg(WRITERS[driver](scan)))
            for _ in range(5):
                ex.spin_once(timeout_sec=0.02)
        for _ in range(40):
            ex.spin_once(timeout_sec=0.05)
    finally:
        ex.shutdown()
        node.destroy_node()
        probe.destroy_node()
    assert len(got["left"]) > 15 and len(got["right"]) > 15
    confident = {"left": 0, "right": 0}
    for i, side in enumerate(("left", "right")):
        for m in got[side]:
            obs = observation_from_msg(m, side)
            assert m.header.frame_id == "lidar2" and obs.method == "gls"
            truth = _truth(obs.t - 100.0)
            err = np.hypot(*(truth - obs.centre).T)
            # every published leg is one of the legs, within 5 sigma of the larger axis
            # of P plus 3 mm of motion blur (4 m/s x 0.7 ms sweep); a confident one
            # (decoded side not 'unknown') is its own side's
            assert 0.5 <= obs.side_confidence <= 1.0 and obs.guess == side
            k = i if obs.side != "unknown" else int(np.argmin(err))
            assert err[k] < 5 * np.sqrt(np.linalg.eigvalsh(obs.covariance).max()) + 0.003
            confident[side] += obs.side != "unknown"


    assert confident["left"] > 10 and confident["right"] > 10


def test_bad_parameters_rejected_with_reason(ros_context) -> None:
    with pytest.raises(ParameterError, match="sensor"):
        LegDetectorNode(context=ros_context)
    node = LegDetectorNode(context=ros_context, parameter_overrides=[Parameter("sensor", value="lidar1")])
    try:
        res = node.set_parameters([Parameter("centre_method", value="median")])[0]
        assert not res.successful and "centre_method" in res.reason
        res = node.set_parameters([Parameter("chi2_gate", value=0.2)])[0]
        assert not res.successful and "chi2_gate" in res.reason
        res = node.set_parameters([Parameter("polygon", value=[0.0, 1.0, 2.0])])[0]
        assert not res.successful and "vertices" in res.reason
        ok = node.set_parameters([Parameter("centre_method", value="ls")])[0]
        assert ok.successful and node.detector.config.centre_method == "ls"
        node.set_parameters([Parameter("walkway", value=[0.0, 0.0, 3.0, 0.0, 3.0, 2.0])])
        assert len(node.detector.config.polygon) == 3  # lidar1 is the reference: identity extrinsics
    finally:
        node.destroy_node()


def test_sensor_model_on_diagnostics(ros_context) -> None:
    """Scans of still legs before four large round walls (R_d = hypot(4 mm, 0.002 d), 0.05 deg): the
    node publishes '<node>: sensor model' on /diagnostics with the measured noise, R_d at the walls'
    4 m within 15 % of the truth (a few windows of 720 bins: ~5 % sampling error)."""
    from diagnostic_msgs.msg import DiagnosticArray

    from leg_detector.testing.synthetic import still_legs_scan

    node = LegDetectorNode(context=ros_context, parameter_overrides=[Parameter("sensor", value="lidar1")])
    probe = rclpy.create_node("probe_diag", context=ros_context)
    status: list = []
    probe.create_subscription(DiagnosticArray, "/diagnostics",
                              lambda m: status.extend(s for s in m.status if s.name.endswith("sensor model")), 20)
    pub = probe.create_publisher(LaserScan, "/lidar1/scan", rclpy.qos.qos_profile_sensor_data)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    ex.add_node(probe)
    truth = NoiseModel(0.002, 0.05, 0.004)
    centres = np.array([[1.5, 0.4], [1.6, 0.1], [10.0, 0.0], [-10.0, 0.0], [0.0, 10.0], [0.0, -10.0]])
    radii = np.array([0.055, 0.055, 6.0, 6.0, 6.0, 6.0])
    try:
        for _ in range(100):
            ex.spin_once(timeout_sec=0.05)
            if pub.get_subscription_count():
                break
        rng = np.random.default_rng(1)
        for k in range(40):
            pub.publish(scan_to_msg(still_legs_scan(centres, radii, truth, rng, stamp=100.0 + 0.1 * k)))
            for _ in range(3):
                ex.spin_once(timeout_sec=0.02)
        deadline = 60
        while deadline and not any(any(v.key == "measured_range_noise_floor_m" for v in s.values) for s in status):
            ex.spin_once(timeout_sec=0.1)
            deadline -= 1
    finally:
        ex.shutdown()
        node.destroy_node()
        probe.destroy_node()
    measured = [s for s in status if any(v.key == "measured_range_noise_floor_m" for v in s.values)]
    assert measured, [s.message for s in status]
    values = {v.key: v.value for v in measured[-1].values}
    r_d = np.hypot(float(values["measured_range_noise_floor_m"]), 4.0 * float(values["measured_range_noise_per_m"]))
    assert r_d == pytest.approx(float(truth.range_std(np.array([4.0]))[0]), rel=0.15), values
    assert values["noise_source"] == "measured" and measured[-1].hardware_id == "lidar1"
    assert values["scene_moving"] == "False" and values["scene_moving_scans"] == "0", values   # still walls
