"""What gait_graph itself prints while the graph runs, and how it knows the
fusion has flushed: a listener on /gait/parameters and /diagnostics.

Every released step is printed as ``[gait_graph] step <side> t=... step ...
stride ... width ...`` (gait_fusion.ros.echo.step_line; t in seconds from the
first contact), the walk summary at the fusion's final update.  The fusion's ``gait_fusion: latency`` status says
when an update was its end-of-data flush: the settled samples reach the
newest data (``data_lag_s`` below FINAL_DATA_LAG; an ordinary update settles
``lag``, 0.6 s by default, behind it).
"""
from __future__ import annotations

import math
import threading
from collections.abc import Callable
from typing import Any

from gait_fusion.ros.echo import STEP_STATUS, step_line, value_of

WALK_STATUS = "gait/walk"
LATENCY_STATUS = "gait_fusion: latency"
FINAL_DATA_LAG = 0.1
"""s: an update whose settled samples are this close to the newest data is the end-of-data flush"""


class FusionWatch:
    """State of the fusion as seen on its topics (thread-safe reads)."""

    def __init__(self) -> None:
        self.updates = 0
        """latency statuses received (one per fusion update)"""
        self.last_final = False
        """the latest update was an end-of-data flush"""
        self.steps = 0
        self.walk: dict[str, float | str] = {}

    def flushed(self) -> bool:
        """The fusion has published nothing, or its latest update was its final flush."""
        return self.updates == 0 or self.last_final


class GraphListener:
    """An rclpy node in its own context and thread: prints steps through ``say``
    and keeps a FusionWatch."""

    def __init__(self, say: Callable[[str], None]) -> None:
        self.say = say
        self.watch = FusionWatch()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self.t0: float | None = None
        """the first released contact's data time (s): the printed times count from it"""

    def start(self) -> None:
        """Start listening (returns once the subscriptions exist)."""
        self._thread = threading.Thread(target=self._run, daemon=True, name="gait-listener")
        self._thread.start()
        self._ready.wait(10.0)

    def stop(self) -> None:
        """Stop listening (after the messages already delivered are handled)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)

    def _run(self) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        context = Context()
        rclpy.init(context=context, args=[])
        try:
            node = rclpy.create_node("gait_graph_listener", context=context, start_parameter_services=False)
            qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
            node.create_subscription(DiagnosticArray, "/gait/parameters", self.on_parameters, qos)
            node.create_subscription(DiagnosticArray, "/diagnostics", self.on_diagnostics, qos)
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(node)
            self._ready.set()
            while not self._stop.is_set() and context.ok():
                executor.spin_once(timeout_sec=0.05)
            while executor.context.ok():   # what has arrived already
                before = self.watch.steps, self.watch.updates
                executor.spin_once(timeout_sec=0.0)
                if (self.watch.steps, self.watch.updates) == before:
                    break
            executor.shutdown()
            node.destroy_node()
        finally:
            self._ready.set()
            rclpy.try_shutdown(context=context)

    def on_parameters(self, msg: Any) -> None:
        """Print each released step."""
        for status in msg.status:
            values = {kv.key: value_of(kv.value) for kv in status.values}
            if status.name.startswith(STEP_STATUS):
                self.watch.steps += 1
                t = values.get("t")
                if self.t0 is None and isinstance(t, float):
                    self.t0 = t
                    self.say(f"steps as released (t: s from the first contact, data time {t:.3f} s)")
                self.say(step_line(values, self.t0 or 0.0))
            elif status.name == WALK_STATUS:
                self.watch.walk = values

    def on_diagnostics(self, msg: Any) -> None:
        """Track the fusion's updates; print the walk summary at its final flush."""
        for status in msg.status:
            if status.name != LATENCY_STATUS:
                continue
            values = {kv.key: value_of(kv.value) for kv in status.values}
            lag = values.get("data_lag_s")
            final = isinstance(lag, float) and lag < FINAL_DATA_LAG
            self.watch.updates += 1
            if final and not self.watch.last_final:
                self.say(walk_line(self.watch.walk, values))
            self.watch.last_final = final


def walk_line(walk: dict[str, float | str], latency: dict[str, float | str]) -> str:
    """The fusion's end-of-data flush and the walk summary so far on one line."""
    def f(key: str, digits: int = 3) -> str:
        v = walk.get(key, math.nan)
        return f"{v:.{digits}f}" if isinstance(v, float) and math.isfinite(v) else "-"
    steps = latency.get("steps", math.nan)
    n = f"{steps:.0f}" if isinstance(steps, float) and math.isfinite(steps) else "?"
    return (f"fusion flushed at the end of the data: {n} steps; walk: cadence {f('cadence', 1)} steps/min, "
            f"speed {f('speed')} m/s, distance {f('walking_distance')} m")
