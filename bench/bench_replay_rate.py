"""Loss per hop of the live graph at several replay rates, counted, not guessed.

    python bench/bench_replay_rate.py [--rates 1 2 5 10] [--recording data/sim/triangle_normal]
        [--config config/triangle.yaml] [--no-sim-time] [--repeat N]

For each rate: ``gait_graph <config with use_sim_time: true> --source
replay:<recording> --rate R``, with an in-process /diagnostics listener.  At
the end of data it prints, per sensor and hop, what the previous hop sent and
what arrived:

    recording scans -> detector scans_received (+ scans_missing from the stamps)
    offline legs    -> detector legs_published  (the same detector core on every scan)
    legs published  -> fusion received_observations_<s>

and the steps; per run the fraction of the lossless leg count that reached the
fusion, and its ratio to the first run's (the baseline, same invocation).  The offline counts are the truth of a lossless graph: the
detector is deterministic given the scans in order.  Also prints the machine's
load average, since the bound depends on it.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
from live_graph import GraphProcess, ensure_domain  # noqa: E402


def offline_counts(recording: Path, config: Path) -> tuple[Counter, Counter, dict]:
    """Scans per sensor in the recording and legs the detectors publish for them (lossless)."""
    from gait_fusion.offline.pipeline import detect_all, detectors_for
    from leg_detector.shared.config import SharedConfig, load_yaml_params
    from lidar_driver.recording import read_scans

    shared = SharedConfig.from_params(load_yaml_params([config], "gait_fusion"))
    scans = [s for _, s in read_scans(recording)]
    obs = detect_all(scans, detectors_for(shared), with_unknown=True)[0]
    ends = {f: (min(s.stamp for s in scans if s.frame_id == f), max(s.stamp for s in scans if s.frame_id == f))
            for f in {s.frame_id for s in scans}}
    return Counter(s.frame_id for s in scans), Counter(o.sensor for o in obs), ends


class DiagnosticsListener:
    """The latest key/value set of every /diagnostics status name."""

    def __init__(self) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.latest: dict[str, dict[str, str]] = {}
        self.context = Context()
        rclpy.init(context=self.context, domain_id=int(os.environ["ROS_DOMAIN_ID"]))
        self.node = rclpy.create_node("bench_replay_rate", context=self.context)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on, 100)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _on(self, msg) -> None:
        for st in msg.status:
            self.latest[st.name] = {kv.key: kv.value for kv in st.values}

    def _spin(self) -> None:
        while self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.1)
            except Exception:  # noqa: BLE001 - shutting down
                return

    def close(self) -> None:
        import rclpy
        rclpy.try_shutdown(context=self.context)
        self.thread.join(timeout=2.0)


def run_once(config: Path, recording: Path, rate: float, log: Path, timeout: float) -> tuple[dict, str]:
    listener = DiagnosticsListener()
    graph = GraphProcess(config, f"replay:{recording}", ["--rate", str(rate)], log=log)
    try:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and graph.failure() is None:
            if any("end of data" in ln for ln in graph.lines):
                break
            time.sleep(0.1)
        time.sleep(1.5)  # one more round of the detectors' 1 s counters
    finally:
        graph.stop()
        listener.close()
    return listener.latest, "\n".join(graph.lines)


def _ends(d: dict, true_ends: tuple[float, float], n: int) -> str:
    """Scans lost before the first and after the last received one (stamp gaps the
    missing count cannot see), from the first/last stamps and the recording's."""
    try:
        first, last = float(d["first_stamp"]), float(d["last_stamp"])
    except (KeyError, ValueError):
        return "?"
    period = (true_ends[1] - true_ends[0]) / max(1, n - 1)
    return f"{round((first - true_ends[0]) / period)}/{round((true_ends[1] - last) / period)}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rates", type=float, nargs="+", default=[1.0, 2.0, 5.0, 10.0])
    ap.add_argument("--recording", type=Path, default=ROOT / "data" / "sim" / "triangle_normal")
    ap.add_argument("--config", type=Path, default=ROOT / "config" / "triangle.yaml")
    ap.add_argument("--no-sim-time", action="store_true")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--timeout", type=float, default=60.0)
    a = ap.parse_args()
    ensure_domain()
    scans, legs, ends = offline_counts(a.recording, a.config)
    sensors = sorted(scans)
    tmp = Path(tempfile.mkdtemp(prefix="bench_replay_rate_"))
    cfg = yaml.safe_load(a.config.read_text())
    cfg["/**"]["ros__parameters"]["use_sim_time"] = not a.no_sim_time
    config = tmp / "config.yaml"
    config.write_text(yaml.safe_dump(cfg))
    print(f"recording {a.recording}: scans {dict(scans)}, offline legs {dict(legs)} (total {sum(legs.values())})")
    print(f"use_sim_time {not a.no_sim_time}; logs in {tmp}")
    print("rate  load1  sensor  scans rx/sent  missing  legs pub/offline  fusion rx/pub  detect ms/scan  max batch  steps  lost at start/end  fusion off_timeline")
    baseline: float | None = None
    for rate in a.rates:
        for k in range(a.repeat):
            load = os.getloadavg()[0]
            diag, log = run_once(config, a.recording, rate, tmp / f"graph_{rate:g}_{k}.log", a.timeout)
            fusion = diag.get("gait_fusion: latency", {})
            total = [0, 0, 0]
            for s in sensors:
                d = diag.get(f"{s}_legs: counters", {})
                rx, pub = int(d.get("scans_received", -1)), int(d.get("legs_published", -1))
                frx = int(fusion.get(f"received_observations_{s}", -1))
                total = [total[0] + rx, total[1] + pub, total[2] + frx]
                ms = 1e3 * float(d.get("detect_mean_s", "nan"))
                print(f"{rate:4g}  {load:5.1f}  {s:6s}  {rx:4d}/{scans[s]:<4d}    {d.get('scans_missing', '?'):>5}"
                      f"    {pub:4d}/{legs[s]:<4d}        {frx:4d}/{pub:<4d}     {ms:6.2f}          {d.get('max_batch', '?'):>4}"
                      f"       {fusion.get('steps', '?'):>2}     {_ends(d, ends[s], scans[s])}"
                      f"       {fusion.get(f'off_timeline_{s}', '-')}")
            delivered = total[2] / sum(legs.values())
            baseline = delivered if baseline is None else baseline
            print(f"{rate:4g}  {load:5.1f}  all     {total[0]:4d}/{sum(scans.values()):<4d}             "
                  f"{total[1]:4d}/{sum(legs.values()):<4d}        {total[2]:4d}/{total[1]:<4d}     "
                  f"delivered {delivered:.3f} of the lossless count, ratio {delivered / baseline:.3f} "
                  f"to the first run ({a.rates[0]:g}x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
