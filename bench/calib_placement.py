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
"""
from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Sequence

import numpy as np

from leg_detector.frames import Pose2D, wrap_angle
from leg_detector.noise_model import NoiseModel
from lidar_driver.sim_scene import preset
from multi_calib.accuracy import geometry_errors, relative_geometry
from multi_calib.calibration import SolveSettings, calibrate
from multi_calib.sim_capture import HARSH_NOISE, PAPER_NOISE, capture_scenario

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


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--noise", choices=("paper", "harsh"), default="paper")
    ap.add_argument("--holds", type=float, nargs="*", default=[1.0, 2.0])
    ap.add_argument("--check", type=int, default=0, help="noisy full-path recordings per row (0 = none)")
    ap.add_argument("--only", nargs="*", default=None, help="placement names (substring match)")
    args = ap.parse_args()
    noise = PAPER_NOISE if args.noise == "paper" else HARSH_NOISE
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
