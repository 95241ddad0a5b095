"""make demo: the simulator (issue 2).  Reuses the shipped triangle walk when it
is current, else generates it into ./report/, and prints what it shows."""
from __future__ import annotations

import sys
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "data" / "sim" / "triangle_normal"
REPORT = ROOT / "report"


def main() -> int:
    from lidar_driver.recording import read_scans
    from lidar_driver.sim_record import PLOT_FILE, write_recording
    from lidar_driver.sim_scene import preset
    from lidar_driver.sim_truth import GroundTruth

    REPORT.mkdir(exist_ok=True)
    out = REPORT / "sim_triangle_normal"
    t = time.monotonic()
    if out.exists() and (out / "truth.json").exists():
        truth = GroundTruth.load(out)
        print(f"reusing {out}")
    else:
        truth = write_recording(preset("triangle", "walk", "normal", seed=0), out, plot=True, overwrite=True)
        print(f"generated {out} in {time.monotonic() - t:.1f} s")
    counts = Counter(topic for topic, _ in read_scans(out))
    print(f"\nreference sensor: {truth.reference_sensor}")
    print(f"{'sensor':8s} {'world x, y, yaw':>24s} {'extrinsics (ref frame)':>26s} {'topic':>14s} {'scans':>6s}")
    for name in truth.sensor_names:
        w, e = truth.sensor_world_pose(name), truth.extrinsics[name]
        print(f"{name:8s} {w[0]:7.2f} {w[1]:7.2f} {w[2]:7.3f}   {e[0]:7.3f} {e[1]:7.3f} {e[2]:7.3f}   "
              f"/{name}/scan {counts[f'/{name}/scan']:6d}")
    print(f"\ntrue steps (GAITRite definitions, world frame), walking distance {truth.walking_distance:.3f} m:")
    print(f"{'side':6s} {'t (s)':>8s} {'x':>7s} {'y':>7s} {'step':>7s} {'stride':>7s} {'step t':>7s} {'width':>7s}")
    t0 = truth.scenario["t0"]
    for s in truth.steps:
        print(f"{s['side']:6s} {s['t'] - t0:8.3f} {s['x']:7.3f} {s['y']:7.3f} {s['step_length']:7.3f} "
              f"{s['stride_length']:7.3f} {s['step_time']:7.3f} {s['step_width']:7.3f}")
    print(f"\nplot: {out / PLOT_FILE}")
    print(f"shipped copy for tests: {SHIPPED}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
