"""Helpers of the end-to-end tests: run the live graph (gait_graph) with an
outside subscriber (tools/example_subscriber.py, its own process) and an
in-process listener that tells when the fusion has flushed the end of the
data; compare step lists."""
from __future__ import annotations

import json
import math
import os
import random
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]

from example_subscriber import GaitListener  # noqa: E402
from live_graph import GraphProcess  # noqa: E402

SHIPPED = ROOT / "data" / "sim" / "triangle_normal"
TRIANGLE = ROOT / "config" / "triangle.yaml"


def triangle_config(out: Path, sim_time: bool, fusion: dict[str, Any] | None = None) -> Path:
    """config/triangle.yaml written to ``out`` with use_sim_time for every node and the
    gait_fusion_node parameters ``fusion``."""
    return layout_config("triangle", out, sim_time, fusion)


def layout_config(layout: str, out: Path, sim_time: bool, fusion: dict[str, Any] | None = None) -> Path:
    """config/<layout>.yaml written to ``out`` with use_sim_time for every node and the
    gait_fusion_node parameters ``fusion``."""
    import yaml
    config = yaml.safe_load((ROOT / "config" / f"{layout}.yaml").read_text())
    config["/**"]["ros__parameters"]["use_sim_time"] = sim_time
    if fusion:
        config.setdefault("gait_fusion", {}).setdefault("ros__parameters", {}).update(fusion)
    out.write_text(yaml.safe_dump(config))
    return out


def fresh_domain() -> int:
    """A domain for one module's graph runs, with the parity of this xdist worker as
    conftest.py gives it, so the two workers never share one."""
    worker = int(os.environ.get("PYTEST_XDIST_WORKER", "gw0").lstrip("gw") or 0) % 2
    return 1 + 2 * random.randint(0, 114) + worker


@dataclass
class Run:
    """What an outside subscriber received from one live graph run."""

    report: dict[str, Any]
    graph_log: str
    listener_steps: list[dict[str, Any]] = field(default_factory=list)
    wall_s: float = 0.0

    @property
    def steps(self) -> list[dict[str, Any]]:
        return self.report["steps"]


class JsonLines:
    """The JSON lines of a child's stdout, read by a thread."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.proc, self.items = proc, []
        self.cond = threading.Condition()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            if line.startswith("{"):
                with self.cond:
                    self.items.append(json.loads(line))
                    self.cond.notify_all()

    def count(self, key: str) -> int:
        return sum(key in i for i in self.items)

    def wait(self, key: str, n: int, timeout: float) -> dict[str, Any]:
        with self.cond:
            if not self.cond.wait_for(lambda: self.count(key) >= n, timeout):
                raise AssertionError(f"{self.proc.args}: {self.count(key)} {key!r} lines, wanted {n}")
            return [i for i in self.items if key in i][n - 1]


def run_live(config: Path, source: str, extra: Sequence[str], log: Path, timeout: float = 60.0,
             record_dir: Path | None = None, min_steps: int = 0, source_ends: bool = True) -> Run:
    """One live run: example subscriber (own process) + gait_graph [--record]; until
    the source finished (``source_ends``; a simulator or emulator keeps running
    after its walk) and the fusion flushed (or ``min_steps`` for an endless
    source), then Ctrl-C to everything.  Raises with the graph's log on failure."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    t0 = time.monotonic()
    sub = subprocess.Popen([sys.executable, str(ROOT / "tools" / "example_subscriber.py"), "--json"],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if record_dir is not None:
        extra = [*extra, "--record", str(record_dir)]
    context = Context()
    rclpy.init(context=context, domain_id=int(os.environ["ROS_DOMAIN_ID"]))
    listener = GaitListener(context=context, node_name="e2e_listener")
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(listener)
    graph = None
    try:
        lines = JsonLines(sub)
        lines.wait("ready", 1, 30.0)
        graph = GraphProcess(config, source, extra, log=log)
        deadline = time.monotonic() + timeout
        while True:
            executor.spin_once(timeout_sec=0.05)
            if (why := graph.failure()) is not None:
                raise AssertionError(f"graph failed: {why}\n{graph.tail()}")
            done = listener.walk_complete() and (graph.finished or not source_ends) if not min_steps else \
                len(listener.steps) >= min_steps
            if done:
                break
            if time.monotonic() > deadline:
                raise AssertionError(f"no complete walk in {timeout} s ({len(listener.steps)} steps)\n{graph.tail()}")
        lines.wait("step", len(listener.steps), 10.0)  # the outside subscriber has them all too
        code = graph.stop()
        assert code == 0, f"gait_graph exit code {code}\n{graph.tail()}"
        graph = None
        sub.send_signal(signal.SIGINT)
        report = lines.wait("report", 1, 20.0)["report"]
        sub.wait(10)
        return Run(report, log.read_text(), list(listener.steps), time.monotonic() - t0)
    finally:
        if graph is not None:
            graph.stop()
        if sub.poll() is None:
            sub.kill()
            sub.wait()
        executor.shutdown()
        listener.destroy_node()
        rclpy.try_shutdown(context=context)


def finite(v: Any) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v)


def pair_steps(a: Sequence[dict[str, Any]], b: Sequence[dict[str, Any]], max_dt: float) -> list[tuple[dict, dict]]:
    """One-to-one pairs (same side, contact times within max_dt), in a's order."""
    used: set[int] = set()
    out = []
    for s in a:
        cands = [(abs(float(s["t"]) - float(o["t"])), j) for j, o in enumerate(b)
                 if o["side"] == s["side"] and j not in used]
        if cands and min(cands)[0] <= max_dt:
            j = min(cands)[1]
            used.add(j)
            out.append((s, b[j]))
    return out


MATCH_DISTANCE = 0.65 / 4


def pair_by_position(true: Sequence[dict[str, Any]], steps: Sequence[dict[str, Any]],
                     max_distance: float = MATCH_DISTANCE) -> list[tuple[dict, dict]]:
    """One-to-one (true, detected) pairs: same side, nearest contact position within
    ``max_distance`` (default a quarter of a step length: unambiguous); in ``true``'s order."""
    used: set[int] = set()
    pairs = []
    for t in true:
        cands = [(math.hypot(s["x"] - t["x"], s["y"] - t["y"]), j) for j, s in enumerate(steps)
                 if s["side"] == t["side"] and j not in used]
        if cands and min(cands)[0] <= max_distance:
            used.add(min(cands)[1])
            pairs.append((t, steps[min(cands)[1]]))
    return pairs
