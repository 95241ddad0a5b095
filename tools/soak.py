#!/usr/bin/env python3
"""Soak and scale: N simulated sensors at 10 Hz through N detectors and one fusion
for a long time; memory (VmRSS) and CPU of every node sampled, scans counted.

    python tools/soak.py [--sensors 8] [--duration 3600] [--period 5] [--json]

The simulator has the paper's three sensors per process, so ceil(N/3) sim_lidar
processes run, the k-th naming its lidarJ s<3k+J> (``sensor_names``: topic and
frame id), all with the config's seed and on one scene clock (``start_time``), so
sensor ``s<i>`` sees what ``lidarJ`` sees at the same time and takes its
extrinsics: the fusion gets consistent duplicate observations.  (Remapped by topic only, the scans
would keep the frame ids lidar1-3, and the fusion would take s4-s8 for lidar1-3 with a walk
a few seconds out of phase.)  Scans published = scans counted on
``/<s>/scan`` by this tool's own subscriber (best effort too: a lower bound);
scans processed = the detector's own ``scans_detected`` (its ``<node>: counters``
on /diagnostics, read once its backlog is drained at the end); dropped = what
the detector lost by its own stamp sequence: scans this tool saw before the
detector's first or after its last received stamp, plus its ``scans_missing``
(gaps between) and ``scans_dropped`` (full backlog).

Prints per node: RSS first/last/peak, growth (last minus the first sample after
``--warmup`` s), CPU seconds and mean load; per sensor: scans published,
processed, dropped.  Also the :class:`GraphRun` harness used by the reliability
tests: run the processes of ``gait_graph``'s plan, each with a pipe on stdin
(emulator faults), its own log, and /proc sampling.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import random
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
from measure_graph import sample as proc_sample  # noqa: E402  (one /proc reader for both tools)

TRIANGLE = ROOT / "config" / "triangle.yaml"


# ------------------------------------------------------------------ processes

@dataclass
class NodeTrace:
    name: str
    t: list[float] = field(default_factory=list)
    cpu_s: list[float] = field(default_factory=list)
    rss_mb: list[float] = field(default_factory=list)

    def growth_mb(self, after: float) -> float:
        """RSS at the end minus RSS at the first sample ``after`` s after the node's first one."""
        base = next((r for t, r in zip(self.t, self.rss_mb) if t >= self.t[0] + after), self.rss_mb[0])
        return self.rss_mb[-1] - base

    def cpu_load(self) -> float:
        """Mean CPU share (1.0 = one core) over the sampled span."""
        span = self.t[-1] - self.t[0]
        return (self.cpu_s[-1] - self.cpu_s[0]) / span if span > 0 else math.nan


class GraphRun:
    """Child processes (NodeSpecs of ``gait_graph.plan``, or any commands), each with
    stdin a pipe, stdout+stderr to ``<log_dir>/<name>.log``; sampled from /proc."""

    def __init__(self, log_dir: Path, env: dict[str, str] | None = None) -> None:
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.env = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
        self.procs: dict[str, subprocess.Popen] = {}
        self.traces: dict[str, NodeTrace] = {}
        self.t0 = time.monotonic()
        self._stop = threading.Event()
        self._sampler: threading.Thread | None = None

    def start(self, name: str, command: Sequence[str], prefix: Sequence[str] = ()) -> subprocess.Popen:
        log = open(self.log_dir / f"{name}.log", "w", encoding="utf-8")
        proc = subprocess.Popen([*prefix, *command], stdin=subprocess.PIPE, stdout=log, stderr=subprocess.STDOUT,
                                env=self.env, text=True, start_new_session=True)
        log.close()
        self.procs[name] = proc
        self.traces[name] = NodeTrace(name)
        return proc

    def log(self, name: str) -> str:
        return (self.log_dir / f"{name}.log").read_text(errors="replace")

    def tell(self, name: str, line: str) -> None:
        """One line on a child's stdin (the emulator's fault commands)."""
        stdin = self.procs[name].stdin
        assert stdin is not None
        stdin.write(line.rstrip("\n") + "\n")
        stdin.flush()

    def dead(self) -> dict[str, int]:
        return {n: p.returncode for n, p in self.procs.items() if p.poll() is not None}

    def pid(self, name: str) -> int:
        """The node's own pid (a ``prefix`` such as ``ip netns exec`` execs, keeping it)."""
        return self.procs[name].pid

    def sample_once(self) -> None:
        now = time.monotonic() - self.t0
        for name, proc in self.procs.items():
            got = proc_sample(proc.pid) if proc.poll() is None else None
            if got is not None:
                tr = self.traces[name]
                tr.t.append(now)
                tr.cpu_s.append(got[0])
                tr.rss_mb.append(got[1])

    def sample_every(self, period: float) -> None:
        def loop() -> None:
            while not self._stop.wait(period):
                self.sample_once()
        self.sample_once()
        self._sampler = threading.Thread(target=loop, daemon=True)
        self._sampler.start()

    def stop(self, names: Sequence[str] | None = None, grace: float = 5.0) -> dict[str, int]:
        """SIGINT, then SIGKILL after ``grace``; exit codes."""
        self._stop.set()
        chosen = list(names) if names is not None else list(self.procs)
        for n in chosen:
            if self.procs[n].poll() is None:
                self.procs[n].send_signal(signal.SIGINT)
        codes = {}
        for n in chosen:
            try:
                codes[n] = self.procs[n].wait(grace)
            except subprocess.TimeoutExpired:
                os.killpg(self.procs[n].pid, signal.SIGKILL)
                codes[n] = self.procs[n].wait()
        return codes


