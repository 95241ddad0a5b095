"""``gait_graph``: one command starts the live graph for a config file.

    gait_graph config/triangle.yaml [--source sim|emulator|serial|replay:<recording>]
               [--params extrinsics.yaml ...] [--calib] [--record DIR] [--rate R] [--run-dir DIR]
               [--dry-run]

The processes and their parameters: gait_fusion.graph.plan; when the source
and the emulators' scene start: gait_fusion.graph.readiness; running and
stopping them: gait_fusion.graph.supervisor.  With ``--record`` a replay also
waits until the recorder has subscribed every scan topic, so the session's
recording holds every scan (a live source starts as soon as the consumers are
ready, and the recorder joins its topics within its discovery period).
Output lines are prefixed with the node name; gait_graph prints every step
as the fusion releases it (gait_fusion.graph.live_output).  When a finite
source ends (a replay), the graph waits for the fusion's final update, stops
every node and exits 0.
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from pathlib import Path

from gait_fusion.graph.live_output import GraphListener
from gait_fusion.graph.plan import SOURCES, consumer_topics, load_config, plan, sensors_of
from gait_fusion.graph.readiness import start_scene_when_streaming, wait_for_subscribers
from gait_fusion.graph.supervisor import FLUSH_MARGIN, Supervisor
from lidar_driver.topic_map import parse_topic_arguments


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    """gait_graph's command line."""
    p = argparse.ArgumentParser(prog="gait_graph", description=__doc__.split("\n\n")[0])
    p.add_argument("config", type=Path, help="graph config: a ros__parameters YAML with the shared /** section "
                   "and one section per node, e.g. config/triangle.yaml")
    p.add_argument("--source", default="sim", help=f"one of {', '.join(SOURCES)}")
    p.add_argument("--params", type=Path, action="append", default=[], metavar="FILE",
                   help="extra parameter file for every node, after the config (e.g. a calibration's "
                        "extrinsics.yaml); repeatable")
    p.add_argument("--calib", action="store_true", help="also run the calibration node")
    p.add_argument("--record", type=Path, default=None, metavar="DIR",
                   help="also record every topic of the graph to this new rosbag2 (mcap) folder")
    p.add_argument("--report", type=Path, default=None, metavar="DIR",
                   help="the fusion writes the session report (steps/strides/bouts.csv, summary.json, report.html; "
                        "docs/report.md) into DIR at the end of the data and when the graph stops")
    p.add_argument("--rate", type=float, default=1.0, help="replay / simulation speed factor")
    p.add_argument("--grace", type=float, default=5.0, help="seconds between SIGINT and SIGTERM on shutdown")
    p.add_argument("--ready-timeout", type=float, default=30.0,
                   help="wait up to this many seconds for the consumers' subscriptions before starting the source")
    p.add_argument("--run-dir", type=Path, default=None,
                   help="folder for the settings file and the emulators' ptys (default: a temporary one, "
                        "removed at exit)")
    p.add_argument("--truth-logs", action="store_true",
                   help="--source emulator: each emulator logs every sample's truth to <run dir>/<s>.truth "
                        "(lidar_driver.rplidar.emulator.server.read_truth_log); use with --run-dir")
    p.add_argument("--flush-wait", type=float, default=None,
                   help="seconds the consumers get to flush after a source fails, before the graph stops "
                        f"(default: the fusion's idle_flush + {FLUSH_MARGIN})")
    p.add_argument("--dry-run", action="store_true", help="print the commands and exit")
    p.add_argument("--topic", action="append", default=[], metavar="TOPIC:=SENSOR",
                   help="with a replay: publish the recording's TOPIC as /SENSOR/scan (e.g. /hog/scan0:=hog); "
                        "repeatable; the config's topics: {<s>: TOPIC} does the same")
    return p.parse_args(list(argv))


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``gait_graph``: the process exit code."""
    opts = parse_args(list(sys.argv[1:] if args is None else args))
    try:
        if opts.run_dir is not None:
            return run_graph(opts, opts.run_dir.resolve())
        with tempfile.TemporaryDirectory(prefix="gait_graph_") as run_dir:
            return run_graph(opts, Path(run_dir))
    finally:
        # every node has stopped: a Ctrl-C now would only cut the interpreter's own exit short, which
        # restores the default handler of every signal with a Python handler (exit -2, the code a
        # caller's Ctrl-C racing the graph's own stop at the end of a replay got); ignored, not reset
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def flush_wait(opts: argparse.Namespace) -> float:
    """--flush-wait, else the config's gait_fusion idle_flush (1.0 s by default) + FLUSH_MARGIN."""
    if opts.flush_wait is not None:
        if not opts.flush_wait >= 0:
            raise ValueError(f"--flush-wait {opts.flush_wait}: must be >= 0")
        return float(opts.flush_wait)
    section = load_config(opts.config.resolve()).get("gait_fusion", {}).get("ros__parameters", {})
    return float(section.get("idle_flush", 1.0)) + FLUSH_MARGIN


