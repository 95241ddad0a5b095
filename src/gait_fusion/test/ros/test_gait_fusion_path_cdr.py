"""path_cdr against rclpy's own serialisation: the bytes deserialise to the
nav_msgs/Path built pose by pose (padding bytes are not compared: Fast DDS
leaves them uninitialised)."""
import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from rclpy.serialization import deserialize_message, serialize_message

from gait_fusion.ros.path_cdr import path_cdr
from lidar_driver.scan import seconds_to_stamp


def _path(frame: str, stamp: float, t: np.ndarray, xy: np.ndarray) -> Path:
    m = Path()
    m.header.frame_id = frame
    m.header.stamp.sec, m.header.stamp.nanosec = seconds_to_stamp(stamp)
    for ti, p in zip(t, xy):
        ps = PoseStamped()
        ps.header.frame_id = frame
        ps.header.stamp.sec, ps.header.stamp.nanosec = seconds_to_stamp(float(ti))
        ps.pose.position.x, ps.pose.position.y = float(p[0]), float(p[1])
        ps.pose.orientation.w = 1.0
        m.poses.append(ps)
    return m


@pytest.mark.parametrize("frame", ["", "a", "ab", "abc", "abcd", "lidar1", "reference_frame_17"])
@pytest.mark.parametrize("n", [0, 1, 2, 7])
def test_path_bytes_are_the_message(frame, n):
    """Every frame-name length mod 8 (the padding before the doubles) and 0-7 poses."""
    rng = np.random.default_rng(n * 31 + len(frame))
    t = 1.7e9 + np.sort(rng.uniform(0.0, 100.0, n))
    xy = rng.normal(0.0, 3.0, (n, 2))
    expected = _path(frame, 1.7e9 + 50.25, t, xy)
    got = path_cdr(frame, 1.7e9 + 50.25, t, xy)
    assert len(got) == len(serialize_message(expected))
    assert deserialize_message(got, Path) == expected


def test_mismatched_lengths_are_rejected():
    with pytest.raises(ValueError, match="3 times and 2 positions"):
        path_cdr("lidar1", 0.0, np.zeros(3), np.zeros((2, 2)))
