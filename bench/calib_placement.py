"""Where to put the calibration cylinder in the line layout: the predicted 1-sigma of
d12, d13 and alpha (paper Table 4 quantities) from the covariance the joint GLS
reports, (H^T Q^-1 H)^-1 (eq. 21-23), propagated through the geometry, for
candidate placements and hold times.

The capture is noise-free (every point on the cylinder, the same rays a noisy
sensor would use) with the noise model's covariances, so the solve sits at the
truth and the reported covariance is the design's prediction, with no draw.
Then optionally (--check K) the same placement is run through the full path
on K noisy recordings and the RMS error against truth is printed beside it.

Run: python bench/calib_placement.py [--check 0] [--noise paper|harsh]

With --effects: the predicted per-sensor 1-sigma of position and yaw under the realistic
noise (R_d = 0.0015 d, R_phi = 0.05 deg) with the default range model (bias and scale per
sensor), for placements of both layouts with 5 to 15 positions, and the same less the share of
the range scale common to all sensors (unobservable; what a known length would leave).
"""
from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Sequence

import numpy as np

from leg_detector.shared.frames import Pose2D, rotation, wrap_angle
from leg_detector.shared.noise_model import NoiseModel
from lidar_driver.sim.scene import preset
from multi_calib.calibration import SolveSettings, calibrate
from multi_calib.testing.accuracy import geometry_errors, relative_geometry
from multi_calib.testing.sim_capture import HARSH_NOISE, PAPER_NOISE, capture_scenario

Placement = tuple[tuple[float, float], ...]


def mirrored(left: Sequence[tuple[float, float]]) -> Placement:
    """Positions between lidar2 (x = 3.3) and lidar1 (x = 10), mirrored to the lidar1-lidar3
    pair (x -> 20 - x), as a user would repeat them at the other pair."""
    return tuple(left) + tuple((20.0 - x, y) for x, y in left)


PLACEMENTS: dict[str, Placement] = {
    "preset before (3 in the lens)": mirrored([(6.25, -0.8), (7.05, -0.8), (6.65, 0.6)]),
    "3, wider triangle": mirrored([(5.9, -0.6), (7.4, -0.6), (6.65, 1.0)]),
    "4, square in the lens": mirrored([(6.0, -0.6), (7.3, -0.6), (6.0, 0.8), (7.3, 0.8)]),
    "4, near each sensor": mirrored([(4.6, 0.2), (5.0, 1.0), (8.3, 0.2), (8.7, 1.0)]),
    "5, spread": mirrored([(5.0, -0.4), (6.65, -0.6), (8.3, -0.4), (5.6, 1.0), (7.7, 1.0)]),
    "6, two rows": mirrored([(5.2, -0.5), (6.65, -0.5), (8.1, -0.5), (5.2, 0.9), (6.65, 0.9), (8.1, 0.9)]),
    "6, two rows, near sensors": mirrored([(4.8, -0.4), (6.65, -0.4), (8.5, -0.4), (5.2, 1.0), (6.65, 1.1),
                                            (8.1, 1.0)]),
    "4, two near each sensor": mirrored([(5.0, -0.3), (5.0, 0.9), (8.3, -0.3), (8.3, 0.9)]),
    "4, near each, both sides": mirrored([(5.0, -1.7), (5.0, 0.5), (8.3, -1.7), (8.3, 0.5)]),
    "5, near each + middle": mirrored([(5.0, -0.3), (5.0, 0.9), (6.65, 0.3), (8.3, -0.3), (8.3, 0.9)]),
    "6, near each, both sides": mirrored([(5.0, -1.7), (5.0, 0.5), (6.65, -1.7), (6.65, 0.5), (8.3, -1.7),
                                           (8.3, 0.5)]),
    "4, cross: 2 on the line, 2 off": mirrored([(5.7, -1.0), (7.6, -1.0), (6.65, -1.8), (6.65, 0.6)]),
    "4, diamond": mirrored([(5.7, -1.0), (7.6, -1.0), (6.65, -1.8), (6.65, 0.2)]),
    "5, cross + middle": mirrored([(5.7, -1.0), (7.6, -1.0), (6.65, -1.8), (6.65, 0.6), (6.65, -1.0)]),
    "4, cross 2.2 m": mirrored([(5.5, -1.0), (7.8, -1.0), (6.65, -1.8), (6.65, 0.6)]),
    "4, staggered near the line": mirrored([(5.7, -1.6), (5.7, -0.4), (7.6, -1.6), (7.6, -0.4)]),
    "4, search 4.6 m": mirrored([(5.7, -1.4), (5.7, -0.6), (7.3, 1.0), (7.7, -1.0)]),
    "5, search 4.6 m": mirrored([(5.7, -1.4), (5.7, -0.6), (6.1, -1.8), (7.3, 1.0), (7.7, -1.0)]),
    "4, S2 line ends + front": mirrored([(5.7, -1.0), (7.6, -1.0), (5.9, 0.8), (7.4, 0.8)]),
    "4, S4 line ends, front, back": mirrored([(5.7, -1.0), (7.6, -1.0), (5.9, 0.8), (7.4, -1.8)]),
    "4, S5": mirrored([(5.7, -1.4), (5.7, -0.6), (7.4, 0.8), (7.6, -1.0)]),
    "4, S6 front pair": mirrored([(5.7, -1.0), (7.6, -1.0), (6.0, 1.0), (7.3, 1.0)]),
    "4, far off the line": mirrored([(5.6, -0.2), (7.7, -0.2), (5.6, 1.6), (7.7, 1.6)]),
}


