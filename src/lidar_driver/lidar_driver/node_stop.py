"""How a node process stops on Ctrl-C (SIGINT) and SIGTERM: between two
callbacks, with its rclpy context still valid.

rclpy's own signal handlers shut the context down at the signal, so whatever
the node logs while it is destroyed (its counters at exit, a recorder closing
its file) goes to a /rosout publisher whose context is gone, and rcl prints
``Failed to publish log message to rosout: publisher's context is invalid``.
Here rclpy is initialised without its handlers; the first SIGINT or SIGTERM
sets ``StopSignals.event``, the spin loop (``spin_until_stopped``, woken every
``POLL`` s) returns, the node is destroyed, and only then is the context shut
down (the ros2/demos order: destroy_node, then try_shutdown).  A second signal
while the node still spins raises KeyboardInterrupt at once (a callback that
does not return); once the node is being destroyed (``StopSignals.cleanup``)
further signals are only noted, so the destruction (bounded by the node's own
thread-join timeouts) ends without a traceback.
"""
from __future__ import annotations

import signal
import threading
from types import FrameType, TracebackType
from typing import Any

POLL = 0.1
"""s: the spin loop looks at the stop event at least this often"""
STOPPING_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopSignals:
    """Context manager: SIGINT and SIGTERM set ``event`` (the second one raises
    KeyboardInterrupt); the previous handlers come back on exit.  Main thread only."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.received: signal.Signals | None = None
        """the first stopping signal received"""
        self._previous: dict[int, Any] = {}
        self._cleaning = False

    def _on_signal(self, signum: int, _frame: FrameType | None) -> None:
        if self.event.is_set() and not self._cleaning:
            raise KeyboardInterrupt
        self.received = self.received or signal.Signals(signum)
        self.event.set()

    def cleanup(self) -> None:
        """From now on (the node is being destroyed) a signal interrupts nothing."""
        self._cleaning = True
        self.event.set()

    def __enter__(self) -> StopSignals:
        for sig in STOPPING_SIGNALS:
            self._previous[sig] = signal.signal(sig, self._on_signal)
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


def spin_until_stopped(executor: Any, stop: threading.Event, poll: float = POLL) -> None:
    """Spin ``executor`` until ``stop`` is set or its context is shut down
    (a node that ends itself, e.g. a replay at its end)."""
    from rclpy.executors import ExternalShutdownException

    context = executor.context
    while not stop.is_set() and context.ok():
        try:
            executor.spin_once(timeout_sec=poll)
        except ExternalShutdownException:
            return
