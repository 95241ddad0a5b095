"""gait_offline: the whole gait pipeline over a recording, as fast as the
machine allows.

    gait_offline <bag> --params <yaml> [--params <extrinsics.yaml>] -o <dir>

Reads every /<s>/scan of the recording (rosbag2 sqlite3 or mcap, ROS 1 bags),
runs leg detection, combination, association, smoothing, contacts and gait
parameters (gait_fusion.offline.pipeline, the nodes' cores in the nodes' order)
and writes <dir>/steps.csv, strides.csv, bouts.csv, trajectories.csv,
summary.json, report.html (+ walk.png, timeline.png; docs/output_schema.md,
docs/report.md) and gait.png.  LaserScans that do not decode are skipped and named (count and
the first ones in summary.json ``skipped_messages``); a damaged recording is
processed up to the damage, the outputs are written and the exit code is 1.
Parameters: the shared ones from ``/**`` and gait_fusion's
own from the ``gait_fusion`` section of the YAML files (later files win).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gait_fusion.core.association import AssociationConfig
from gait_fusion.core.combination import SIDE_CODES
from gait_fusion.core.spline import DEFAULT_ALPHAS, DEFAULT_KNOT_SPACING, SplineSmoother
from gait_fusion.core.steps import StepConfig
from gait_fusion.core.validity import several_people
from gait_fusion.offline.pipeline import FusionConfig, GaitResult, run
from gait_fusion.report.build import load_truth, write_report
from gait_fusion.report.quality import observation_quality
from gait_fusion.report.tables import write_trajectories
from leg_detector.shared.config import SharedConfig, load_yaml_params
from lidar_driver.params_files import load_params_file, with_setting
from lidar_driver.recording import (
    Recording,
    RecordingDamaged,
    RecordingError,
    SkippedMessage,
    read_scans,
    scan_topics_note,
)
from lidar_driver.scan import Scan
from lidar_driver.scan_msg import sensor_scans
from lidar_driver.topic_map import parse_topic_arguments, scan_orders_from_params, sensor_topics, topics_from_params

NODE_NAME = "gait_fusion"


def fusion_config(params: dict[str, Any]) -> FusionConfig:
    """gait_fusion's own parameters (the node's names) from a flat dict."""
    a, st = AssociationConfig(), StepConfig()
    return FusionConfig(
        smoother=SplineSmoother(tuple(float(v) for v in params.get("alphas", DEFAULT_ALPHAS)), "grid",
                                float(params.get("knot_spacing", DEFAULT_KNOT_SPACING))),
        association=AssociationConfig(gate=float(params.get("gate", a.gate)),
                                      max_acceleration=float(params.get("max_acceleration", a.max_acceleration))),
        steps=StepConfig(min_swing_speed=float(params.get("min_swing_speed", st.min_swing_speed)),
                         min_stride_time=float(params.get("min_stride_time", st.min_stride_time))))


class Progress:
    """A one-line progress report on stderr: scans, data seconds, multiple of real time."""

    def __init__(self, stream: Any = sys.stderr, every: float = 0.5) -> None:
        self.stream, self.every = stream, every
        self.start = time.perf_counter()
        self.last = -math.inf
        self.n = 0
        self.t0: float | None = None
        self.t = 0.0

    def __call__(self, scan: Scan) -> None:
        """Count one scan (the detection progress callback); the line is rewritten every ``every`` s."""
        self.n += 1
        self.t0 = scan.stamp if self.t0 is None else self.t0
        self.t = max(self.t, scan.stamp)
        now = time.perf_counter()
        if now - self.last >= self.every:
            self.last = now
            self._print(now)

    def _print(self, now: float, end: str = "") -> None:
        data = self.t - (self.t0 or self.t)
        wall = max(now - self.start, 1e-9)
        self.stream.write(f"\r[gait_offline] {self.n} scans, {data:7.1f} s of data, {data / wall:6.0f}x real time{end}")
        self.stream.flush()

    def done(self) -> None:
        """End the progress line."""
        self._print(time.perf_counter(), "\n")


SKIPPED_LISTED = 20
"""undecodable messages named one by one in summary.json (all are counted)"""


class ScanSource:
    """The recording's scans of the configured sensors; what could not be read
    is kept: ``skipped`` (undecodable messages) and ``damage`` (storage damage
    that ended the stream, after every scan before it)."""

    def __init__(self, bag: Path, sensors: Sequence[str], mapped: dict[str, str] | None = None,
                 scan_order: dict[str, str] | None = None) -> None:
        self.bag, self.sensor_of = bag, sensor_topics(sensors, mapped)
        self.topics = list(self.sensor_of)
        self.mapped, self.scan_order = dict(mapped or {}), dict(scan_order or {})
        self.skipped: list[SkippedMessage] = []
        self.damage: RecordingDamaged | None = None

    def __iter__(self) -> Iterator[Scan]:
        try:
            for _, scan in sensor_scans(read_scans(self.bag, self.topics, self.skipped), self.sensor_of,
                                        self.mapped, self.scan_order):
                yield scan
        except RecordingDamaged as exc:
            self.damage = exc

    def report(self) -> dict[str, Any]:
        """The summary.json entries."""
        return {"skipped_messages": {"count": len(self.skipped),
                                     "first": [str(m) for m in self.skipped[:SKIPPED_LISTED]]},
                "damage": None if self.damage is None else str(self.damage)}


def write_outputs(result: GaitResult, out: Path, t0: float, source: dict[str, Any] | None = None, *,
                  recording: Path | None = None, shared: SharedConfig | None = None,
                  params: dict[str, Any] | None = None) -> Path:
    """<out>/steps.csv, strides.csv, bouts.csv, trajectories.csv, summary.json, report.html
    (+ walk.png, timeline.png; gait_fusion.report, docs/output_schema.md) and gait.png;
    ``t0`` = the recording's first scan; returns report.html's path."""
    out.mkdir(parents=True, exist_ok=True)
    speeds = {(c.side, c.t): c.speed for c in result.contacts}
    spans = [span for p in result.people.values() for span in p.get("several_people_spans", [])]
    crowded = several_people(np.array([s.t for s in result.steps]), np.array([s.step_time for s in result.steps]),
                             spans).tolist()
    records = [{**s.as_dict(), "contact_speed": speeds.get((s.side, s.t), math.nan), "several_people": c}
               for s, c in zip(result.steps, crowded)]
    write_trajectories(out / "trajectories.csv", result.trajectories, t0)
    legs = {}
    for side, tr in result.trajectories.items():
        t, p, _ = tr.sample(100.0)
        legs[side] = (t, p[:, :2])
    obs = result.observations
    quality = {"scans": result.scans, "ignored_scans": result.ignored_scans, "observations": len(obs),
               "people": result.people, "scene": result.scene,
               "association": {"relabelled": result.association.relabelled, "dropped": result.association.dropped},
               **observation_quality(obs.t, obs.side, obs.sensor, obs.sensors, {v: k for k, v in SIDE_CODES.items()
                                                                                  if k in ("left", "right")}, t0),
               **(source or {})}
    shared = shared or SharedConfig()
    poses = {}
    for s in shared.sensors:
        try:
            pose = shared.pose_of(s)
        except KeyError:
            continue
        poses[s] = (pose.x, pose.y, pose.yaw)
    extra: dict[str, Any] = {k: v.as_dict() for k, v in result.summary.items()}
    extra.update({"scans": result.scans, "ignored_scans": result.ignored_scans, "observations": len(obs),
                  "association": quality["association"], **(source or {})})
    page = write_report(out, records, t0=t0, legs=legs, sensors=poses, walkway=shared.walkway_polygon(),
                        frame=shared.reference_sensor, truth=load_truth(recording, t0) if recording else None,
                        input_path=recording, parameters=params, extrinsics=poses,
                        sensor_noise={"range_noise_per_m": shared.range_noise_per_m,
                                      "angle_noise_deg": shared.angle_noise_deg,
                                      "source": "measured" if result.measured_noise else "parameters",
                                      "measured": result.measured_noise},
                        quality=quality, extra=extra, expected_sensors=shared.sensors,
                        title=f"Gait report: {recording.name if recording else out.name}")
    plot(result, out / "gait.png", t0)
    return page


def plot(result: GaitResult, path: Path, t0: float) -> None:
    """gait.png: the leg trajectories with their contacts, and the leg speed against time."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"left": "tab:blue", "right": "tab:red"}
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(11, 8))
    for side, tr in result.trajectories.items():
        t, p, v = tr.sample(100.0)
        ax.plot(p[:, 0], p[:, 1], ".", ms=1.5, color=colours[side], label=f"{side} shin (spline)")
        bx.plot(t - t0, np.linalg.norm(v, axis=1), color=colours[side], lw=1, label=f"{side} speed")
        cs = [c for c in result.contacts if c.side == side]
        ax.plot([c.x for c in cs], [c.y for c in cs], "D", color=colours[side], mfc="none", ms=8)
        bx.plot([c.t - t0 for c in cs], [c.speed for c in cs], "D", color=colours[side], mfc="none", ms=7)
        feet = [s for s in result.steps if s.side == side and math.isfinite(s.foot_x)]
        ax.plot([s.foot_x for s in feet], [s.foot_y for s in feet], "s", color=colours[side], ms=4,
                label=f"{side} footprints")
        level = -0.08 if side == "left" else -0.16   # stance phases, FC to FO, under the speed curve
        for s in result.steps:
            if s.side == side and math.isfinite(s.foot_contact_t):
                end = s.foot_off_t if math.isfinite(s.foot_off_t) else s.foot_contact_t + 0.05
                bx.plot([s.foot_contact_t - t0, end - t0], [level, level], "-", color=colours[side],
                        lw=4 if not s.turn else 1.5, solid_capstyle="butt")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m, reference frame)")
    ax.set_ylabel("y (m)")
    ax.set_title("leg trajectories; diamonds = foot contacts, squares = footprints")
    ax.legend(loc="best", fontsize=8)
    bx.set_xlabel("time (s from first scan)")
    bx.set_ylabel("leg speed (m/s)")
    bx.set_title("speed with detected contacts; bars below = stance phases (FC to FO; thin: turn steps)")
    bx.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def check_output_dir(out: Path, force: bool) -> None:
    """``-o``: a new or empty directory (created here, before the recording is read),
    an existing one with ``force``; ValueError naming it."""
    if out.exists() and not out.is_dir():
        raise ValueError(f"-o {out}: is a file; expected a directory for the tables, summary.json and the report")
    if out.is_dir() and any(out.iterdir()) and not force:
        raise ValueError(f"-o {out}: directory exists and is not empty (earlier results?); choose a new one "
                         "or add --force to overwrite")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"-o {out}: cannot create the directory ({exc.strerror or exc})") from None
    if not os.access(out, os.W_OK):
        raise ValueError(f"-o {out}: directory is not writable")


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    """gait_offline's command line."""
    ap = argparse.ArgumentParser(prog="gait_offline", description=__doc__.split("\n\n")[0])
    ap.add_argument("bag", type=Path, help="recording (rosbag2 directory or file, ROS 1 bag)")
    ap.add_argument("--params", action="append", default=[], type=Path,
                    help="ROS parameter YAML (shared /** and the gait_fusion section); repeatable")
    ap.add_argument("-o", "--output", type=Path, required=True,
                    help="output directory: new or empty (an earlier output only with --force)")
    ap.add_argument("--force", action="store_true", help="write into an existing output directory (overwrites)")
    ap.add_argument("--alphas", type=float, nargs=3, metavar=("A1", "A2", "A3"), default=None,
                    help="spline penalties on velocity, acceleration, jerk (eq. 30); overrides the YAML's "
                         f"gait_fusion alphas; default {list(DEFAULT_ALPHAS)}, the paper's Table 3 is 1e-4 1e-4 1e-4")
    ap.add_argument("--quiet", action="store_true", help="no progress line")
    ap.add_argument("--topic", action="append", default=[], metavar="TOPIC:=SENSOR",
                    help="read the recording's TOPIC as sensor SENSOR (e.g. /hog/scan0:=hog; its driver's scan "
                         "convention recognised, scan_order.<s> in the YAML overrides); repeatable; the YAML's "
                         "topics: {<s>: TOPIC} does the same")
    return ap.parse_args(argv)


