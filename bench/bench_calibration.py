"""Joint-GLS calibration: accuracy tables and solve time.

1. Accuracy (GLS vs the conventional eq. 12 + 13) on analytic cylinder points
   (exact ray/circle intersections + noise), triangle and line layouts, paper
   and harsh noise models, given radius exact and 1 mm off (the paper's r_e);
   RMS over seeds of d12, d13, alpha and each sensor's (x, y, yaw).
2. Time of one GLS step (the O(N_a) Sherman-Morrison/Schur solve) against the
   dense transcription of eq. 21-22 on the same linearisation, N_a ~ 1e4, for
   3 and 8 sensors; same answer checked; the ratio printed (goal >= 100x).

Run: python bench/bench_calibration.py [--seeds 12] [--skip-dense]
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from leg_detector.frames import Pose2D
from leg_detector.noise_model import NoiseModel
from multi_calib.accuracy import geometry_errors, pose_errors
from multi_calib.cylinder_synth import line_layout, synthetic_observations, triangle_layout
from multi_calib.initialisation import initialise
from multi_calib.joint_gls import StackedPoints, gls_step, linearise, solve_extrinsics
from multi_calib.joint_gls_dense import dense_step

R = 0.05
STEP = np.deg2rad(0.45)
NOISES = {"paper (0.001 d, 0.001 deg)": NoiseModel(0.001, 0.001),
          "harsh (0.002 d, 0.1 deg)": NoiseModel(0.002, 0.1)}


def accuracy_table(layout, noise: NoiseModel, tape_error: float, seeds: int) -> list[str]:
    poses, centres, visible = layout()
    ref = "lidar1"
    rows = {"GLS": [], "conventional": []}
    for seed in range(seeds):
        obs = synthetic_observations(poses, centres, R + tape_error, noise, np.random.default_rng(seed),
                                     visible=visible, angle_step=STEP)
        init = initialise(obs, list(poses), ref, R)
        res = solve_extrinsics(obs, init, list(poses), ref, R)
        for name, est in (("GLS", res.poses), ("conventional", init.poses)):
            g = list(geometry_errors(est, poses, ref).values())
            p = [v for s, v in pose_errors(est, poses).items() if s != ref]
            rows[name].append(np.concatenate([g, *p]))
    scale = np.array([1e3, 1e3, np.rad2deg(1.0)] * 3)
    out = [f"{'method':>13} | d12 mm | d13 mm | alpha deg | lidar2 x mm  y mm  yaw deg | lidar3 x mm  y mm  yaw deg"]
    for name, e in rows.items():
        rms = np.sqrt((np.array(e) ** 2).mean(axis=0)) * scale
        out.append(f"{name:>13} | {rms[0]:6.3f} | {rms[1]:6.3f} | {rms[2]:9.4f} | "
                   f"{rms[3]:10.3f} {rms[4]:5.3f} {rms[5]:8.4f} | {rms[6]:10.3f} {rms[7]:5.3f} {rms[8]:8.4f}")
    return out


def ring_layout(n: int) -> tuple[dict[str, Pose2D], np.ndarray]:
    ang = np.arange(n) * 2 * np.pi / n
    poses = {f"lidar{i + 1}": Pose2D(3.0 * np.cos(a), 3.0 * np.sin(a), float(a + np.pi + 0.1)) for i, a in
             enumerate(ang)}
    base = poses["lidar1"].inverse()
    poses = {s: base.compose(p) for s, p in poses.items()}
    rng = np.random.default_rng(0)
    centres = base.apply(rng.uniform(-1.5, 1.5, size=(12, 2)))
    return poses, centres


def timing(n_sensors: int, target: int, skip_dense: bool) -> str:
    if n_sensors == 3:
        poses, centres, _ = triangle_layout()
    else:
        poses, centres = ring_layout(n_sensors)
    probe = synthetic_observations(poses, centres, R, NOISES["harsh (0.002 d, 0.1 deg)"],
                                   np.random.default_rng(1), angle_step=STEP, n_scans=1)
    n_scans = max(1, round(target / sum(o.n_points for o in probe)))
    obs = synthetic_observations(poses, centres, R, NOISES["harsh (0.002 d, 0.1 deg)"],
                                 np.random.default_rng(1), angle_step=STEP, n_scans=n_scans)
    sensors = list(poses)
    init = initialise(obs, sensors, "lidar1", R)
    t = time.perf_counter()
    res = solve_extrinsics(obs, init, sensors, "lidar1", R)
    t_solve = time.perf_counter() - t
    pts = StackedPoints.build(obs, init.positions, sensors, "lidar1")
    solved = sensors[1:]
    th = np.array([init.poses[s].yaw for s in solved])
    tr = np.array([init.poses[s].translation for s in solved])
    m, ns = len(init.positions), len(solved)
    t = time.perf_counter()
    reps = 5
    for _ in range(reps):
        step = gls_step(linearise(pts, init.centres, th, tr, R), pts, m, ns, 0.01)
    t_sparse = (time.perf_counter() - t) / reps
    line = (f"{n_sensors} sensors, m = {m}, N_a = {pts.points.shape[0]}: full sparse solve {t_solve * 1e3:.1f} ms "
            f"({res.iterations} iterations); one step sparse {t_sparse * 1e3:.2f} ms")
    if skip_dense:
        return line + "; dense skipped"
    t = time.perf_counter()
    x_dense, _ = dense_step(pts, init.centres, th, tr, R, 0.01)
    t_dense = time.perf_counter() - t
    diff = np.abs(np.concatenate([step.x_c.ravel(), step.x_s]) - x_dense).max()
    return line + (f", dense eq. 21-22 {t_dense:.2f} s; max |x_sparse - x_dense| = {diff:.2e}; "
                   f"ratio {t_dense / t_sparse:.0f}x")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=12)
    ap.add_argument("--skip-dense", action="store_true")
    args = ap.parse_args()
    for tape in (0.0, 0.001):
        for lname, layout in (("triangle (m = 5)", triangle_layout), ("line (4 + 4 positions, chained)", line_layout)):
            for nname, noise in NOISES.items():
                print(f"\n== {lname}, noise {nname}, given radius off by {tape * 1e3:.0f} mm, "
                      f"RMS over {args.seeds} seeds")
                print("\n".join(accuracy_table(layout, noise, tape, args.seeds)))
    print("\n== solve time, N_a ~ 1e4")
    for n in (3, 8):
        print(timing(n, 10_000, args.skip_dense))


if __name__ == "__main__":
    main()
