"""How long the simulator takes to produce, and to record, one minute of
three-LiDAR data (triangle layout, 720 samples/turn at 10 Hz = 1.3 M rays).

Baseline measured in the same run: the same rays cast one at a time in plain
Python (on a sample of scans, extrapolated), i.e. what vectorisation buys.
"""
from __future__ import annotations

import math
import tempfile
import time
from pathlib import Path

import numpy as np

from lidar_driver.sim.raycast import simulate
from lidar_driver.sim.record import write_recording
from lidar_driver.sim.scene import preset

MINUTE = 60.0


def scalar_cast(ox: float, oy: float, dx: float, dy: float, circles: list, segments: list) -> float:
    best = math.inf
    for cx, cy, r in circles:
        bx, by = ox - cx, oy - cy
        b = dx * bx + dy * by
        disc = b * b - (bx * bx + by * by - r * r)
        if disc >= 0:
            t = -b - math.sqrt(disc)
            if 1e-9 < t < best:
                best = t
    for x1, y1, x2, y2 in segments:
        ex, ey = x2 - x1, y2 - y1
        den = dx * ey - dy * ex
        if abs(den) > 1e-9:
            ax, ay = x1 - ox, y1 - oy
            t, s = (ax * ey - ay * ex) / den, (ax * dy - ay * dx) / den
            if 1e-9 < t < best and 0 <= s <= 1:
                best = t
    return best


def baseline_seconds_per_scan(scen, n_scans: int = 6) -> float:
    sensor = scen.sensors[0]
    bearings = sensor.bearings()
    segs = scen.segments().tolist()
    t0 = time.perf_counter()
    for j in range(n_scans):
        times = scen.t0 + 2.5 + j * 0.1 + sensor.time_increment * np.arange(sensor.samples_per_turn)
        for a, t in zip(bearings, times):
            centres, radii = scen.circles_at(np.array([t]))
            circles = [(c[0], c[1], r) for c, r in zip(centres[0], radii)]
            w = sensor.yaw + a
            scalar_cast(sensor.x, sensor.y, math.cos(w), math.sin(w), circles, segs)
    return (time.perf_counter() - t0) / n_scans


def main() -> None:
    scen = preset("triangle", "walk", "normal", seed=0, duration=MINUTE)
    t0 = time.perf_counter()
    scans = sum(1 for _ in simulate(scen))
    t_sim = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        write_recording(scen, Path(tmp) / "minute", plot=False)
        t_rec = time.perf_counter() - t0
        size = sum(f.stat().st_size for f in (Path(tmp) / "minute").iterdir())
    per_scan_base = baseline_seconds_per_scan(scen)
    rays = scans * scen.sensors[0].samples_per_turn
    print(f"one minute of 3-LiDAR data: {scans} scans, {rays / 1e6:.2f} M rays")
    print(f"  simulate only:            {t_sim:6.2f} s  ({MINUTE / t_sim:6.1f}x real time, "
          f"{rays / t_sim / 1e6:.2f} M rays/s)")
    print(f"  write rosbag2 mcap+truth: {t_rec:6.2f} s  ({MINUTE / t_rec:6.1f}x real time, {size / 1e6:.1f} MB)")
    print(f"  baseline scalar Python:   {per_scan_base * scans:6.2f} s  (extrapolated from "
          f"{per_scan_base * 1e3:.0f} ms/scan)")
    print(f"  ratio baseline / vectorised simulate: {per_scan_base * scans / t_sim:.1f}")


if __name__ == "__main__":
    main()
