"""When the source may start and when the emulators' scene may start: the
graph polled for subscribers, the scan topics watched for their first scan.

The source starts once every scan and leg topic has its subscriber
(``--ready-timeout``), so a replay loses no data.  All emulators share one
scene clock (``--epoch``), held (the walker stands at its start) until every
driver streams, then started for all at once (the emulators' stdin ``epoch``;
at most SCENE_WAIT s after the sources start, so a dead sensor does not hold
the others).
"""
from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from gait_fusion.graph.supervisor import Supervisor

SCENE_WAIT = 20.0
"""s from starting the sources: the scene starts then even if some driver is not
streaming (a dead or missing sensor)"""
SCENE_LEAD = 0.5
"""s from the moment every driver streams to scene time 0 (the command's delivery)"""


def wait_for_subscribers(topics: Sequence[str], timeout: float, stop: threading.Event,
                         give_up: Callable[[], bool] = lambda: False) -> list[str]:
    """Wait (graph polled) until every topic has a subscriber, ``stop`` is set or
    ``give_up()``; the topics still without one (empty: all ready)."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context, args=[])
    try:
        node = rclpy.create_node("gait_graph", context=context, start_parameter_services=False)
        deadline = time.monotonic() + timeout
        lonely = list(topics)
        while lonely and not stop.is_set() and not give_up() and time.monotonic() < deadline:
            lonely = [t for t in lonely if node.count_subscribers(t) == 0]
            if lonely:
                stop.wait(0.05)
        node.destroy_node()
        return lonely
    finally:
        rclpy.try_shutdown(context=context)


def wait_for_scans(topics: Sequence[str], timeout: float, stop: threading.Event) -> list[str]:
    """Wait until every topic delivered a LaserScan, ``stop`` is set or ``timeout``;
    the topics still silent (empty: all streaming)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import LaserScan

    context = Context()
    rclpy.init(context=context, args=[])
    try:
        node = rclpy.create_node("gait_graph_scene", context=context, start_parameter_services=False)
        silent = set(topics)
        for t in topics:
            node.create_subscription(LaserScan, t, lambda _m, t=t: silent.discard(t), qos_profile_sensor_data)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + timeout
        while silent and not stop.is_set() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        executor.shutdown()
        node.destroy_node()
        return sorted(silent)
    finally:
        rclpy.try_shutdown(context=context)


def start_scene_when_streaming(sup: "Supervisor", sensors: Sequence[str], timeout: float = SCENE_WAIT) -> None:
    """Once every sensor's scans flow (or after ``timeout``), start the emulators' scene."""
    t0 = time.monotonic()
    silent = wait_for_scans([f"/{s}/scan" for s in sensors], timeout, sup.stop)
    if sup.stop.is_set():
        return
    waited = time.monotonic() - t0
    why = (f"every driver streaming after {waited:.1f} s" if not silent else
           f"starting without {silent}, silent after {waited:.1f} s")
    sup.start_scene(time.time() + SCENE_LEAD, why)