def fresh_domain() -> int:
    """A domain with the parity of this xdist worker (conftest.py's scheme)."""
    worker = int(os.environ.get("PYTEST_XDIST_WORKER", "gw0").lstrip("gw") or 0) % 2
    return 1 + 2 * random.randint(0, 114) + worker


# ------------------------------------------------------------------ soak graph

def sensor_names(n: int) -> list[str]:
    return [f"lidar{i + 1}" if i < 3 else f"s{i + 1}" for i in range(n)]


def soak_config(n: int, run_dir: Path, base: Path = TRIANGLE) -> Path:
    """config/triangle.yaml widened to n sensors (s<i> copies lidar<(i-1)%3+1>)."""
    cfg = yaml.safe_load(base.read_text())
    shared = cfg["/**"]["ros__parameters"]
    names = sensor_names(n)
    ext = shared["extrinsics"]
    shared["sensors"] = names
    shared["extrinsics"] = {s: list(ext[f"lidar{i % 3 + 1}"]) for i, s in enumerate(names)}  # no YAML aliases (rcl rejects them)
    for i, s in enumerate(names):
        cfg[f"{s}_legs"] = {"ros__parameters": {"sensor": s}}
    run_dir.mkdir(parents=True, exist_ok=True)
    path = run_dir / "soak.yaml"
    path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    return path


def lib_exe(package: str, name: str) -> str:
    return str(ROOT / "install" / package / "lib" / package / name)


SIM_LEAD = 5.0
"""s from starting the simulators to their shared scene start (their start-up)"""


def soak_commands(n: int, config: Path, start_time: float = 0.0) -> dict[str, list[str]]:
    """Detectors and the fusion, then ceil(n/3) simulators named as the sensors,
    their scene starting at ``start_time`` (unix s)."""
    names = sensor_names(n)
    files = ["--params-file", str(config)]
    cmds = {f"{s}_legs": [lib_exe("leg_detector", "leg_detector_node"), "--ros-args", *files,
                          "-r", f"__node:={s}_legs"] for s in names}
    cmds["gait_fusion"] = [lib_exe("gait_fusion", "gait_fusion_node"), "--ros-args", *files,
                           "-r", "__node:=gait_fusion"]
    for k in range(math.ceil(n / 3)):
        named = [names[i] if i < n else f"unused{i + 1}" for i in range(3 * k, 3 * k + 3)]
        cmds[f"sim_lidar_{k}"] = [lib_exe("lidar_driver", "sim_lidar"), "--ros-args", *files,
                                  "-p", f"sensor_names:=[{', '.join(named)}]",
                                  "-p", f"start_time:={start_time:.6f}", "-r", f"__node:=sim_lidar_{k}"]
    return cmds


SCAN_PERIOD = 0.1
"""s per turn of the simulated sensors (10 Hz)"""


def _ns(header: Any) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