def predicted_sd(truth: dict[str, Pose2D], cov: np.ndarray, solved: Sequence[str]) -> np.ndarray:
    """1-sigma of (d12, d13, alpha) from the (theta, Tx, Ty) covariance, by a numerical Jacobian."""
    others = [s for s in truth if s != "lidar1"]

    def geom(x: np.ndarray) -> np.ndarray:
        poses = dict(truth)
        for j, s in enumerate(solved):
            th, tx, ty = x[3 * j:3 * j + 3]
            poses[s] = Pose2D(tx, ty, th)
        g = relative_geometry(poses, "lidar1", others)
        a, b = (poses[s].translation - poses["lidar1"].translation for s in others[:2])
        # alpha signed (the line layout's alpha is 180 deg, where |wrap| has a kink)
        ang = np.arctan2(a[0] * b[1] - a[1] * b[0], a @ b)
        return np.array([g[f"d_lidar1_{s}"] for s in others] + [wrap_angle(float(ang - ref))])

    x0 = np.concatenate([[truth[s].yaw, truth[s].x, truth[s].y] for s in solved])
    ref = 0.0
    ref = float(geom(x0)[-1])
    h = 1e-7
    jac = np.column_stack([(geom(x0 + h * e) - geom(x0 - h * e)) / (2 * h) for e in np.eye(len(x0))])
    return np.sqrt(np.diag(jac @ cov @ jac.T))


def scenario(positions: Placement, noise: NoiseModel, hold: float, seed: int, exact: bool):
    scen = preset("line", "calib", seed=seed, hold=hold,
                  range_noise_per_m=0.0 if exact else noise.range_noise_per_m,
                  angle_noise_deg=0.0 if exact else noise.angle_noise_deg,
                  **({"dropout_prob": 0.0, "stamp_jitter_std": 0.0} if exact else {}))
    cyl = dataclasses.replace(scen.cylinder, positions=positions)
    return dataclasses.replace(scen, cylinder=cyl, duration=cyl.t_end - scen.t0 + 0.5)


def distances(positions: Placement) -> str:
    sens = {"lidar2": (3.3, -1.0), "lidar1": (10.0, -1.0), "lidar3": (16.7, -1.0)}
    far = max(min(np.hypot(x - sx, y - sy) for (sx, sy) in sens.values() if abs(x - sx) < 6.8) for x, y in positions)
    worst = max(sorted(np.hypot(x - sx, y - sy) for (sx, sy) in sens.values())[1] for x, y in positions)
    return f"farthest 2nd-sensor range {worst:.2f} m (nearest {far:.2f} m)"


