"""Joint-GLS calibration: accuracy tables and solve time, on simulator recordings.

1. Accuracy, GLS vs the conventional eq. 12 + 13 (pairwise, as the paper's line
   layout: lidar1-lidar2 and lidar1-lidar3 calibrated separately), on the
   simulator's calibration presets through the full path (scans -> cylinder
   detection -> capture -> solve): triangle (m = 5) and line (5 + 5 positions),
   paper and harsh noise, configured radius exact and 1 mm below the real one;
   RMS over seeds of d12, d13, alpha and each sensor's (x, y, yaw).
2. With --nees K / --redraws M: NEES and per-component bias and spread, before
   (eq. 19 normals from the noisy points) and after (ray normals), default and
   known radius: over K full-path recordings and over M solver-alone redraws of
   the simulator's noise on the exact capture (the long version of
   test_multi_calib_nees).  --dense-sizes 0 skips the timing.
3. Time of one GLS step (the O(N_a) Sherman-Morrison/Schur solve) at N_a ~ 1e4,
   3 and 8 sensors, against the dense transcription of eq. 21-22 on random
   subsets of the same points (same answer checked there); the dense time at
   the full N_a is EXTRAPOLATED (it is O(N_a^3) and would take minutes).

Run: python bench/bench_calibration.py [--seeds 8] [--layouts line] [--nees 20] [--redraws 400] [--dense-sizes 1000 2000 3000]
(the defaults take about 1.5 min on an idle 2-core machine)
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import time
from collections.abc import Callable, Iterator, Sequence

import numpy as np

from leg_detector.shared.noise_model import NoiseModel
from lidar_driver.sim.scene import Cylinder, Scenario, SensorSpec, preset
from multi_calib.calibration import SolveSettings, calibrate
from multi_calib.joint_gls import DEFAULT_RADIUS_VAR, StackedPoints, gls_step, linearise
from multi_calib.testing.accuracy import geometry_errors, pose_errors
from multi_calib.testing.joint_gls_dense import dense_step
from multi_calib.testing.sim_capture import (
    HARSH_NOISE,
    PAPER_NOISE,
    SimCapture,
    capture_preset,
    capture_scenario,
    exact_capture,
    redraw_noise,
)

NOISES = {"paper (0.001 d, 0.001 deg)": PAPER_NOISE, "harsh (0.002 d, 0.1 deg)": HARSH_NOISE}
HEADER = (f"{'method':>13} | d12 mm | d13 mm | alpha deg | lidar2 x mm  y mm  yaw deg | "
          f"lidar3 x mm  y mm  yaw deg")


def accuracy_table(layout: str, noise: NoiseModel, tape_error: float, seeds: int) -> list[str]:
    """RMS errors of the conventional method and of the GLS told what is known
    (R_r = (0.01 mm)^2 for an exact radius, the default (1 mm)^2 with a tape
    error), the conv / GLS ratio and the paired t of (GLS^2 - conv^2) (< 0:
    GLS better; |t| > 2 is significant at these seed counts)."""
    settings = SolveSettings(radius_var=1e-10) if tape_error == 0.0 else SolveSettings()
    rows: dict[str, list[np.ndarray]] = {"GLS": [], "conventional": []}
    failed = 0
    for seed in range(seeds):
        try:
            cap = capture_preset(layout, noise, seed, tape_error)
            init, res = calibrate(cap.positions, cap.sensors, "lidar1", cap.radius, settings)
        except ValueError as exc:
            failed += 1
            print(f"   seed {seed}: {exc}")
            continue
        for name, est in (("GLS", res.poses), ("conventional", init.poses)):
            g = list(geometry_errors(est, cap.truth, "lidar1").values())
            p = [pose_errors(est, cap.truth)[s] for s in res.solved_sensors]
            rows[name].append(np.concatenate([g, *p]))
    scale = np.array([1e3, 1e3, np.rad2deg(1.0)] * 3)
    out = [HEADER + f"   (GLS R_r = {settings.radius_var:.0e} m^2)"]
    rms = {}
    for name, e in rows.items():
        rms[name] = np.sqrt((np.array(e) ** 2).mean(axis=0)) * scale
        r = rms[name]
        out.append(f"{name:>13} | {r[0]:6.3f} | {r[1]:6.3f} | {r[2]:9.4f} | "
                   f"{r[3]:10.3f} {r[4]:5.3f} {r[5]:8.4f} | {r[6]:10.3f} {r[7]:5.3f} {r[8]:8.4f}")
    ratio = rms["conventional"] / rms["GLS"]
    out.append(f"{'conv / GLS':>13} | {ratio[0]:6.2f} | {ratio[1]:6.2f} | {ratio[2]:9.2f} | "
               f"{ratio[3]:10.2f} {ratio[4]:5.2f} {ratio[5]:8.2f} | {ratio[6]:10.2f} {ratio[7]:5.2f} {ratio[8]:8.2f}"
               + (f" ({failed} seeds failed)" if failed else ""))
    diff = np.array(rows["GLS"]) ** 2 - np.array(rows["conventional"]) ** 2
    t = diff.mean(axis=0) / (diff.std(axis=0, ddof=1) / np.sqrt(diff.shape[0]))
    out.append(f"{'paired t':>13} | {t[0]:6.1f} | {t[1]:6.1f} | {t[2]:9.1f} | "
               f"{t[3]:10.1f} {t[4]:5.1f} {t[5]:8.1f} | {t[6]:10.1f} {t[7]:5.1f} {t[8]:8.1f}")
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


def subset(pts: StackedPoints, rows: np.ndarray) -> StackedPoints:
    return StackedPoints(*(getattr(pts, f.name)[rows] for f in dataclasses.fields(StackedPoints)))


def best_time(fn: Callable[[], object], reps: int) -> float:
    times = []
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def timing(cap: SimCapture, dense_sizes: Sequence[int]) -> list[str]:
    """One GLS step (Sherman-Morrison + Schur, O(N_a)) at the full N_a, and the
    dense eq. 21-22 (O(N_a^3)) on random subsets of the same points (the sparse
    step on the same subset checks the answer); the dense time at the full N_a
    is extrapolated with the exponent fitted to those sizes."""
    sensors = cap.sensors
    t = time.perf_counter()
    init, res = calibrate(cap.positions, sensors, "lidar1", cap.radius)
    t_solve = time.perf_counter() - t
    obs = [o for p in cap.positions for o in p.observations]
    pts = StackedPoints.build(obs, init.positions, sensors, "lidar1")
    th = np.array([init.poses[s].yaw for s in sensors[1:]])
    tr = np.array([init.poses[s].translation for s in sensors[1:]])
    m, ns, n_a = len(init.positions), len(sensors) - 1, pts.points.shape[0]

    def sparse(p: StackedPoints) -> np.ndarray:
        step = gls_step(linearise(p, init.centres, th, tr, cap.radius), p, m, ns, DEFAULT_RADIUS_VAR)
        return np.concatenate([step.x_c.ravel(), step.x_s])

    t_sparse = best_time(lambda: sparse(pts), 5)
    out = [f"{len(sensors)} sensors, m = {m}, N_a = {n_a}: full calibration (init + GLS + bias "
           f"correction) {t_solve * 1e3:.0f} ms ({res.iterations} iterations); one sparse GLS step "
           f"{t_sparse * 1e3:.2f} ms"]
    rng = np.random.default_rng(0)
    sizes, dense_times = [], []
    for size in (s for s in dense_sizes if s < n_a):
        sub = subset(pts, np.sort(rng.choice(n_a, size, replace=False)))
        t = time.perf_counter()
        x_dense = dense_step(sub, init.centres, th, tr, cap.radius, DEFAULT_RADIUS_VAR)[0]
        t_d = time.perf_counter() - t
        x_sparse = sparse(sub)
        t_s = best_time(lambda: sparse(sub), 5)
        sizes.append(size)
        dense_times.append(t_d)
        out.append(f"   N_a = {size:5d}: dense {t_d * 1e3:8.1f} ms, sparse {t_s * 1e3:6.2f} ms, ratio "
                   f"{t_d / t_s:7.0f}x, max |x_sparse - x_dense| = {np.abs(x_sparse - x_dense).max():.1e} "
                   f"(|x| = {np.abs(x_dense).max():.1e})")
    if len(sizes) >= 2:
        slope, intercept = np.polyfit(np.log(sizes), np.log(dense_times), 1)
        t_full = float(np.exp(intercept) * n_a ** slope)
        t_cubic = dense_times[-1] * (n_a / sizes[-1]) ** 3
        out.append(f"   dense at N_a = {n_a} EXTRAPOLATED (not run): fitted exponent {slope:.2f} -> "
                   f"{t_full:.1f} s, ratio {t_full / t_sparse:.0f}x; cubic law from N_a = {sizes[-1]} -> "
                   f"{t_cubic:.1f} s, ratio {t_cubic / t_sparse:.0f}x")
    return out


NEES_SETTINGS = {
    "default R_r, eq. 19 normals (before)": SolveSettings(ray_normal=False),
    "default R_r, ray normals": SolveSettings(),
    "known radius, eq. 19 normals (before)": SolveSettings(radius_var=1e-10, ray_normal=False),
    "known radius, ray normals": SolveSettings(radius_var=1e-10),
}


def nees_summary(errors: Sequence[np.ndarray], covs: Sequence[np.ndarray]) -> str:
    """Mean NEES (chi-square 6 dof: 6 +- sqrt(12 / n)) and per component (theta, Tx, Ty per
    solved sensor) the mean of e / sd (0 +- 1 / sqrt(n)) and sqrt(mean (e / sd)^2) (1 +- 1 / sqrt(2n))."""
    e, p = np.array(errors), np.array(covs)
    n = len(e)
    nees = np.einsum("ki,kij,kj->k", e, np.linalg.inv(p), e)
    z = e / np.sqrt(np.einsum("kii->ki", p))
    return (f"NEES {nees.mean():5.2f} (6 +- {np.sqrt(12 / n):.2f}) | mean e/sd "
            f"{' '.join(f'{v:+.2f}' for v in z.mean(axis=0))} (+- {1 / np.sqrt(n):.2f}) | rms e/sd "
            f"{' '.join(f'{v:.2f}' for v in np.sqrt((z ** 2).mean(axis=0)))}")


def _nees_rows(captures: Callable[[int], tuple[Sequence, SimCapture]], count: int) -> dict[str, str]:
    acc: dict[str, tuple[list, list]] = {k: ([], []) for k in NEES_SETTINGS}
    for i in range(count):
        positions, cap = captures(i)
        for name, settings in NEES_SETTINGS.items():
            _, res = calibrate(positions, cap.sensors, "lidar1", cap.radius, settings)
            acc[name][0].append(np.concatenate([pose_errors(res.poses, cap.truth)[s][[2, 0, 1]]
                                                for s in res.solved_sensors]))
            acc[name][1].append(res.covariance)
    return {name: nees_summary(*v) for name, v in acc.items()}


def nees_table(seeds: int, redraws: int) -> Iterator[str]:
    """Per layout and noise model, before (eq. 19 normals) and after (ray normals):
    the full path over ``seeds`` recordings (seeds 100...), and the solver alone over
    ``redraws`` redraws of the simulator's measurement noise on the exact capture."""
    for layout in ("triangle", "line"):
        for nname, noise in NOISES.items():
            def full(i: int, noise: NoiseModel = noise) -> tuple[Sequence, SimCapture]:
                cap = capture_preset(layout, noise, 100 + i)
                return cap.positions, cap

            exact = exact_capture(layout, noise)
            rng = np.random.default_rng(7)
            kinds = (("full path", full, seeds),
                     ("solver alone", lambda i: (redraw_noise(exact, noise, rng), exact), redraws))
            for kind, source, count in kinds:
                if not count:
                    continue
                yield f"{layout} / {nname} / {kind}, n = {count}"
                yield from (f"  {name:40} {row}" for name, row in _nees_rows(source, count).items())


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=8, help="recordings per accuracy table (0 = no tables)")
    ap.add_argument("--nees", type=int, default=0, help="recordings per NEES row (0 = none; CI runs 6)")
    ap.add_argument("--redraws", type=int, default=0,
                    help="solver-alone noise redraws per NEES row (0 = none; CI runs 120)")
    ap.add_argument("--dense-sizes", type=int, nargs="*", default=[1000, 2000, 3000],
                    help="N_a of the dense eq. 21-22 runs (none = skip the dense comparison)")
    ap.add_argument("--layouts", nargs="*", choices=("triangle", "line"), default=["triangle", "line"],
                    help="layouts of the accuracy tables")
    args = ap.parse_args()
    layouts = [(n, lay) for n, lay in (("triangle (m = 5)", "triangle"), ("line (5 + 5 positions, pairwise)", "line"))
               if lay in args.layouts]
    for tape in (0.0, 0.001) if args.seeds else ():
        for lname, layout in layouts:
            for nname, noise in NOISES.items():
                print(f"\n== {lname}, noise {nname}, real radius {tape * 1e3:.0f} mm above the given, "
                      f"RMS over {args.seeds} simulator recordings", flush=True)
                print("\n".join(accuracy_table(layout, noise, tape, args.seeds)), flush=True)
    if args.nees or args.redraws:
        print("\n== NEES (full path: recordings; solver alone: noise redraws on the exact capture)", flush=True)
        for line in nees_table(args.nees, args.redraws):
            print(line, flush=True)
    if args.dense_sizes == [0]:
        return
    print("\n== solve time, N_a ~ 1e4 (simulator captures, harsh noise)", flush=True)
    triangle = preset("triangle", "calib", range_noise_per_m=0.002, angle_noise_deg=0.1, hold=10.0)
    print("\n".join(timing(capture_scenario(triangle, HARSH_NOISE), args.dense_sizes)), flush=True)
    print("\n".join(timing(capture_scenario(ring_scenario(8, 1.6), HARSH_NOISE), args.dense_sizes)), flush=True)


if __name__ == "__main__":
    main()