class ScanCounter:
    """Counts /<s>/scan (published, seen best effort) and keeps each detector's
    latest ``<s>_legs: counters`` from /diagnostics (what it received and detected)."""

    def __init__(self, sensors: Sequence[str], domain: int) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import qos_profile_sensor_data
        from sensor_msgs.msg import LaserScan

        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("soak_counter", context=self.context)
        self.scans: dict[str, set[int]] = {s: set() for s in sensors}
        self.detector: dict[str, dict[str, float]] = {}
        self._names = {f"{s}_legs: counters": s for s in sensors}
        self._lock = threading.Lock()  # the spin thread adds while counts() reads
        for s in sensors:
            self.node.create_subscription(LaserScan, f"/{s}/scan",
                                          lambda m, s=s: self._add(self.scans[s], m.header), qos_profile_sensor_data)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._diagnostics, 100)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _diagnostics(self, msg: Any) -> None:
        for st in msg.status:
            if (sensor := self._names.get(st.name)) is not None:
                with self._lock:
                    self.detector[sensor] = {kv.key: float(kv.value) for kv in st.values
                                             if kv.key.startswith("scans_") or kv.key.endswith("_stamp")}

    def drained(self) -> bool:
        """Every detector reported, and has detected every scan it received."""
        with self._lock:
            return len(self.detector) == len(self._names) and all(
                c.get("scans_detected", -1) + c.get("scans_dropped", 0) >= c.get("scans_received", 0)
                for c in self.detector.values())

    def counts(self, sensor: str, margin_s: float = 2.0) -> dict[str, int]:
        """published: scans this tool saw on the topic; processed: the detector's
        scans_detected; dropped: what the detector lost by its own stamp sequence:
        scans this tool saw before its first or after its last received stamp (``margin_s``
        trimmed at both ends, where publishers are still matching or stopping), its full
        backlog (``backlog_dropped``), and the gaps between (``missing``) beyond those in
        the stream this tool saw (the simulator's loop skips a turn of some sensors at
        each pass boundary: no sensor lost those)."""
        from leg_detector.ros.scan_counts import ScanCounts

        with self._lock:
            seen = sorted(self.scans[sensor])
            c = dict(self.detector.get(sensor, {}))
        first, last = c.get("first_stamp", math.nan) * 1e9, c.get("last_stamp", math.nan) * 1e9
        if not (seen and math.isfinite(first) and math.isfinite(last)):
            return {"published": len(seen), "processed": 0, "dropped": len(seen), "missing": 0, "backlog_dropped": 0}
        own = ScanCounts()
        for t in seen:
            own.scan(t * 1e-9, SCAN_PERIOD)
        # the start gets twice the margin: a publisher and a subscription can take up to ~3 s to
        # match on a loaded machine (2.5 s seen on a fresh clone)
        lo, hi, eps = seen[0] + 2 * margin_s * 1e9, seen[-1] - margin_s * 1e9, 1e6  # eps: float-second stamps
        outside = sum(1 for t in seen if lo <= t <= hi and (t < first - eps or t > last + eps))
        missing, backlog = int(c.get("scans_missing", 0)), int(c.get("scans_dropped", 0))
        return {"published": len(seen), "processed": int(c.get("scans_detected", 0)),
                "dropped": outside + backlog + max(0, missing - own.missing), "missing": missing,
                "backlog_dropped": backlog}

    def _add(self, stamps: set[int], header: Any) -> None:
        with self._lock:
            stamps.add(_ns(header))

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except Exception:  # shutdown of the context ends the spin
            pass

    def close(self) -> None:
        import rclpy
        rclpy.try_shutdown(context=self.context)   # wakes the spinning thread
        self._thread.join(timeout=5.0)
        self.executor.shutdown()
        self.node.destroy_node()


@dataclass
class SoakReport:
    sensors: int
    duration_s: float
    nodes: dict[str, dict[str, float]]
    scans: dict[str, dict[str, int]]
    died: dict[str, int]
    fusion: dict[str, int] = field(default_factory=dict)
    """what the fusion's log says (``fusion_health``)"""

    def table(self) -> str:
        lines = [f"soak: {self.sensors} sensors, {self.duration_s:.0f} s",
                 f"{'node':<14} {'rss0 MB':>8} {'rss MB':>8} {'peak MB':>8} {'growth MB':>10} {'cpu s':>7} {'load %':>7}"]
        for n, v in self.nodes.items():
            lines.append(f"{n:<14} {v['rss_first_mb']:8.1f} {v['rss_last_mb']:8.1f} {v['rss_peak_mb']:8.1f} "
                         f"{v['growth_mb']:10.2f} {v['cpu_s']:7.1f} {100 * v['cpu_load']:7.1f}")
        lines.append(f"{'sensor':<8} {'published':>10} {'processed':>10} {'dropped':>8} {'missing':>8} "
                     f"{'backlog':>8}")
        for s, c in self.scans.items():
            lines.append(f"{s:<8} {c['published']:10d} {c['processed']:10d} {c['dropped']:8d} "
                         f"{c['missing']:8d} {c['backlog_dropped']:8d}")
        if self.fusion:
            lines.append("fusion log: " + ", ".join(f"{k} {v}" for k, v in self.fusion.items()))
        if self.died:
            lines.append(f"DIED: {self.died}")
        return "\n".join(lines)


