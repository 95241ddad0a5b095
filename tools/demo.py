"""make demo: the full live graph on the shipped recording, watched from outside.

    python tools/demo.py [--config config/triangle.yaml] [--recording data/sim/triangle_normal]
                         [--rate 1.0] [--timeout 60] [--report report]

gait_graph starts a leg detector per sensor and the fusion (each its own
process), then replays the recording into them.  This script subscribes to the
gait topics as any outside client would (tools/example_subscriber.py), prints
every step as it is published, waits for the fusion's end-of-data flush, stops
the graph with Ctrl-C, then prints the gait summary beside the simulator's
truth (truth.json) and writes the session report into <report>: steps.csv,
strides.csv, bouts.csv, summary.json, report.html (+ walk.png, timeline.png;
docs/report.md), gait.png and graph.log; its last line is the report's path.  Exit code 1, with the reason and the graph's last lines, if the
graph fails or the walk does not complete in time.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from example_subscriber import GaitListener  # noqa: E402
from live_graph import ROOT, GraphProcess, ensure_domain  # noqa: E402

SHIPPED = ROOT / "data" / "sim" / "triangle_normal"
CONFIG = ROOT / "config" / "triangle.yaml"
SIDES = ("left", "right")


def steps_from_dicts(rows: Sequence[dict[str, Any]]) -> list[Any]:
    from gait_fusion.core.gait_parameters import FIELDS, INT_FIELDS, StepParameters
    return [StepParameters(str(r["side"]), *(int(float(r.get(k, 0))) if k in INT_FIELDS else float(r.get(k, math.nan))
                                             for k in FIELDS[1:])) for r in rows]


def truth_steps(truth: Any) -> list[Any]:
    """Every true contact as a step (the first contact has no step length: NaN), GAITRite values of truth.json."""
    by_t = {round(s["t"], 9): s for s in truth.steps}
    rows = []
    for c in truth.contacts:
        s = by_t.get(round(c["t"], 9), {})
        rows.append({**{k: s.get(k, math.nan) for k in ("step_length", "stride_length", "step_time",
                                                        "stride_time", "step_width")},
                     "side": c["side"], "t": c["t"], "x": c["x"], "y": c["y"]})
    return steps_from_dicts(rows)


def summaries(steps: Sequence[Any]) -> dict[str, Any]:
    from gait_fusion.core.gait_parameters import summarise
    return {"left": summarise(steps, "left"), "right": summarise(steps, "right"), "both": summarise(steps)}


ROWS = (("steps", "steps", "{:.0f}"), ("mean step length (m)", "mean_step_length", "{:.3f}"),
        ("mean stride length (m)", "mean_stride_length", "{:.3f}"), ("cadence (steps/min)", "cadence", "{:.1f}"),
        ("speed (m/s)", "speed", "{:.3f}"), ("walking distance (m)", "walking_distance", "{:.3f}"))


def summary_table(live: dict[str, Any], truth: dict[str, Any] | None) -> str:
    cols = [(side, "live", live[side]) for side in ("left", "right", "both")]
    if truth:
        cols = [c for side in ("left", "right", "both") for c in ((side, "live", live[side]), (side, "truth", truth[side]))]
    head = f"{'':24s}" + "".join(f"{f'{side} {kind}':>13s}" for side, kind, _ in cols)
    lines = [head, "-" * len(head)]
    for label, key, fmt in ROWS:
        cells = []
        for _, _, s in cols:
            v = getattr(s, key)
            cells.append(f"{fmt.format(v) if isinstance(v, (int, float)) and math.isfinite(v) else '-':>13s}")
        lines.append(f"{label:24s}" + "".join(cells))
    return "\n".join(lines)


def plot(listener: GaitListener, truth: Any | None, path: Path, t0: float) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    colours = {"left": "tab:blue", "right": "tab:red"}
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(11, 8))
    ref = truth.truth_in_reference() if truth else None
    for side in SIDES:
        p = listener.paths[side]
        t, xy = np.asarray(p.t), np.column_stack([p.x, p.y]) if p.t else np.zeros((0, 2))
        if ref is not None:
            txy = np.asarray(getattr(ref, side))
            ax.plot(txy[:, 0], txy[:, 1], "-", color="0.6", lw=0.8, label="truth" if side == "left" else None)
            tc = [c for c in ref.contacts if c["side"] == side]
            ax.plot([c["x"] for c in tc], [c["y"] for c in tc], "x", color="k", ms=7,
                    label="true contacts" if side == "left" else None)
        ax.plot(xy[:, 0], xy[:, 1], ".", ms=2, color=colours[side], label=f"{side} shin (live /gait/{side}/path)")
        cs = [c for c in listener.contacts if c["side"] == side]
        ax.plot([c["x"] for c in cs], [c["y"] for c in cs], "D", color=colours[side], mfc="none", ms=8)
        if len(t) > 2:
            v = np.linalg.norm(np.gradient(xy, t, axis=0), axis=1)
            bx.plot(t - t0, v, color=colours[side], lw=1, label=f"{side} speed")
            for c in cs:
                bx.axvline(float(c["t"]) - t0, color=colours[side], ls=":", lw=0.8)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(f"x (m, frame {listener.paths['left'].frame_id or 'reference'})")
    ax.set_ylabel("y (m)")
    ax.set_title("live leg trajectories; diamonds = detected foot contacts")
    ax.legend(loc="best", fontsize=8)
    bx.set_xlabel("time (s from the start of the recording)")
    bx.set_ylabel("leg speed (m/s)")
    bx.set_title("shin speed from the live path; dotted = detected contacts")
    bx.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--config", type=Path, default=CONFIG)
    p.add_argument("--recording", type=Path, default=SHIPPED, help="rosbag2 directory or file; truth.json beside it")
    p.add_argument("--rate", type=float, default=1.0, help="replay speed factor")
    p.add_argument("--timeout", type=float, default=60.0, help="give up after this many wall seconds")
    p.add_argument("--report", type=Path, default=ROOT / "report")
    return p.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    wall0 = time.monotonic()
    for path in (args.config, args.recording):
        if not path.exists():
            print(f"demo: {path} does not exist", file=sys.stderr)
            return 2
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    from lidar_driver.sim.truth import GroundTruth

    truth_dir = args.recording if args.recording.is_dir() else args.recording.parent
    truth = GroundTruth.load(truth_dir) if (truth_dir / "truth.json").exists() else None
    t0 = truth.scenario.get("t0", 0.0) if truth else None
    args.report.mkdir(parents=True, exist_ok=True)
    domain = ensure_domain()
    print(f"demo: live graph {args.config.name} on {args.recording} at rate {args.rate} (ROS_DOMAIN_ID={domain})")
    print(f"{'side':6s} {'t (s)':>8s} {'step (m)':>9s} {'stride (m)':>11s} {'width (m)':>10s}", flush=True)

    def show(step: dict[str, Any]) -> None:
        nonlocal t0
        t0 = float(step["t"]) if t0 is None else t0

        def f(k: str) -> str:
            v = step.get(k, math.nan)
            return f"{v:.3f}" if isinstance(v, float) and math.isfinite(v) else "-"
        print(f"{step['side']:6s} {float(step['t']) - t0:8.3f} {f('step_length'):>9s} {f('stride_length'):>11s} "
              f"{f('step_width'):>10s}", flush=True)

    context = Context()
    rclpy.init(context=context)
    listener = GaitListener(on_step=show, context=context, node_name="demo_listener")
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(listener)
    graph = GraphProcess(args.config, f"replay:{args.recording}", ["--rate", str(args.rate)],
                         log=args.report / "graph.log")
    problem = None
    try:
        deadline = wall0 + args.timeout
        while True:
            executor.spin_once(timeout_sec=0.05)
            if (problem := graph.failure()) is not None:
                break
            if "replay" in graph.finished and listener.walk_complete():
                break
            if not graph.running():
                problem = "gait_graph ended before the walk was complete"
                break
            if time.monotonic() > deadline:
                problem = (f"no end of the walk within {args.timeout:.0f} s "
                           f"({len(listener.steps)} steps received, replay finished: {'replay' in graph.finished})")
                break
    except KeyboardInterrupt:
        problem = "interrupted"
    finally:
        code = graph.stop()
        executor.shutdown()
        listener.destroy_node()
        rclpy.try_shutdown(context=context)
    if problem is None and code != 0:
        problem = f"gait_graph exited with code {code} on shutdown"
    if problem is None and not listener.steps:
        problem = "the graph published no step"
    if problem is not None:
        print(f"\ndemo: FAILED: {problem}\n--- last lines of {args.report / 'graph.log'}:\n{graph.tail()}",
              file=sys.stderr)
        return 1
    wall = time.monotonic() - wall0
    live = summaries(steps_from_dicts(listener.steps))
    truth_sum = summaries(truth_steps(truth)) if truth else None
    print(f"\ngait summary (live graph{' vs simulator truth' if truth else ''}):")
    print(summary_table(live, truth_sum))
    plot(listener, truth, args.report / "gait.png", t0 or 0.0)
    page = session_report(args, listener, live, truth_sum, wall)
    print(f"\nwall time {wall:.1f} s; outputs in {args.report}/ (steps.csv, strides.csv, bouts.csv, summary.json, "
          f"walk.png, timeline.png, gait.png, graph.log)\nreport: {page}")
    return 0


def session_report(args: argparse.Namespace, listener: GaitListener, live: dict[str, Any],
                   truth_sum: dict[str, Any] | None, wall: float) -> Path:
    """The live session's report (gait_fusion.report, the columns of gait_offline's) from what the
    listener received, the truth drawn over it; t_rel_s from the recording's first scan."""
    import numpy as np

    from gait_fusion.report.build import load_truth, recording_start, write_report
    from leg_detector.shared.config import SharedConfig, load_yaml_params

    params = load_yaml_params([args.config], "gait_fusion")
    shared = SharedConfig.from_params(params)
    t0 = recording_start(args.recording, shared.sensors)
    poses = {s: (p.x, p.y, p.yaw) for s in shared.sensors for p in [shared.pose_of(s)]}
    legs = {side: (np.asarray(p.t), np.column_stack([p.x, p.y])) for side, p in listener.paths.items() if len(p.t) > 1}
    extra = {"live": {k: v.as_dict() for k, v in live.items()}, "wall_time_s": wall}
    if truth_sum:
        extra["truth_walk"] = {k: v.as_dict() for k, v in truth_sum.items()}
    return write_report(args.report, listener.steps, t0=t0, legs=legs, sensors=poses,
                        walkway=shared.walkway_polygon(), frame=shared.reference_sensor,
                        truth=load_truth(args.recording, t0), input_path=args.recording, parameters=params,
                        extrinsics=poses, sensor_noise={"range_noise_per_m": shared.range_noise_per_m,
                                                        "angle_noise_deg": shared.angle_noise_deg,
                                                        "source": "parameters"},
                        quality={"sensors_used": list(shared.sensors)}, expected_sensors=shared.sensors,
                        extra=extra, title=f"Gait report: live graph on {args.recording.name}")


if __name__ == "__main__":
    sys.exit(main())
