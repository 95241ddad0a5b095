"""Test-wide isolation: every test gets its own ROS_DOMAIN_ID and localhost-only discovery.

The domain id is derived from the worker's pid and a per-test counter, with the
parity set by the xdist worker, so the two workers of one run never share a
domain and concurrent runs on one machine rarely do.
"""
from __future__ import annotations

import itertools
import os
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"


def _real_scans_dir() -> str:
    """The real leg_tracker recordings: $GAIT_REAL_SCANS, else shared/ beside the
    checkout (how CI lays it out), else this workplace's /work/shared."""
    rel = Path("data") / "real-scans" / "leg_tracker"
    for candidate in (Path(__file__).resolve().parent.parent / "shared" / rel, Path("/work/shared") / rel):
        if candidate.is_dir():
            return str(candidate)
    return str(Path(__file__).resolve().parent.parent / "shared" / rel)


os.environ.setdefault("GAIT_REAL_SCANS", _real_scans_dir())
os.environ.setdefault("RCUTILS_LOGGING_BUFFERED_STREAM", "1")

_counter = itertools.count()
_WORKER = int(os.environ.get("PYTEST_XDIST_WORKER", "gw0").lstrip("gw") or 0) % 2
_SEED = (os.getpid() * 7919) % 115


def _next_domain_id() -> int:
    return 1 + 2 * ((_SEED + next(_counter)) % 115) + _WORKER


@pytest.fixture(autouse=True)
def ros_domain_id(monkeypatch: pytest.MonkeyPatch) -> int:
    """A domain id for this test alone, also exported for subprocesses."""
    domain = _next_domain_id()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    return domain


@pytest.fixture
def ros_context(ros_domain_id: int) -> Iterator[object]:
    """A private rclpy Context on this test's domain (rclpy's own test pattern)."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


@pytest.fixture
def spin_until() -> Callable[..., bool]:
    """``ros_support.spin_until(executor, condition, timeout=30.0, period=0.05)``:
    spin until ``condition()`` holds (an event wait with a safety timeout)."""
    from ros_support import spin_until as wait

    return wait


def _weight(item: pytest.Item) -> int:
    """0 for a test marked slow (longer end to end) or ros (real nodes over DDS), else 1."""
    return 0 if item.get_closest_marker("slow") or item.get_closest_marker("ros") else 1


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The files holding slow or ros tests first, each file's tests kept together and
    in order: with ``--dist loadfile`` the workers take whole files in this order, so
    the long ones start first and the short ones fill in at the end (without it the
    end-to-end files, collected last, left one worker idle for minutes)."""
    first: dict[str, int] = {}
    for item in items:
        key = str(item.path)
        first[key] = min(first.get(key, 1), _weight(item))
    rank = {key: (w, i) for i, (key, w) in enumerate(first.items())}
    items.sort(key=lambda item: rank[str(item.path)])
