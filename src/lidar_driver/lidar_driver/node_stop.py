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

A node's own stopping work (its threads joined, its files written: the node's
``finish``, node_runtime.FinishingNode) is unbounded; what follows, rclpy's and the middleware's teardown
and the interpreter's exit, is bounded by ``TeardownBound``: a process whose
DDS teardown does not return ends anyway, with one line.
"""
from __future__ import annotations

import atexit
import faulthandler
import os
import signal
import sys
import tempfile
import threading
from pathlib import Path
from types import FrameType, TracebackType
from typing import Any

POLL = 0.1
"""s: the spin loop looks at the stop event at least this often"""
TEARDOWN_LIMIT = 2.5
"""s: rclpy's teardown (node, context, participant) and the interpreter's exit end within this"""
HELD_LOCK_MARGIN = 1.5
"""s: after the limit, a teardown that holds the interpreter lock is ended from C (faulthandler)"""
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


class TeardownBound:
    """Context manager around rclpy's teardown: inside it, and again from the
    interpreter's exit on, the process exits with ``code`` within ``limit`` s
    whatever rclpy or the middleware do: past the limit it prints one line naming
    a file with every thread's stack, and exits.  A teardown stuck in C with the
    interpreter lock held is ended ``HELD_LOCK_MARGIN`` s later by faulthandler's
    own thread (exit code 1, the stacks on stderr).  Leaving the block disarms
    it, so a caller that goes on after run_node is not cut short."""

    def __init__(self, prog: str, code: int, limit: float = TEARDOWN_LIMIT) -> None:
        self.prog, self.code, self.limit = prog, code, limit
        self._timer: threading.Timer | None = None

    def arm(self) -> None:
        """Start (or restart) the limit's clock."""
        self.disarm()
        self._timer = threading.Timer(self.limit, self._expire)
        self._timer.daemon = True
        self._timer.start()
        faulthandler.dump_traceback_later(self.limit + HELD_LOCK_MARGIN, exit=True)

    def disarm(self) -> None:
        """Stop the clock."""
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
            faulthandler.cancel_dump_traceback_later()

    def _expire(self) -> None:
        stacks = Path(tempfile.gettempdir()) / f"{self.prog}-{os.getpid()}-teardown.txt"
        try:
            with stacks.open("w") as out:
                faulthandler.dump_traceback(out, all_threads=True)
            where = f"thread stacks in {stacks}"
        except OSError as exc:
            where = f"thread stacks not written: {exc}"
        print(f"{self.prog}: the middleware's teardown did not end within {self.limit:g} s; exiting ({where})",
              file=sys.stderr, flush=True)
        os._exit(self.code)

    def __enter__(self) -> TeardownBound:
        self.arm()
        atexit.register(self.arm)
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.disarm()