def position_information(obs_ref, obs_s, pose: Pose2D, centre: np.ndarray) -> np.ndarray:
    """(3, 3) information on (theta, Tx, Ty) of the non-reference sensor from one position
    seen by the reference and by it, with the centre eliminated (Schur complement): the
    eq. 19-23 rows at the truth, weights 1 / q_i (radius known).  Positions add."""
    rows, weights = [], []
    for o, moving in ((obs_ref, False), (obs_s, True)):
        rot = rotation(pose.yaw) if moving else np.eye(2)
        p = o.points @ rot.T + (pose.translation if moving else 0.0)
        u = (p - centre) / np.hypot(*(p - centre).T)[:, None]
        cov = np.einsum("ij,njk,lk->nil", rot, o.covariances, rot)
        q = np.einsum("ni,nij,nj->n", u, cov, u)
        drot = np.array([[0.0, -1.0], [1.0, 0.0]]) @ (o.points @ rot.T).T
        h_s = np.column_stack((np.einsum("ni,in->n", u, drot), u)) if moving else np.zeros((len(u), 3))
        rows.append(np.column_stack((-u, h_s)))
        weights.append(1.0 / q)
    h, w = np.vstack(rows), np.concatenate(weights)
    info = h.T @ (w[:, None] * h)
    a, b, c = info[:2, :2], info[:2, 2:], info[2:, 2:]
    return c - b.T @ np.linalg.solve(a, b)


def search(noise: NoiseModel, max_range: float, counts: Sequence[int], step: float) -> None:
    """The best k positions for the lidar2-lidar1 pair (mirrored to lidar1-lidar3) on a grid
    within ``max_range`` of both sensors and 0.4 m inside the walls, by the predicted
    max(sd d12 / 0.5 mm, sd alpha / 0.01 deg) with 1 s holds (exhaustive over the grid for
    k = 1, then greedy with one swap pass)."""
    from itertools import product
    s2, s1 = np.array([3.3, -1.0]), np.array([10.0, -1.0])
    grid = [(x, y) for x, y in product(np.arange(3.3, 10.01, step), np.arange(-1.8, 2.21, step))
            if np.hypot(x - s2[0], y - s2[1]) <= max_range and np.hypot(x - s1[0], y - s1[1]) <= max_range
            and min(np.hypot(x - s2[0], y - s2[1]), np.hypot(x - s1[0], y - s1[1])) >= 0.8]
    grid = [(round(float(x), 2), round(float(y), 2)) for x, y in grid]
    grid += [p for p in PLACEMENTS["preset before (3 in the lens)"][:3]]
    cap = capture_scenario(scenario(tuple(grid), noise, 1.0, 0, True), noise)
    pose2 = cap.truth["lidar2"]
    spec = cap.scenario.sensor("lidar1")
    to_ref = Pose2D(spec.x, spec.y, spec.yaw).inverse()
    infos, keep = [], []
    for pos in cap.positions:
        by = {o.sensor: o for o in pos.observations}
        if "lidar1" in by and "lidar2" in by:
            infos.append(position_information(by["lidar1"], by["lidar2"], pose2,
                                              to_ref.apply(np.array([grid[pos.index]]))[0]))
            keep.append(grid[pos.index])
    # d12 and alpha from lidar2 alone (alpha's other half, lidar3, mirrors it: sd_alpha = sqrt(2) x)
    vec = pose2.translation - cap.truth["lidar1"].translation
    dist = float(np.hypot(*vec))
    g_d = np.array([0.0, *(vec / dist)])
    g_a = np.array([0.0, -vec[1], vec[0]]) / dist ** 2

    def score(idx: Sequence[int]) -> tuple[float, float, float]:
        info = sum(infos[i] for i in idx)
        if np.linalg.cond(info) > 1e12:
            return np.inf, np.inf, np.inf
        cov = np.linalg.inv(info)
        sd_d, sd_a = np.sqrt(g_d @ cov @ g_d), np.sqrt(2.0 * g_a @ cov @ g_a)
        return max(sd_d / 5e-4, np.rad2deg(sd_a) / 0.01), sd_d, sd_a

    pre = [keep.index(p) for p in PLACEMENTS["preset before (3 in the lens)"][:3] if p in keep]
    if len(pre) == 3:
        _, sd_d, sd_a = score(pre)
        print(f"check, the old preset from the summed information: sd d12 {sd_d * 1e3:.2f} mm, alpha "
              f"{np.rad2deg(sd_a):.4f} deg (the full solve's covariance: 0.47 mm, 0.0193 deg)")
    print(f"search: {len(keep)} grid positions within {max_range} m of lidar2 and lidar1 ({step} m grid)")
    for k in counts:
        chosen: list[int] = []
        for _ in range(k):
            rest = [i for i in range(len(keep)) if i not in chosen]
            chosen.append(min(rest, key=lambda i: score(chosen + [i])[0]) if len(chosen) >= 1 else
                          min(rest, key=lambda i: np.trace(infos[i]) * -1))
        for _ in range(2):
            for j in range(k):
                rest = [i for i in range(len(keep)) if i not in chosen]
                best = min(rest + [chosen[j]], key=lambda i: score(chosen[:j] + [i] + chosen[j + 1:])[0])
                chosen[j] = best
        f, sd_d, sd_a = score(chosen)
        print(f"  k = {k}: {sorted(keep[i] for i in chosen)} -> sd d12 {sd_d * 1e3:.2f} mm, alpha "
              f"{np.rad2deg(sd_a):.4f} deg (hold 1 s; hold h s divides both by sqrt(h))", flush=True)