def report_params(report: Path | None, run_dir: Path, source: str = "") -> list[Path]:
    """--report DIR as a parameter file for the fusion node (its report_dir; with a replay source
    its report_input, the recording), or none."""
    if report is None:
        return []
    run_dir.mkdir(parents=True, exist_ok=True)
    path = run_dir / "report_params.yaml"
    lines = ["gait_fusion:", "  ros__parameters:", f"    report_dir: {json.dumps(str(report.resolve()))}"]
    if source.startswith("replay:"):
        lines.append(f"    report_input: {json.dumps(str(Path(source[len('replay:'):]).resolve()))}")
    path.write_text("\n".join(lines) + "\n")
    return [path]


def run_graph(opts: argparse.Namespace, run_dir: Path) -> int:
    """Plan the graph in ``run_dir``, start it and supervise it until it ends."""
    try:
        specs = plan(opts.config.resolve(), opts.source, opts.calib, opts.rate, run_dir=run_dir,
                     params=[p.resolve() for p in opts.params] + report_params(opts.report, run_dir, opts.source),
                     truth_logs=opts.truth_logs,
                     record=opts.record.resolve() if opts.record else None, ready_timeout=opts.ready_timeout,
                     topics=parse_topic_arguments(opts.topic))
        wait = flush_wait(opts)
    except ValueError as exc:
        print(f"gait_graph: {exc}", file=sys.stderr)
        return 2
    if opts.dry_run:
        for s in specs:
            print(f"{s.name}: {' '.join(s.command)}")
        settings = specs[0].command[specs[0].command.index("-r") - 1]
        print(f"# {settings}:\n{Path(settings).read_text()}", end="")
        return 0
    listener = GraphListener(lambda line: sup.say("gait_graph", line))
    sup = Supervisor(specs, grace=opts.grace, flush_wait=wait, fusion_flushed=listener.watch.flushed)
    listener.start()

    def on_signal(signum: int, _frame: object) -> None:
        sup.say("gait_graph", f"{signal.Signals(signum).name}: stopping every node")
        sup.stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    def consumers_ready() -> None:
        if opts.ready_timeout <= 0:
            return
        t0 = time.monotonic()

        def consumer_died() -> bool:
            return any(p.poll() not in (None, 0) for p in sup.procs.values())

        lonely = wait_for_subscribers(consumer_topics(sensors_of(load_config(opts.config.resolve()))),
                                      opts.ready_timeout, sup.stop, consumer_died)
        if consumer_died():
            return
        if lonely:
            sup.say("gait_graph", f"no subscriber on {lonely} after {opts.ready_timeout} s; starting the source anyway")
        elif not sup.stop.is_set():
            sup.say("gait_graph", f"consumers subscribed after {time.monotonic() - t0:.1f} s; starting the source")

    try:
        try:
            sup.start(consumers_ready)
        except RuntimeError as exc:
            sup.say("gait_graph", str(exc))
            sup.shutdown()
            return 1
        if sup.scene_clocks:
            threading.Thread(target=start_scene_when_streaming, daemon=True, name="scene-start",
                             args=(sup, sensors_of(load_config(opts.config.resolve())))).start()
        return sup.watch()
    finally:
        listener.stop()


if __name__ == "__main__":
    sys.exit(main())
