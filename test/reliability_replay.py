"""Helpers of the replay fault tests: damaged or re-timed copies of the shipped
recording, and one live graph run (``gait_graph --source replay:<file>``, real
processes and DDS) with an in-process gait listener."""
from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]

from e2e_support import SHIPPED, TRIANGLE  # noqa: E402
from example_subscriber import GaitListener  # noqa: E402
from live_graph import GAIT_GRAPH  # noqa: E402

from lidar_driver.recording import RecordingDamaged, RecordingWriter, read_scans  # noqa: E402
from lidar_driver.scan import Scan  # noqa: E402

SOURCE = next(SHIPPED.glob("*.mcap"))


@dataclass
class GraphOutcome:
    code: int | None            # gait_graph's exit code (None: still up when stopped by the test)
    steps: list[dict]
    log: str
    failure_to_exit_s: float    # from the source's failure line to the graph's own exit (nan if none)
    finished_to_flush_s: float  # from the replay's end to the fusion's final flush (nan if none)
    diagnostics: dict[str, dict[str, str]] = field(default_factory=dict)  # last values of each /diagnostics status


def truncated(tmp: Path, keep: float) -> tuple[Path, float]:
    """The shipped recording cut at ``keep`` of its bytes; (file, last readable scan stamp)."""
    data = SOURCE.read_bytes()
    cut = tmp / "cut.mcap"
    cut.write_bytes(data[:int(len(data) * keep)])
    return cut, _last_stamp(cut)


def corrupted(tmp: Path, at: float, length: int = 4096) -> tuple[Path, float]:
    """The shipped recording with ``length`` bytes at ``at`` of its size overwritten by 0xA5."""
    data = bytearray(SOURCE.read_bytes())
    i = int(len(data) * at)
    data[i:i + length] = b"\xa5" * length
    bad = tmp / "corrupt.mcap"
    bad.write_bytes(bytes(data))
    return bad, _last_stamp(bad)


def _last_stamp(path: Path) -> float:
    stamps = []
    with pytest.raises(RecordingDamaged):
        for _, scan in read_scans(path):
            stamps.append(scan.stamp)
    return max(stamps)


def retimed(tmp: Path, name: str, new_stamp: Callable[[str, int, Scan], float],
            keep_log_time: bool = False) -> Path:
    """The shipped scans rewritten with stamp (and log time) ``new_stamp(topic, k, scan)``
    for the k-th scan of its topic, in the original file order; ``keep_log_time``: the
    log times stay the original ones (the recorder's clock did not step, the sensors' did),
    so the replay plays at an even pace while the stamps step."""
    out = tmp / name
    counts: dict[str, int] = {}
    with RecordingWriter(out) as w:
        for topic, scan in read_scans(SOURCE):
            k = counts[topic] = counts.get(topic, -1) + 1
            t = new_stamp(topic, k, scan)
            log_ns = int(round(scan.stamp * 1e9)) if keep_log_time else None
            w.write_scan(topic, Scan(scan.frame_id, t, scan.angle_min, scan.angle_increment, scan.time_increment,
                                     scan.scan_time, scan.range_min, scan.range_max, scan.ranges, scan.intensities),
                         log_ns)
    return out


def run_graph(recording: Path, context: Any, node_name: str, timeout: float = 60.0) -> GraphOutcome:
    """gait_graph on ``recording`` until it exits by itself, or (a recording that ends
    cleanly: the graph stays up) until the fusion flushed the end; then Ctrl-C."""
    from rclpy.executors import SingleThreadedExecutor
    listener = GaitListener(context=context, node_name=node_name)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(listener)
    from diagnostic_msgs.msg import DiagnosticArray
    diagnostics: dict[str, dict[str, str]] = {}
    listener.create_subscription(DiagnosticArray, "/diagnostics", lambda m: diagnostics.update(
        {st.name: {kv.key: kv.value for kv in st.values} for st in m.status}), 100)
    proc = subprocess.Popen([str(GAIT_GRAPH), str(TRIANGLE), "--source", f"replay:{recording}", "--grace", "3"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"}, start_new_session=True)
    assert proc.stdout is not None
    os.set_blocking(proc.stdout.fileno(), False)
    log: list[str] = []
    failed_at = finished_at = flushed_at = None
    try:
        deadline = time.monotonic() + timeout
        while proc.poll() is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
            for line in iter(proc.stdout.readline, ""):
                log.append(line)
                if failed_at is None and "source replay died" in line:
                    failed_at = time.monotonic()
                if finished_at is None and "] replay finished" in line:
                    finished_at = time.monotonic()
            if flushed_at is None and listener.final_flushes:
                flushed_at = time.monotonic()
            if finished_at is not None and listener.walk_complete():
                break
        ended = time.monotonic()
        for _ in range(20):   # what is still in flight to the listener
            executor.spin_once(timeout_sec=0.05)
        code = proc.poll()
        if code is None:
            proc.send_signal(signal.SIGINT)
            proc.wait(20)
        os.set_blocking(proc.stdout.fileno(), True)
        log.append(proc.stdout.read() or "")
        nan = float("nan")
        return GraphOutcome(code, list(listener.steps), "".join(log),
                            ended - failed_at if failed_at else nan,
                            flushed_at - finished_at if finished_at and flushed_at else nan, dict(diagnostics))
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        executor.shutdown()
        listener.destroy_node()