def chained(noise: NoiseModel, seeds: int) -> None:
    """The line preset calibrated with the reference at one end (lidar2): lidar3 is reached only
    through lidar1, so per-pair errors chain.  RMS over ``seeds`` recordings of the error of
    d(lidar2, lidar3) (the chain's length) and of lidar3's pose, GLS vs conventional."""
    from multi_calib.testing.accuracy import pose_errors
    from multi_calib.testing.sim_capture import capture_preset
    rows: dict[str, list] = {"GLS": [], "conventional": []}
    for seed in range(seeds):
        cap = capture_preset("line", noise, seed)
        spec = {s.name: s for s in cap.scenario.sensors}
        world = {n: Pose2D(v.x, v.y, v.yaw) for n, v in spec.items()}
        truth = {n: world["lidar2"].inverse().compose(p) for n, p in world.items()}
        init, res = calibrate(cap.positions, cap.sensors, "lidar2", cap.radius, SolveSettings(radius_var=1e-10))
        for name, est in (("GLS", res.poses), ("conventional", init.poses)):
            d = float(np.hypot(*est["lidar3"].translation)) - float(np.hypot(*truth["lidar3"].translation))
            rows[name].append([d, *pose_errors(est, truth)["lidar3"]])
    for name, e in rows.items():
        r = np.sqrt((np.array(e) ** 2).mean(axis=0))
        print(f"chained (reference lidar2), {name:12}: d23 {r[0] * 1e3:.2f} mm, lidar3 x {r[1] * 1e3:.2f} y "
              f"{r[2] * 1e3:.2f} mm yaw {np.rad2deg(r[3]):.4f} deg (RMS over {seeds})")


EFFECT_PLACEMENTS: dict[str, tuple[str, Placement]] = {
    "triangle preset (5)": ("triangle", ((1.0, 0.3), (2.4, -0.4), (3.9, 0.5), (1.8, 0.9), (3.2, -0.7))),
    "triangle 9, grid": ("triangle", tuple((x, y) for x in (0.8, 2.4, 4.0) for y in (-0.7, 0.3, 1.2))),
    "triangle 15, grid": ("triangle", tuple((x, y) for x in (0.4, 1.4, 2.4, 3.4, 4.4) for y in (-0.8, 0.2, 1.2))),
    "line preset (5 per pair)": ("line", mirrored([(5.7, -1.4), (5.7, -0.6), (6.1, -1.8), (7.3, 1.0), (7.7, -1.0)])),
    "line 9 per pair, 3 rows": ("line", mirrored([(x, y) for x in (5.6, 6.65, 7.7) for y in (-1.8, -0.4, 1.0)])),
    "line 12 per pair, 4 rows": ("line", mirrored([(x, y) for x in (5.6, 6.65, 7.7) for y in (-1.8, -1.0, 0.0, 1.4)])),
}


