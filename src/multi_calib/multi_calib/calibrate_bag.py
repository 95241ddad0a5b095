"""Offline calibration from a recording, one command:

    calibrate_bag <bag> --params <yaml> -o <extrinsics.yaml> [--window T0:T1 ...]

rosbag2 (sqlite3 or mcap) or ROS 1 bag.  Reads every /<s>/scan of the sensors
named in the YAML, finds the cylinder positions (stationary episodes seen by
>= 2 sensors, or the given time windows, in seconds from the first scan),
runs the same cores as calib_node (eq. 12-13 then the joint GLS) and writes
the extrinsics YAML.  Nothing is written when the calibration fails.
LaserScans that do not decode are skipped, counted and named in a warning.
Another driver's recording: ``--topic TOPIC:=SENSOR`` or ``topics: {<s>: TOPIC}``,
its scan order recognised or given (``scan_order: {<s>: reversed}``, the YAML's
/** section; docs/sensor_conventions.md).
"""
from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path

from leg_detector.shared.config import SharedConfig, load_yaml_params
from leg_detector.shared.noise_estimation import NoiseEstimator
from leg_detector.shared.noise_model import NoiseModel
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
from multi_calib.calib_io import write_extrinsics_yaml
from multi_calib.calibration import SolveSettings, calibrate, report_lines
from multi_calib.cylinder_detection import DetectionParams
from multi_calib.joint_gls import DEFAULT_RANGE_MODEL, default_range_model
from multi_calib.known_length import parse_known_distance
from multi_calib.observation import CalibrationError
from multi_calib.position_capture import BlobTimeline, RadiusSurvey, RoundObject, radius_hint
from multi_calib.target import static_target_positions

NODE_NAME = "calib_node"


def parse_window(text: str) -> tuple[float, float]:
    """A capture window ``t0:t1`` (s) as a pair; argparse error otherwise."""
    try:
        a, b = (float(v) for v in text.split(":"))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"window {text!r} must be T0:T1 in seconds") from exc
    if not b > a:
        raise argparse.ArgumentTypeError(f"window {text!r}: T1 must be after T0")
    return a, b