def outcome_line(summary_json: Path) -> str:
    """The session's figures as summary.json states them, on one line: the stances found, the
    steps in the walking statistics and why the others are not (the three most frequent
    reasons), cadence, velocity and walking distance over the used steps ('-' where none)."""
    doc = json.loads(summary_json.read_text())
    counts, ses = doc["counts"], doc["session"]
    excluded = sorted(counts.get("excluded", {}).items(), key=lambda kv: -kv[1])
    why = ", ".join(f"{n} {reason.split(' (')[0]}" for reason, n in excluded[:3])
    more = ", ..." if len(excluded) > 3 else ""

    def fig(v: float | None, fmt: str) -> str:
        return "-" if v is None else format(v, fmt)
    used = counts['steps_used']
    return (f"{counts['stances']} stances, {used} step{'' if used == 1 else 's'} in the walking statistics"
            f"{f' (excluded: {why}{more})' if why else ''}, cadence {fig(ses['cadence'], '.1f')} steps/min, "
            f"velocity {fig(ses['velocity'], '.3f')} m/s, distance {fig(ses['distance'], '.3f')} m")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``gait_offline``: the process exit code."""
    args = parse_args(argv)
    try:
        if not args.params:
            raise ValueError("give at least one --params YAML (sensors, extrinsics)")
        for p in args.params:
            load_params_file(p, "--params")
        if not args.bag.exists():
            raise ValueError(f"recording {args.bag} does not exist")
        check_output_dir(args.output, args.force)
        params = load_yaml_params(args.params, NODE_NAME)
        if args.alphas is not None:
            params["alphas"] = list(args.alphas)
        try:
            mapped = {**topics_from_params(params), **parse_topic_arguments(args.topic)}
            shared = SharedConfig.from_params({k: v for k, v in params.items()
                                               if not k.startswith(("topics.", "scan_order."))})
            sensor_topics(shared.sensors, mapped)
            scan_order = scan_orders_from_params(params, shared.sensors)
            for s in shared.sensors:
                shared.pose_of(s)  # every sensor needs extrinsics before anything runs
            cfg = fusion_config(params)
        except (ValueError, KeyError, TypeError) as exc:  # alphas rejected by the smoother, with the reason
            reason = exc.args[0] if isinstance(exc, KeyError) else str(exc)
            raise ValueError(with_setting(reason, args.params, NODE_NAME)) from None
    except ValueError as exc:
        print(f"gait_offline: {exc}", file=sys.stderr)
        return 2
    progress = Progress(stream=open("/dev/null", "w") if args.quiet else sys.stderr)
    source = ScanSource(args.bag, shared.sensors, mapped, scan_order)
    try:
        result = run(source, shared, cfg, progress)
    except RecordingError as exc:
        print(f"\ngait_offline: {exc}", file=sys.stderr)
        return 3
    progress.done()
    if source.skipped:
        print(f"gait_offline: warning: {len(source.skipped)} LaserScan messages do not decode and were skipped, "
              f"first: {source.skipped[0]}", file=sys.stderr)
    if source.damage is not None:
        print(f"gait_offline: warning: using the scans before the damage: {source.damage}", file=sys.stderr)
    if result.scans == 0:
        print(f"gait_offline: no LaserScan on {source.topics} in {args.bag} (map a topic with --topic TOPIC:=SENSOR); "
              f"{scan_topics_note(Recording(args.bag).topics())}", file=sys.stderr)
        return 3
    try:
        page = write_outputs(result, args.output, progress.t0 or 0.0, source.report(), recording=args.bag,
                             shared=shared, params=params)
    except OSError as exc:
        print(f"gait_offline: -o {args.output}: cannot write ({exc.strerror or exc})", file=sys.stderr)
        return 2
    print(f"[gait_offline] {outcome_line(args.output / 'summary.json')}, {len(source.skipped)} undecodable scans "
          f"skipped{', recording damaged' if source.damage else ''} -> {args.output}", file=sys.stderr)
    print(f"[gait_offline] report: {page}", file=sys.stderr)
    return 1 if source.damage is not None else 0


if __name__ == "__main__":
    raise SystemExit(main())