def effects_design(hold: float) -> None:
    """Predicted 1-sigma per sensor with the default range model under the realistic noise."""
    noise = NoiseModel(0.0015, 0.05)
    model = SolveSettings().range_model
    print(f"realistic noise (R_d = 0.0015 d, R_phi = 0.05 deg), default range model (bias sd "
          f"{model.bias_sigma * 1e3:g} mm, scale sd {model.scale_sigma * 100:g} %), hold {hold:g} s: predicted "
          "1-sigma position mm / yaw deg per solved sensor [less the common-scale share]")
    for name, (layout, pos) in EFFECT_PLACEMENTS.items():
        scen = preset(layout, "calib", hold=hold, range_noise_per_m=0.0, angle_noise_deg=0.0, dropout_prob=0.0,
                      stamp_jitter_std=0.0)
        cyl = dataclasses.replace(scen.cylinder, positions=pos)
        scen = dataclasses.replace(scen, cylinder=cyl, duration=cyl.t_end - scen.t0 + 0.5)
        cap = capture_scenario(scen, noise)
        _, res = calibrate(cap.positions, cap.sensors, "lidar1", cap.radius)
        share = model.scale_sigma / np.sqrt(len(cap.sensors))
        cells = []
        for s in res.solved_sensors:
            cov = res.pose_covariance(s)
            t = cap.truth[s]
            total = float(np.sqrt(cov[0, 0] + cov[1, 1]))
            rest = float(np.sqrt(max(cov[0, 0] + cov[1, 1] - share ** 2 * (t.x ** 2 + t.y ** 2), 0.0)))
            cells.append(f"{s} {total * 1e3:5.2f} mm {np.degrees(np.sqrt(cov[2, 2])):.3f} deg [{rest * 1e3:5.2f} mm]")
        print(f"  {name:28s} {len(cap.positions):2d} positions: " + " | ".join(cells), flush=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--noise", choices=("paper", "harsh"), default="paper")
    ap.add_argument("--holds", type=float, nargs="*", default=[1.0, 2.0])
    ap.add_argument("--check", type=int, default=0, help="noisy full-path recordings per row (0 = none)")
    ap.add_argument("--only", nargs="*", default=None, help="placement names (substring match)")
    ap.add_argument("--search", type=float, nargs="*", default=None,
                    help="max ranges (m): search the grid for the best 3-6 positions per pair")
    ap.add_argument("--chain", type=int, default=0, help="recordings of the line preset with the reference at "
                    "one end (lidar2), GLS vs conventional")
    ap.add_argument("--effects", action="store_true", help="predicted 1-sigma with the range model under the "
                    "realistic noise, for placements with 5-15 positions (both layouts)")
    args = ap.parse_args()
    if args.effects:
        effects_design(args.holds[0])
        return
    noise = PAPER_NOISE if args.noise == "paper" else HARSH_NOISE
    if args.chain:
        chained(noise, args.chain)
        return
    if args.search:
        for max_range in args.search:
            search(noise, max_range, (3, 4, 5, 6), 0.4)
        return
    settings = SolveSettings(radius_var=1e-10)
    print(f"line layout, {args.noise} noise, known radius: predicted 1-sigma d12 mm / d13 mm / alpha deg "
          f"from (H^T Q^-1 H)^-1; goal 0.5 mm / 0.01 deg (RMS)")
    for name, pos in PLACEMENTS.items():
        if args.only and not any(o in name for o in args.only):
            continue
        for hold in args.holds:
            cap = capture_scenario(scenario(pos, noise, hold, 0, True), noise)
            _, res = calibrate(cap.positions, cap.sensors, "lidar1", cap.radius, settings)
            sd = predicted_sd(cap.truth, res.covariance, res.solved_sensors)
            line = (f"{name:32} hold {hold:3.1f} s: {sd[0] * 1e3:5.2f} / {sd[1] * 1e3:5.2f} / "
                    f"{np.rad2deg(sd[2]):6.4f}   {distances(pos)}")
            if args.check:
                errs, failed = [], 0
                for seed in range(args.check):
                    try:
                        c = capture_scenario(scenario(pos, noise, hold, seed, False), noise)
                        _, r = calibrate(c.positions, c.sensors, "lidar1", c.radius, settings)
                    except ValueError:
                        failed += 1
                        continue
                    errs.append(list(geometry_errors(r.poses, c.truth, "lidar1").values()))
                rms = np.sqrt((np.array(errs) ** 2).mean(axis=0))
                line += (f" | full path RMS over {len(errs)}: {rms[0] * 1e3:5.2f} / {rms[1] * 1e3:5.2f} / "
                         f"{np.rad2deg(rms[2]):6.4f}" + (f" ({failed} failed)" if failed else ""))
            print(line, flush=True)


if __name__ == "__main__":
    main()