def build_parser() -> argparse.ArgumentParser:
    """The calibrate_bag command line."""
    p = argparse.ArgumentParser(prog="calibrate_bag", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("bag", help="recording: rosbag2 directory / .mcap / .db3, or ROS 1 .bag")
    p.add_argument("--params", action="append", required=True,
                   help="ros__parameters YAML with sensors, reference_sensor, cylinder_radius, noise (repeatable)")
    p.add_argument("-o", "--output", required=True, help="extrinsics YAML to write (a new file; --force overwrites)")
    p.add_argument("--force", action="store_true", help="overwrite an existing -o file")
    p.add_argument("--window", action="append", type=parse_window, default=[],
                   help="explicit position window T0:T1 (s from the first scan); repeatable")
    p.add_argument("--topic", action="append", default=[], metavar="TOPIC:=SENSOR",
                   help="read the recording's TOPIC as sensor SENSOR (e.g. /hog/scan0:=hog; its driver's scan "
                        "convention recognised); repeatable; the YAML's topics: {<s>: TOPIC} does the same")
    p.add_argument("--known-distance", action="append", default=[], metavar="I:J:METRES[:SD]",
                   help="positions I and J (as printed) stood METRES apart, measured with sd SD "
                        "(default 0.001 m): fixes the range scale common to all sensors; repeatable")
    p.add_argument("--min-duration", type=float, default=0.5,
                   help="shortest stationary episode, automatic segmentation (s)")
    p.add_argument("--noise", choices=("measured", "given"), default="measured",
                   help="each sensor's noise model: measured from the recording (written as noise.<s>) or the "
                        "configured range_noise_per_m / angle_noise_deg / noise.<s> (default %(default)s)")
    p.add_argument("--static-target", action="store_true",
                   help="the recording shows a static target of several cylinders (unknown geometry): every "
                        "cylinder seen in each --window (default: the whole recording) is a position")
    p.add_argument("--range-bias-sigma", type=float, default=DEFAULT_RANGE_MODEL.bias_sigma,
                   help="prior 1-sigma (m) of each sensor's range bias, estimated with the poses and "
                        "written as range_bias.<s>; 0 = the paper's pose-only model (default %(default)s)")
    p.add_argument("--cylinder-radius-var", "--radius-var", dest="radius_var", type=float,
                   default=SolveSettings.radius_var,
                   help="variance of the error of cylinder_radius, R_rc (m^2): 1e-6 for a tape measurement, "
                        "1e-10 for a calipered pipe (node parameter cylinder_radius_var)")
    return p


def mapped_scans(bag: str, topics: dict[str, str], mapped: dict[str, str], skipped: list[SkippedMessage],
                 scan_order: dict[str, str] | None = None) -> Iterator[tuple[str, Scan]]:
    """(sensor, scan) of the recording's ``topics`` ({topic: sensor}); a ``mapped``
    sensor's scans (another driver's recording), or those of a sensor with a
    ``scan_order``, take its name, the project's convention (the order
    recognised, or ``scan_order``'s) and the period from their stamps."""
    return sensor_scans(read_scans(bag, list(topics), skipped), topics, mapped, scan_order)


def measured_noise(scans: dict[str, list[Scan]], cfg: SharedConfig) -> tuple[dict[str, NoiseModel], list[str]]:
    """Each sensor's noise model measured from its scans (the static returns' scan-to-scan
    spread, leg_detector.shared.noise_estimation), or its configured one where they do not
    suffice; also what was measured, for the report."""
    models: dict[str, NoiseModel] = {}
    lines = []
    for s in cfg.sensors:
        est = NoiseEstimator()
        for scan in scans.get(s, []):
            est.add(scan.ranges, scan.angle_increment, scan.stamp, scan.scan_time, scan.range_min, scan.range_max)
        found = est.estimate()
        if found is None:
            models[s] = cfg.noise_of(s)
            lines.append(f"{s}: noise not measurable from these scans; configured model used")
            continue
        models[s] = found.model()
        lines.append(f"{s}: measured noise R_d = {found.range_noise_per_m:.4f} d (floor "
                     f"{found.range_noise_floor * 1000:.1f} mm), R_phi = {found.angle_noise_deg:.3f} deg "
                     f"({found.static_bins} static bins)")
    return models, lines


def load_timeline(bag: str, cfg: SharedConfig, mapped: dict[str, str] | None = None, noise: str = "measured",
                  scan_order: dict[str, str] | None = None) -> tuple[BlobTimeline, float, list[str]]:
    """Blobs of every configured sensor (each with its own noise model: measured from the
    recording with ``noise`` 'measured', else the configured one; ``mapped`` and
    ``scan_order`` as :func:`mapped_scans` takes them); also the first stamp and warnings."""
    mapped = mapped or {}
    topics = sensor_topics(cfg.sensors, mapped)
    first = None
    warnings = []
    skipped: list[SkippedMessage] = []
    scans: dict[str, list[Scan]] = {s: [] for s in cfg.sensors}
    try:
        for sensor, scan in mapped_scans(bag, topics, mapped, skipped, scan_order):
            first = scan.stamp if first is None else min(first, scan.stamp)
            scans[sensor].append(scan)
    except RecordingDamaged as exc:
        warnings.append(f"recording damaged, using the scans before the damage: {exc}")
    if noise == "measured":
        models, lines = measured_noise(scans, cfg)
        for line in lines:
            print(line)
    else:
        models = {s: cfg.noise_of(s) for s in cfg.sensors}
    tl = BlobTimeline(cfg.sensors, cfg.cylinder_radius, models, DetectionParams())
    for sensor, of_sensor in scans.items():
        for scan in of_sensor:
            tl.add(sensor, scan)
    if skipped:
        warnings.append(f"{len(skipped)} LaserScan messages do not decode and were skipped; first: {skipped[0]}")
    missing = [s for s in cfg.sensors if not tl.times[s]]
    if missing:
        warnings.append(f"no scans on {[t for t, s in topics.items() if s in missing]} "
                        f"(map a recording topic with --topic TOPIC:=SENSOR); {scan_topics_note(Recording(bag).topics())}")
    return tl, (first or 0.0), warnings


def check_output_file(out: Path, force: bool) -> None:
    """``-o``: a new file in a writable directory (an existing file only with ``force``); ValueError naming it."""
    if out.is_dir():
        raise ValueError(f"-o {out}: is a directory; expected the path of the extrinsics YAML to write")
    if out.exists() and not force:
        raise ValueError(f"-o {out}: exists already (an earlier calibration?); choose a new name or add --force "
                         "to overwrite")
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        raise ValueError(f"-o {out}: directory {parent} does not exist")
    if not os.access(parent, os.W_OK) or (out.exists() and not os.access(out, os.W_OK)):
        raise ValueError(f"-o {out}: not writable")


def survey(bag: str, cfg: SharedConfig, min_duration: float, mapped: dict[str, str] | None = None,
           scan_order: dict[str, str] | None = None) -> list[RoundObject]:
    """The stationary round objects of the recording at any radius (a second read, on failure only)."""
    found = RadiusSurvey(cfg.sensors, cfg.noise)
    mapped = mapped or {}
    try:
        for sensor, scan in mapped_scans(bag, sensor_topics(cfg.sensors, mapped), mapped, [], scan_order):
            found.add(sensor, scan)
    except RecordingDamaged:
        pass
    return found.objects(min_duration)


def run(argv: Sequence[str] | None = None) -> int:
    """Calibrate from a recording and write the extrinsics YAML; exit code 0, 2 on bad input, 1 when the solve fails."""
    args = build_parser().parse_args(argv)
    try:
        for path in args.params:
            load_params_file(Path(path), "--params")
        params = load_yaml_params(args.params, NODE_NAME)
        cfg = SharedConfig.from_params(params)
        mapped = {**topics_from_params(params), **parse_topic_arguments(args.topic)}
        sensor_topics(cfg.sensors, mapped)
        scan_order = scan_orders_from_params(params, cfg.sensors)
        known = tuple(parse_known_distance(k) for k in args.known_distance)
    except (OSError, ValueError) as exc:
        print(f"calibrate_bag: {with_setting(str(exc), args.params, NODE_NAME)}", file=sys.stderr)
        return 2
    try:
        check_output_file(Path(args.output), args.force)
    except ValueError as exc:
        print(f"calibrate_bag: {exc}", file=sys.stderr)
        return 2
    try:
        tl, t_first, warnings = load_timeline(args.bag, cfg, mapped, args.noise, scan_order)
    except RecordingError as exc:
        print(f"calibrate_bag: cannot read {args.bag}: {exc}", file=sys.stderr)
        return 2
    for w in warnings:
        print(f"warning: {w}", file=sys.stderr)
    try:
        notes: list[str] = []
        if args.static_target:
            spans = [(t_first + a, t_first + b) for a, b in args.window] or [tl.span()]
            positions, notes = static_target_positions(tl, spans)
        elif args.window:
            positions = tl.windows([(t_first + a, t_first + b) for a, b in args.window])
        else:
            positions, notes = tl.segment(args.min_duration)
        for note in notes:
            print(f"skipped: {note}")
        for pos in positions:
            print(pos.describe(t_first))
            for n in pos.notes:
                print(f"    ({n})")
        if len(positions) < 2:
            hint = radius_hint(survey(args.bag, cfg, args.min_duration, mapped, scan_order), cfg.cylinder_radius)
            if hint:
                raise CalibrationError(f"{len(positions)} cylinder position(s) captured; {hint}")
        init, result = calibrate(positions, cfg.sensors, cfg.reference_sensor, cfg.cylinder_radius,
                                 SolveSettings(radius_var=args.radius_var,
                                               range_model=default_range_model(args.range_bias_sigma),
                                               known_distances=known))
    except CalibrationError as exc:
        print(f"calibrate_bag: calibration failed, nothing written: {exc}", file=sys.stderr)
        return 1
    lines = report_lines(init, result)
    print("\n".join(lines))
    noise = {s: m for s, m in tl.noise_by_sensor.items()} if args.noise == "measured" else None
    write_extrinsics_yaml(args.output, result.poses, cfg.reference_sensor,
                          comment=f"calibrate_bag {args.bag}\n" + "\n".join(lines), range_bias=result.range_bias,
                          noise=noise)
    print(f"wrote {args.output}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``calibrate_bag``."""
    try:
        return run(sys.argv[1:] if argv is None else argv)
    except BrokenPipeError:   # calibrate_bag ... | head
        sys.stderr.close()
        return 1


if __name__ == "__main__":
    sys.exit(main())
