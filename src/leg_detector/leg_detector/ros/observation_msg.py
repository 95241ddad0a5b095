"""LegObservation <-> geometry_msgs/PoseWithCovarianceStamped.

Layout (echo-readable; the 6x6 covariance is row-major over x, y, z, rot x, rot y, rot z):

| field | carries |
|---|---|
| header.stamp | the leg's own observation time (``LegObservation.t``) |
| header.frame_id | the sensor's frame (= sensor name) |
| pose.position.x, .y | centre (m); .z = 0 (the scan plane) |
| pose.orientation | identity (a leg has no heading) |
| covariance[0], [1], [6], [7] | P xx, xy, yx, yy (m^2) |
| covariance[14] | 0 (z not estimated) |
| covariance[21] | side confidence: probability that the topic's side is right, 0.5..1 (0.5 = no idea) |
| covariance[28] | centre method: 0 gls, 1 ls, 2 centroid |
| covariance[35] | number of points in the cluster |

The side itself is the topic (/<s>/legs/left or /<s>/legs/right): every leg of
the tracked person is published on its best-guess side, however unsure.
:func:`observation_from_msg` turns a guess below ``min_confidence`` back into
side 'unknown' (``guess`` = the topic), which is what the detector core reports.
"""
from __future__ import annotations

from typing import Any, cast

import numpy as np
from geometry_msgs.msg import PoseWithCovarianceStamped

from leg_detector.shared.observation import METHODS, LegObservation, Side
from leg_detector.sides.classifier import SideParams
from lidar_driver.scan import seconds_to_stamp, stamp_to_seconds

SIDE_CONFIDENCE, METHOD, N_POINTS = 21, 28, 35
MIN_CONFIDENCE = SideParams().min_confidence


def observation_to_msg(obs: LegObservation) -> PoseWithCovarianceStamped:
    """A PoseWithCovarianceStamped of ``obs`` in the layout above (side confidence, method and points in spare covariance slots)."""
    msg = PoseWithCovarianceStamped()
    msg.header.frame_id = obs.sensor
    msg.header.stamp.sec, msg.header.stamp.nanosec = seconds_to_stamp(obs.t)
    msg.pose.pose.position.x = float(obs.centre[0])
    msg.pose.pose.position.y = float(obs.centre[1])
    msg.pose.pose.orientation.w = 1.0
    cov = np.zeros(36)
    cov[[0, 1, 6, 7]] = np.asarray(obs.covariance, dtype=np.float64).reshape(4)
    cov[SIDE_CONFIDENCE] = obs.side_confidence
    cov[METHOD] = METHODS.index(obs.method)
    cov[N_POINTS] = obs.n_points
    msg.pose.covariance = cov
    return msg


def observation_from_msg(msg: Any, side: str, min_confidence: float = MIN_CONFIDENCE) -> LegObservation:
    """Duck-typed (rclpy, rosbags, mcap_ros2); ``side`` comes from the topic and
    becomes 'unknown' when the confidence is below ``min_confidence``."""
    cov = np.asarray(msg.pose.covariance, dtype=np.float64)
    conf = float(cov[SIDE_CONFIDENCE])
    return LegObservation(
        sensor=str(msg.header.frame_id), side=cast(Side, side if conf >= min_confidence else "unknown"),
        side_confidence=conf, guess=side,
        t=stamp_to_seconds(msg.header.stamp.sec, msg.header.stamp.nanosec),
        centre=np.array([msg.pose.pose.position.x, msg.pose.pose.position.y]),
        covariance=cov[[0, 1, 6, 7]].reshape(2, 2), n_points=int(cov[N_POINTS]),
        method=METHODS[int(cov[METHOD])])
