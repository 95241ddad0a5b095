"""Joint-GLS calibration: accuracy tables and solve time, on simulator recordings.

1. Accuracy, GLS vs the conventional eq. 12 + 13 (pairwise, as the paper's line
   layout: lidar1-lidar2 and lidar1-lidar3 calibrated separately), on the
   simulator's calibration presets through the full path (scans -> cylinder
   detection -> capture -> solve): triangle (m = 5) and line (3 + 3 positions),
   paper and harsh noise, configured radius exact and 1 mm below the real one;
   RMS over seeds of d12, d13, alpha and each sensor's (x, y, yaw).
2. Time of one GLS step (the O(N_a) Sherman-Morrison/Schur solve) against the
   dense transcription of eq. 21-22 on the same linearisation, N_a ~ 1e4, for
   3 and 8 sensors; same answer checked; the ratio printed (goal >= 100x).

Run: python bench/bench_calibration.py [--seeds 12] [--skip-dense]
"""
from __future__ import annotations

import argparse
import math
import time

import numpy as np

from leg_detector.noise_model import NoiseModel
from lidar_driver.sim_scene import Cylinder, Scenario, SensorSpec, preset
from multi_calib.accuracy import geometry_errors, pose_errors
from multi_calib.calibration import calibrate
from multi_calib.joint_gls import StackedPoints, gls_step, linearise
from multi_calib.joint_gls_dense import dense_step
from multi_calib.sim_capture import HARSH_NOISE, PAPER_NOISE, SimCapture, capture_preset, capture_scenario

NOISES = {"paper (0.001 d, 0.001 deg)": PAPER_NOISE, "harsh (0.002 d, 0.1 deg)": HARSH_NOISE}
HEADER = (f"{'method':>13} | d12 mm | d13 mm | alpha deg | lidar2 x mm  y mm  yaw deg | "
          f"lidar3 x mm  y mm  yaw deg")


def accuracy_table(layout: str, noise: NoiseModel, tape_error: float, seeds: int) -> list[str]:
    rows: dict[str, list[np.ndarray]] = {"GLS": [], "conventional": []}
    failed = 0
    for seed in range(seeds):
        try:
            cap = capture_preset(layout, noise, seed, tape_error)
            init, res = calibrate(cap.positions, cap.sensors, "lidar1", cap.radius)
        except ValueError as exc:
            failed += 1
            print(f"   seed {seed}: {exc}")
            continue
        for name, est in (("GLS", res.poses), ("conventional", init.poses)):
            g = list(geometry_errors(est, cap.truth, "lidar1").values())
            p = [pose_errors(est, cap.truth)[s] for s in res.solved_sensors]
            rows[name].append(np.concatenate([g, *p]))
    scale = np.array([1e3, 1e3, np.rad2deg(1.0)] * 3)
    out = [HEADER]
    rms = {}
    for name, e in rows.items():
        rms[name] = np.sqrt((np.array(e) ** 2).mean(axis=0)) * scale
        r = rms[name]
        out.append(f"{name:>13} | {r[0]:6.3f} | {r[1]:6.3f} | {r[2]:9.4f} | "
                   f"{r[3]:10.3f} {r[4]:5.3f} {r[5]:8.4f} | {r[6]:10.3f} {r[7]:5.3f} {r[8]:8.4f}")
    ratio = rms["conventional"] / rms["GLS"]
    out.append(f"{'conv / GLS':>13} | {ratio[0]:6.2f} | {ratio[1]:6.2f} | {ratio[2]:9.2f} |"
               + (f" ({failed} seeds failed)" if failed else ""))
    return out


def ring_scenario(n: int, hold: float) -> Scenario:
    """n sensors on a 3 m circle facing inwards, the cylinder at 12 positions inside."""
    sensors = [SensorSpec(f"lidar{i + 1}", 3.0 * math.cos(a), 3.0 * math.sin(a), a + math.pi + 0.1,
                          phase=0.013 * i, range_noise_per_m=0.002, angle_noise_deg=0.1)
               for i, a in enumerate(np.arange(n) * 2 * math.pi / n)]
    rng = np.random.default_rng(0)
    spots = tuple(map(tuple, rng.uniform(-1.5, 1.5, size=(12, 2))))
    cyl = Cylinder(0.10, spots, t_start=1_700_000_000.5, hold=hold)  # type: ignore[arg-type]
    return Scenario(sensors, "lidar1", cylinder=cyl, t0=1_700_000_000.0,
                    duration=cyl.t_end - 1_700_000_000.0 + 0.5)


def timing(cap: SimCapture, skip_dense: bool) -> str:
    obs = [o for p in cap.positions for o in p.observations]
    sensors = cap.sensors
    t = time.perf_counter()
    init, res = calibrate(cap.positions, sensors, "lidar1", cap.radius)
    t_solve = time.perf_counter() - t
    pts = StackedPoints.build(obs, init.positions, sensors, "lidar1")
    solved = sensors[1:]
    th = np.array([init.poses[s].yaw for s in solved])
    tr = np.array([init.poses[s].translation for s in solved])
    m, ns = len(init.positions), len(solved)
    reps = 5
    t = time.perf_counter()
    for _ in range(reps):
        step = gls_step(linearise(pts, init.centres, th, tr, cap.radius), pts, m, ns, 0.01)
    t_sparse = (time.perf_counter() - t) / reps
    line = (f"{len(sensors)} sensors, m = {m}, N_a = {pts.points.shape[0]}: full calibration "
            f"(init + GLS + bias correction) {t_solve * 1e3:.0f} ms ({res.iterations} iterations); "
            f"one GLS step {t_sparse * 1e3:.2f} ms")
    if skip_dense:
        return line + "; dense skipped"
    t = time.perf_counter()
    x_dense, _ = dense_step(pts, init.centres, th, tr, cap.radius, 0.01)
    t_dense = time.perf_counter() - t
    diff = np.abs(np.concatenate([step.x_c.ravel(), step.x_s]) - x_dense).max()
    return line + (f", dense eq. 21-22 {t_dense:.2f} s; max |x_sparse - x_dense| = {diff:.2e}; "
                   f"ratio {t_dense / t_sparse:.0f}x")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=12)
    ap.add_argument("--skip-dense", action="store_true")
    ap.add_argument("--skip-accuracy", action="store_true")
    args = ap.parse_args()
    if not args.skip_accuracy:
        for tape in (0.0, 0.001):
            for lname, layout in (("triangle (m = 5)", "triangle"), ("line (3 + 3 positions, pairwise)", "line")):
                for nname, noise in NOISES.items():
                    print(f"\n== {lname}, noise {nname}, real radius {tape * 1e3:.0f} mm above the given, "
                          f"RMS over {args.seeds} simulator recordings", flush=True)
                    print("\n".join(accuracy_table(layout, noise, tape, args.seeds)), flush=True)
    print("\n== solve time, N_a ~ 1e4 (simulator captures, harsh noise)")
    print(timing(capture_scenario(preset("triangle", "calib", range_noise_per_m=0.002, angle_noise_deg=0.1,
                                         hold=10.0), HARSH_NOISE), args.skip_dense), flush=True)
    print(timing(capture_scenario(ring_scenario(8, 1.6), HARSH_NOISE), args.skip_dense), flush=True)


if __name__ == "__main__":
    main()
