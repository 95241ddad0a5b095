"""gait_fusion_node on simulated time (use_sim_time, /clock as a fast replay drives it):
a pause of every sensor's legs is a pause, not a clock step, however fast the replay.

The legs of three sensors stop for 6 s of data time (nobody seen: standing, turning)
while /clock advances by those 6 s in ~0.1 s of wall time (a 60x replay).  Compared with
the steady clock, the legs' stamps would lead it by 6 s more after the pause than
before, which the time line takes for a forward clock step of every sensor (the window
restarts); compared with /clock they do not move.  Control: the same feed without
use_sim_time, where the steady clock is the right clock and the jump is a step."""
import numpy as np
import pytest
from geometry_msgs.msg import PoseWithCovarianceStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock

from gait_fusion.ros.node import GaitFusionNode
from leg_detector.ros.observation_msg import observation_to_msg
from leg_detector.shared.observation import LegObservation
from lidar_driver.scan import seconds_to_stamp

pytestmark = pytest.mark.ros
SENSORS = ("lidar1", "lidar2", "lidar3")
T0 = 1_700_000_000.0
PAUSE = 6.0


class Feed(Node):
    def __init__(self, context):
        super().__init__("feed", context=context)
        self.clock = self.create_publisher(Clock, "/clock", 10)
        self.pubs = {(s, side): self.create_publisher(PoseWithCovarianceStamped, f"/{s}/legs/{side}", 100)
                     for s in SENSORS for side in ("left", "right")}

    def tick(self, t: float) -> None:
        sec, nsec = seconds_to_stamp(t)
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = sec, nsec
        self.clock.publish(msg)


def _run(ros_context, spin_until, sim_time: bool) -> GaitFusionNode:
    node = GaitFusionNode(context=ros_context, parameter_overrides=[
        Parameter("sensors", value=list(SENSORS)), Parameter("reference_sensor", value="lidar1"),
        Parameter("idle_flush", value=5.0), Parameter("use_sim_time", value=sim_time)])
    feed = Feed(ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    ex.add_node(feed)
    try:
        spin_until(ex, lambda: all(p.get_subscription_count() for p in feed.pubs.values()), 10.0)
        times = np.concatenate((np.arange(0.0, 2.0, 0.1), np.arange(2.0 + PAUSE, 4.0 + PAUSE, 0.1)))
        for k, dt in enumerate(times):
            t = T0 + float(dt)
            if k and dt - times[k - 1] > 1.0:             # the pause: /clock runs on without legs
                for u in np.arange(times[k - 1], dt, 0.1):
                    feed.tick(T0 + float(u))
                    ex.spin_once(timeout_sec=0.002)
            feed.tick(t)
            for i, s in enumerate(SENSORS):
                for side, y in (("left", 0.1), ("right", -0.1)):
                    obs = LegObservation(s, side, 1.0, t + 0.003 * i, np.array([2.0 + 0.3 * dt, y]),
                                         np.eye(2) * 1e-5, 8, "gls")
                    feed.pubs[(s, side)].publish(observation_to_msg(obs))
            for _ in range(3):
                ex.spin_once(timeout_sec=0.005)
        spin_until(ex, lambda: node.received + sum(len(h) for h in node.timeline.held.values())
                   >= len(times) * len(SENSORS) * 2 - 6, 10.0)
    finally:
        ex.shutdown()
        feed.destroy_node()
    return node


def test_a_pause_on_simulated_time_is_not_a_clock_step(ros_context, spin_until):
    node = _run(ros_context, spin_until, sim_time=True)
    try:
        assert sum(node.timeline.steps.values()) == 0 and node.timeline.switches == 0, \
            (node.timeline.steps, node.timeline.switches)
        assert not any(node.timeline.held.values())
    finally:
        node.destroy_node()


def test_the_same_jump_on_the_steady_clock_is_a_step(ros_context, spin_until):
    node = _run(ros_context, spin_until, sim_time=False)
    try:
        assert sum(node.timeline.steps.values()) > 0 or node.timeline.switches > 0
    finally:
        node.destroy_node()
