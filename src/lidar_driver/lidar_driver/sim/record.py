"""Write a simulated scenario to a rosbag2 recording (mcap storage) with its
ground truth (``truth.json``) and an optional PNG plot, all in one directory.

    sim_record --layout triangle --kind walk --speed normal --seed 0 -o DIR [--no-plot] [--duration S]
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import os
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from lidar_driver.recording import RecordingWriter
from lidar_driver.scan import Scan
from lidar_driver.sim.drivers import CONVENTIONS, DriverConvention, to_driver
from lidar_driver.sim.effects import EFFECT_PRESETS, SWITCHES, parse_effects
from lidar_driver.sim.gait_family import MEMBERS
from lidar_driver.sim.raycast import simulate
from lidar_driver.sim.scene import CLASSIC, KINDS, LAYOUTS, SPEEDS, Scenario, preset
from lidar_driver.sim.truth import GroundTruth

PLOT_FILE = "scene.png"


def scan_topic(sensor_name: str) -> str:
    """The LaserScan topic of sensor ``sensor_name``."""
    return f"/{sensor_name}/scan"


def scan_points_world(scan: Scan, pose: Sequence[float]) -> np.ndarray:
    """(k, 2) finite returns of ``scan`` in the world, for a sensor at ``pose`` = [x, y, yaw]."""
    pts = scan.points()[scan.valid_mask()]
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return pts @ np.array([[c, s], [-s, c]]) + [pose[0], pose[1]]


def write_recording(scenario: Scenario, out_dir: str | Path, plot: bool = True,
                    overwrite: bool = False, driver: DriverConvention | None = None) -> GroundTruth:
    """Record every scan of ``scenario`` on ``/<s>/scan`` (log time = stamp), laid out as
    ``driver`` publishes them (drivers.CONVENTIONS; None = the project's convention), then
    ``truth.json`` (and ``scene.png``) into the recording directory."""
    out = Path(out_dir)
    if out.exists():
        if not overwrite:
            raise FileExistsError(f"{out} exists; choose a new directory or pass overwrite=True (--force)")
        if not (out / "metadata.yaml").exists():
            raise FileExistsError(f"{out} exists and is not a recording; refusing to replace it")
        shutil.rmtree(out)
    poses = {s.name: s.pose for s in scenario.sensors}
    plotted: dict[str, list[np.ndarray]] = {name: [] for name in poses}
    counts = dict.fromkeys(poses, 0)
    with RecordingWriter(out, ros_distro="jazzy") as writer:
        for name in poses:
            writer.add_topic(scan_topic(name), "sensor_msgs/msg/LaserScan")
        for scan in simulate(scenario):
            writer.write_scan(scan_topic(scan.frame_id), scan if driver is None else to_driver(scan, driver))
            if plot and counts[scan.frame_id] % 3 == 0:
                plotted[scan.frame_id].append(scan_points_world(scan, poses[scan.frame_id]))
            counts[scan.frame_id] += 1
    truth = GroundTruth.from_scenario(scenario)
    truth.scenario["scans"] = counts
    truth.scenario["driver"] = driver.name if driver is not None else "project"
    truth.save(out)
    if plot:
        plot_scene(truth, {k: np.concatenate(v) if v else np.zeros((0, 2)) for k, v in plotted.items()},
                   out / PLOT_FILE)
    return truth


def plot_scene(truth: GroundTruth, points: dict[str, np.ndarray], path: Path) -> Path:
    """Sensors, scan points in the world frame, true trajectories and contacts."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10, 6), dpi=110)
    colours = ["tab:blue", "tab:red", "k", "tab:green", "tab:purple"]
    for i, (name, pts) in enumerate(points.items()):
        col = colours[i % len(colours)]
        ax.plot(pts[:, 0], pts[:, 1], ".", ms=1.0, color=col, alpha=0.35)
        x, y, yaw = truth.sensor_world_pose(name)
        ax.plot(x, y, "o", color=col, ms=9, label=name + (" (ref)" if name == truth.reference_sensor else ""))
        ax.arrow(x, y, 0.4 * np.cos(yaw), 0.4 * np.sin(yaw), color=col, width=0.02)
    for side, col in (("left", "k"), ("right", "m")):
        if truth.t:
            traj = truth.trajectory(side)
            ax.plot(traj[:, 0], traj[:, 1], "-", color=col, lw=1.0, label=f"{side} shin (truth)")
        cs = truth.contacts_of(side)
        if cs:
            ax.plot([c["x"] for c in cs], [c["y"] for c in cs], "D", color=col, ms=6, mfc="none")
    for c in truth.cylinder:
        ax.add_patch(plt.Circle((c["x"], c["y"]), truth.cylinder_radius, fill=False, color="tab:orange"))
    ax.set_aspect("equal")
    ax.set_xlabel("world x (m)")
    ax.set_ylabel("world y (m)")
    ax.set_title(f"{truth.scenario.get('name', '')}: scans (dots), truth (lines), contacts (diamonds)")
    ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def check_output(out: Path, force: bool) -> None:
    """``-o``: a new recording directory (an earlier recording only with ``force``) whose
    parent is a writable directory; ValueError naming it."""
    if out.exists() and not out.is_dir():
        raise ValueError(f"-o {out}: is a file; expected the path of a new recording directory")
    if out.exists() and not force:
        raise ValueError(f"-o {out}: exists already; choose a new directory or add --force to replace the recording")
    if out.exists() and not (out / "metadata.yaml").exists():
        raise ValueError(f"-o {out}: exists and is not a recording (no metadata.yaml); --force replaces "
                         "recordings only")
    parent = next((p for p in out.absolute().parents if p.exists()), Path("/"))
    if not parent.is_dir() or not os.access(parent, os.W_OK):
        raise ValueError(f"-o {out}: {parent} is not a writable directory")


def build_parser() -> argparse.ArgumentParser:
    """The sim_record command line."""
    p = argparse.ArgumentParser(prog="sim_record", description=" ".join(__doc__.split("\n\n")[0].split()))
    p.add_argument("--layout", choices=LAYOUTS, default="triangle", help="sensor layout of the paper")
    p.add_argument("--kind", choices=KINDS, default="walk", help="walk (a person) or calib (the cylinder)")
    p.add_argument("--speed", choices=tuple(SPEEDS), default="normal", help="walking speed preset")
    p.add_argument("--seed", type=int, default=0, help="random seed (gait variability and sensor noise)")
    p.add_argument("-o", "--output", required=True, help="recording directory to create")
    p.add_argument("--no-plot", action="store_true", help="skip the PNG")
    p.add_argument("--duration", type=float, default=None, help="seconds (default: the whole preset)")
    p.add_argument("--force", action="store_true", help="replace an existing recording directory")
    p.add_argument("--walker", choices=(CLASSIC, *MEMBERS), default=CLASSIC,
                   help="who walks: 'classic' (walker.Walker) or a member of the walker family "
                        "(docs/walker_family.md); the family's speeds: slow 0.6, normal 1.2, fast 1.7 m/s")
    p.add_argument("--walker-seed", type=int, default=None,
                   help="seed of the walker's random draws (variability, sway, shank shape); default --seed")
    p.add_argument("--walker-option", action="append", default=[], metavar="KEY=VALUE",
                   help="a family member's option, e.g. passes=6, stand=1.5, pause=2, duration=10 (repeatable)")
    p.add_argument("--effects", choices=sorted(EFFECT_PRESETS), default="none",
                   help="sensor and leg effects preset (docs/lidar_driver_sim.md): realistic = 0.0015 d and "
                        "0.05 deg noise, mixed pixels, copied edge samples, +-10 mm bias, +-0.2 %% scale, "
                        "A3 range steps, incidence noise, elliptic shins")
    p.add_argument("--effect", action="append", default=[], metavar="NAME=VALUE",
                   help=f"one effect on top of --effects (repeatable): {', '.join(sorted(SWITCHES))}")
    p.add_argument("--driver", choices=("project", *CONVENTIONS), default="project",
                   help="lay the LaserScans out as this driver publishes them (docs/lidar_driver_sim.md); "
                        "urg_node spins the sensors counter-clockwise")
    return p


def walker_options(items: Sequence[str]) -> dict[str, object]:
    """KEY=VALUE strings -> {key: float value}; a malformed item raises ValueError naming it."""
    out: dict[str, object] = {}
    for item in items:
        key, sep, value = item.partition("=")
        try:
            if not sep or not key:
                raise ValueError
            out[key] = float(value)
        except ValueError:
            raise ValueError(f"--walker-option {item!r}: expected KEY=NUMBER") from None
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``sim_record``: writes the scenario's recording, truth and plot; exit code 0, 2 on bad input."""
    args = build_parser().parse_args(argv)
    try:
        overrides: dict[str, object] = {} if args.duration is None else {"duration": args.duration}
        scenario = preset(args.layout, args.kind, args.speed, seed=args.seed, walker=args.walker,
                          walker_seed=args.walker_seed, walker_options=walker_options(args.walker_option),
                          **overrides)
        if args.effects != "none" or args.effect:
            scenario = scenario.with_effects(parse_effects(args.effects, args.effect))
        check_output(Path(args.output), args.force)
        driver = CONVENTIONS.get(args.driver)
        if driver is not None and driver.counter_clockwise:
            ccw = [dataclasses.replace(s, clockwise=False, angle_start=-math.pi) for s in scenario.sensors]
            scenario = dataclasses.replace(scenario, sensors=ccw)
        truth = write_recording(scenario, args.output, plot=not args.no_plot, overwrite=args.force, driver=driver)
    except (ValueError, FileExistsError) as exc:
        print(f"sim_record: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"sim_record: -o {args.output}: cannot write ({exc.strerror or exc})", file=sys.stderr)
        return 2
    scans = truth.scenario["scans"]
    print(f"wrote {args.output}: {sum(scans.values())} scans {scans}, {len(truth.steps)} true steps, "
          f"{scenario.duration:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