def fusion_health(log: str) -> dict[str, int]:
    """Counts in the fusion's log: warnings, errors, clock steps named, time line
    switches, tracebacks, final flushes (one per simulated walk: the data stop
    between passes) and the steps released by the last of them."""
    lines = log.splitlines()
    flushes = [ln for ln in lines if "end of data: final update" in ln]
    last = re.search(r"observations \(.*\), (\d+) steps", flushes[-1]) if flushes else None
    return {"warnings": sum("[WARN]" in ln for ln in lines), "errors": sum("[ERROR]" in ln for ln in lines),
            "clock_steps": sum("clock step" in ln for ln in lines),
            "switches": sum("time line switched" in ln for ln in lines),
            "tracebacks": sum(ln.startswith("Traceback") for ln in lines),
            "walks": len(flushes), "steps": int(last.group(1)) if last else 0}


def soak(n: int = 8, duration: float = 3600.0, period: float = 5.0, warmup: float = 10.0,
         log_dir: Path | None = None) -> SoakReport:
    domain = int(os.environ.get("ROS_DOMAIN_ID") or fresh_domain())
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    run_dir = Path(log_dir or tempfile.mkdtemp(prefix="soak_"))
    config = soak_config(n, run_dir)
    names = sensor_names(n)
    graph = GraphRun(run_dir)
    counter = ScanCounter(names, domain)
    cmds = soak_commands(n, config)
    try:
        for name, cmd in cmds.items():
            if not name.startswith("sim_lidar"):
                graph.start(name, cmd)
        wait_subscribed(counter, names, 60.0, graph)
        for name, cmd in soak_commands(n, config, time.time() + SIM_LEAD).items():
            if name.startswith("sim_lidar"):
                graph.start(name, cmd)
        graph.sample_every(period)
        end = time.monotonic() + duration
        while time.monotonic() < end and not graph.dead():
            time.sleep(min(1.0, max(0.0, end - time.monotonic())))
        graph.sample_once()
        died = graph.dead()
        sims = [k for k in cmds if k.startswith("sim_lidar")]
        graph.stop(sims)
        drain_until = time.monotonic() + 15.0  # backlogs detected, then one more /diagnostics period
        while not counter.drained() and time.monotonic() < drain_until:
            time.sleep(0.2)
        time.sleep(1.5)
        nodes = {}
        for name, tr in graph.traces.items():
            if not tr.t:
                continue
            nodes[name] = {"rss_first_mb": tr.rss_mb[0], "rss_last_mb": tr.rss_mb[-1],
                           "rss_peak_mb": max(tr.rss_mb), "growth_mb": tr.growth_mb(warmup),
                           "cpu_s": tr.cpu_s[-1], "cpu_load": tr.cpu_load()}
        scans = {s: counter.counts(s) for s in names}
        return SoakReport(n, duration, nodes, scans, died, fusion_health(graph.log("gait_fusion")))
    finally:
        graph.stop()
        counter.close()


def wait_subscribed(counter: ScanCounter, sensors: Sequence[str], timeout: float, graph: GraphRun) -> None:
    """Until every detector subscribes its scan and the fusion every leg topic."""
    deadline = time.monotonic() + timeout
    topics = [f"/{s}/scan" for s in sensors] + [f"/{s}/legs/left" for s in sensors]
    while time.monotonic() < deadline:
        if not all(counter.node.count_publishers(f"/{s}/legs/left") for s in sensors):
            time.sleep(0.1)
            continue
        # the counter's own scan subscription counts too: a detector makes it 2
        if all(counter.node.count_subscribers(t) >= (2 if t.endswith("/scan") else 1) for t in topics):
            return
        if died := graph.dead():
            raise RuntimeError(f"nodes died during start-up: {died}; see {graph.log_dir}")
        time.sleep(0.1)
    raise RuntimeError(f"consumers not subscribed after {timeout} s")


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sensors", type=int, default=8)
    ap.add_argument("--duration", type=float, default=3600.0, help="s of soak (after start-up)")
    ap.add_argument("--period", type=float, default=5.0, help="s between /proc samples")
    ap.add_argument("--warmup", type=float, default=10.0, help="growth is measured from this time on (s)")
    ap.add_argument("--log-dir", type=Path, default=None)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if args.sensors < 1:
        ap.error("--sensors must be >= 1")
    report = soak(args.sensors, args.duration, args.period, args.warmup, args.log_dir)
    print(json.dumps(report.__dict__, indent=1) if args.json else report.table())
    return 1 if report.died else 0


if __name__ == "__main__":
    sys.exit(main())
