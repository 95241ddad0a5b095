"""A replay of a damaged recording in the live graph (real processes, real DDS):
the replay publishes every intact scan and exits 1; gait_graph keeps the
consumers up for the fusion's final flush, then stops and exits non-zero
naming the source and the damage.  Every step before the damage is
delivered, checked against the simulator truth."""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
sys.path.insert(0, str(ROOT / "test"))

from e2e_support import SHIPPED, TRIANGLE, pair_steps  # noqa: E402
from example_subscriber import GaitListener  # noqa: E402
from live_graph import GAIT_GRAPH  # noqa: E402
from lidar_driver.recording import RecordingDamaged, read_scans  # noqa: E402
from lidar_driver.sim_truth import GroundTruth  # noqa: E402

KEEP = 0.6          # fraction of the recording's bytes kept
MATCH_DT = 0.15     # a quarter of a step time (0.54 s): pairs contacts unambiguously (as test_e2e_replay)
SETTLE = 0.7        # s: a contact is a speed minimum; it is certain once the stance after it (~0.65 s
                    # of a 1.08 s stride at 60 % stance) is in the data, so contacts this long before
                    # the damage must all be found


def _truncated(tmp: Path) -> tuple[Path, float]:
    """The shipped recording cut at KEEP of its bytes; (file, last readable scan stamp)."""
    src = next(SHIPPED.glob("*.mcap"))
    data = src.read_bytes()
    cut = tmp / "cut.mcap"
    cut.write_bytes(data[:int(len(data) * KEEP)])
    stamps = []
    with pytest.raises(RecordingDamaged):
        for _, scan in read_scans(cut):
            stamps.append(scan.stamp)
    return cut, max(stamps)


def _run(cut: Path, context: Any, log: list[str]) -> tuple[int, list[dict], float]:
    """gait_graph on the cut recording until it exits by itself; (code, steps, seconds from
    the replay's failure line to the graph's exit)."""
    from rclpy.executors import SingleThreadedExecutor
    listener = GaitListener(context=context, node_name="damage_listener")
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(listener)
    proc = subprocess.Popen([str(GAIT_GRAPH), str(TRIANGLE), "--source", f"replay:{cut}", "--grace", "3"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"}, start_new_session=True)
    os.set_blocking(proc.stdout.fileno(), False)
    failed_at = None
    try:
        deadline = time.monotonic() + 60.0
        while proc.poll() is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
            for line in iter(proc.stdout.readline, ""):
                log.append(line)
                if failed_at is None and "source replay died" in line:
                    failed_at = time.monotonic()
        ended = time.monotonic()
        for _ in range(20):   # what is still in flight to the listener
            executor.spin_once(timeout_sec=0.05)
        if proc.poll() is None:
            proc.kill()
            raise AssertionError("gait_graph did not stop by itself\n" + "".join(log[-40:]))
        log.append(proc.stdout.read() or "")
        return proc.returncode, list(listener.steps), ended - (failed_at or ended)
    finally:
        executor.shutdown()
        listener.destroy_node()


def test_damaged_replay_lets_the_fusion_flush_and_reports_the_damage(tmp_path: Path, ros_context: Any) -> None:
    cut, t_last = _truncated(tmp_path)
    log: list[str] = []
    code, steps, drain = _run(cut, ros_context, log)
    text = "".join(log)
    assert code != 0, text[-3000:]
    # the graph names the source and the reason, and waited for the flush before stopping
    assert "source replay died with exit code 1" in text and "damaged" in text, text[-3000:]
    assert "stopping the graph after the flush" in text, text[-3000:]
    print(f"\nlast intact scan at +{t_last - 1.7e9:.2f} s; {len(steps)} steps; failure to exit {drain:.2f} s")
    truth = [c for c in GroundTruth.load(SHIPPED).contacts if c["t"] <= t_last - SETTLE]
    assert len(truth) >= 3
    got = pair_steps(truth, steps, MATCH_DT)
    # the gait-initiation contact is found in some live runs only (test_e2e_replay): at most that one missing
    missing = [c for c in truth if all(c is not a for a, _ in got)]
    assert len(missing) <= 1 and all(m is truth[0] for m in missing), (missing, steps)
    assert all(s["t"] <= t_last + MATCH_DT for s in steps), steps   # nothing invented past the damage
