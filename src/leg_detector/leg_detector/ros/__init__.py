"""The leg detector node and its message conversions."""

from leg_detector.ros.observation_msg import MIN_CONFIDENCE, observation_from_msg, observation_to_msg
from leg_detector.ros.scan_counts import ScanCounts

__all__ = ["MIN_CONFIDENCE", "observation_to_msg", "observation_from_msg", "ScanCounts"]
