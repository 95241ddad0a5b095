"""The one executor wait of the ROS tests: spin until a condition holds.

Test files get it as the ``spin_until`` fixture (conftest.py); support modules
import it (``test/`` is on the pytest pythonpath).
"""
from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any


def spin_until(executor: Any, condition: Callable[[], object], timeout: float = 30.0,
               period: float = 0.05) -> bool:
    """Spin ``executor`` until ``condition()`` is true or ``timeout`` s have passed.

    An event wait with a generous safety timeout, never a timing assertion;
    ``spin_until(ex, lambda: False, t)`` spins for ``t`` s.  ``period`` is the
    longest one turn waits when nothing arrives.  Returns ``condition()``.
    """
    deadline = time.monotonic() + timeout
    while not condition() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=period)
    return bool(condition())
