#!/usr/bin/env python3
"""Calibration under realistic sensor effects: the conventional method (eq. 12-13),
the paper's joint GLS (poses only), the joint GLS with each sensor's range
bias and scale, and the same told one measured distance between two positions,
against the simulator's truth.

    python bench/bench_calibration_effects.py [--seeds N] [--effects realistic]

Effects (lidar_driver.sim.effects): noise R_d = 0.0015 d, R_phi = 0.05 deg,
mixed pixels, copied edge samples, per-sensor range bias +-10 mm and scale
+-0.2 %, A3 quantisation, incidence noise.  Per layout and method: each solved
sensor's position error (mm) and yaw error (deg), RMS over the seeds, the
reported 1-sigma and NEES, the ratio to the conventional error, whether the issue's
target (<= 2 mm and 0.05 deg per sensor, <= 1/3 of the conventional error where that
exceeds 3 mm) is met, and the floor that a range scale common to all sensors sets
(unobservable with a cylinder).  Each effect alone: --effects paper --effect
range_noise=0.0015 --effect angle_noise=0.05 --effect bias=0.01 (or scale=0.002,
mixed_pixels=0.3, copied_edge=2-3, incidence=0.002, quantisation=a3).
"""
from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from leg_detector.shared.frames import Pose2D
from leg_detector.shared.noise_model import NoiseModel
from lidar_driver.sim.effects import EFFECT_PRESETS, parse_effects
from lidar_driver.sim.raycast import simulate
from lidar_driver.sim.scene import Scenario, preset
from lidar_driver.sim.truth import GroundTruth
from multi_calib.calibration import SolveSettings, calibrate
from multi_calib.joint_gls import NO_RANGE_MODEL, RangeModel
from multi_calib.known_length import KnownDistance
from multi_calib.observation import CalibrationError
from multi_calib.position_capture import BlobTimeline, CapturedPosition
from multi_calib.testing.accuracy import pose_errors
from multi_calib.testing.sim_capture import SimCapture

KNOWN = "GLS + bias and scale + known length"
"""The default solve told the distance between the two captured positions farthest apart,
as a 1 mm tape measures it (the true distance plus N(0, 1 mm))."""
METHODS: dict[str, SolveSettings] = {
    "GLS poses only (paper)": SolveSettings(range_model=NO_RANGE_MODEL),
    "GLS + range bias": SolveSettings(range_model=RangeModel(bias_sigma=0.006)),
    "GLS + bias and scale (default)": SolveSettings(),
    "GLS + bias and scale, wide priors": SolveSettings(range_model=RangeModel(bias_sigma=0.02, scale_sigma=0.003)),
    KNOWN: SolveSettings(),
}


def with_known_distance(cap: SimCapture, rng: np.random.Generator) -> SolveSettings:
    """The default settings and :data:`KNOWN`'s distance for this capture."""
    cyl = cap.scenario.cylinder
    assert cyl is not None
    captured = [p.index for p in cap.positions]
    pairs = [(a, b) for a in captured for b in captured if a < b]
    a, b = max(pairs, key=lambda ab: float(np.hypot(*np.subtract(cyl.positions[ab[0]], cyl.positions[ab[1]]))))
    length = float(np.hypot(*np.subtract(cyl.positions[a], cyl.positions[b]))) + float(rng.normal(0.0, 0.001))
    return SolveSettings(known_distances=(KnownDistance(a, b, length, 0.001),))
TARGET_POSITION, TARGET_YAW = 0.002, np.radians(0.05)
"""The issue's target per sensor (m, rad), and at most a third of the conventional error where that exceeds 3 mm."""


def common_scale_floor(scenario: Scenario, truth: dict[str, Pose2D], reference: str) -> dict[str, float]:
    """Per sensor, the position error (m) a range scale common to all sensors leaves in any
    calibration without a known length: |mean of the sensors' true scales| times its distance
    from the reference (the estimate takes the common scale from a zero-mean prior)."""
    scales = [s.effects.range_scale if s.effects is not None else 0.0 for s in scenario.sensors]
    mean = abs(float(np.mean(scales)))
    return {s: mean * float(np.hypot(p.x, p.y)) for s, p in truth.items() if s != reference}


def capture(scenario: Scenario, noise: NoiseModel) -> tuple[SimCapture, int]:
    """Every hold window of the cylinder that two sensors detect, as a position; also how many
    windows were lost (the cylinder not detected by two sensors)."""
    cyl = scenario.cylinder
    assert cyl is not None
    tl = BlobTimeline([s.name for s in scenario.sensors], cyl.radius, noise)
    for t0, t1 in cyl.windows():
        for scan in simulate(scenario, t0, t1):
            tl.add(scan.frame_id, scan)
    positions: list[CapturedPosition] = []
    lost = 0
    for k, w in enumerate(cyl.windows()):
        try:
            positions += [dataclasses.replace(p, index=k, observations=[dataclasses.replace(o, position=k)
                                                                        for o in p.observations])
                          for p in tl.windows([w])]
        except CalibrationError:
            lost += 1
    truth = {s: Pose2D.from_sequence(p) for s, p in GroundTruth.from_scenario(scenario).extrinsics.items()}
    return SimCapture(scenario, positions, truth), lost


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--effects", default="realistic", choices=sorted(EFFECT_PRESETS))
    ap.add_argument("--effect", action="append", default=[], metavar="NAME=VALUE",
                    help="a switch on top of the preset (lidar_driver.sim.effects.SWITCHES)")
    ap.add_argument("--layouts", nargs="+", default=["triangle", "line"])
    args = ap.parse_args()
    eff = parse_effects(args.effects, args.effect)
    noise = NoiseModel(eff.range_noise_per_m or 0.001, eff.angle_noise_deg or 0.001)
    for layout in args.layouts:
        errs: dict[str, list[np.ndarray]] = {"conventional (eq. 12-13)": [], **{m: [] for m in METHODS}}
        sds: dict[str, list[np.ndarray]] = {m: [] for m in METHODS}
        nees: dict[str, list[float]] = {m: [] for m in METHODS}
        floors: list[np.ndarray] = []
        failures: dict[str, int] = {m: 0 for m in errs}
        lost_total = holds_total = 0
        warned: set[str] = set()
        for seed in range(args.seeds):
            scen = preset(layout, "calib", seed=seed).with_effects(eff)
            cap, lost = capture(scen, noise)
            lost_total += lost
            assert scen.cylinder is not None
            holds_total += len(scen.cylinder.positions)
            for name, settings in METHODS.items():
                if name == KNOWN:
                    settings = with_known_distance(cap, np.random.default_rng([seed, 5]))
                try:
                    init, res = calibrate(cap.positions, cap.sensors, "lidar1", cap.radius, settings)
                except CalibrationError as exc:
                    failures[name] += 1
                    print(f"  {layout} seed {seed} {name}: {exc}")
                    continue
                e = pose_errors(res.poses, cap.truth)
                errs[name].append(np.array([[np.hypot(*e[s][:2]), abs(e[s][2])] for s in res.solved_sensors]))
                sds[name].append(np.array([[np.hypot(*np.sqrt(np.diag(res.pose_covariance(s)))[:2]),
                                            np.sqrt(res.pose_covariance(s)[2, 2])] for s in res.solved_sensors]))
                vec = np.concatenate([[e[s][2], e[s][0], e[s][1]] for s in res.solved_sensors])
                nees[name].append(float(vec @ np.linalg.solve(res.covariance, vec)))
                if name == "GLS + bias and scale (default)":
                    warned.update(w.split(":")[0] for w in res.warnings)
                if name == next(iter(METHODS)):
                    ei = pose_errors(init.poses, cap.truth)
                    errs["conventional (eq. 12-13)"].append(
                        np.array([[np.hypot(*ei[s][:2]), abs(ei[s][2])] for s in res.solved_sensors]))
                    fl = common_scale_floor(scen, cap.truth, "lidar1")
                    floors.append(np.array([fl[s] for s in res.solved_sensors]))
        print(f"{layout}, effects {args.effects} {' '.join(args.effect)}, {args.seeds} seeds ({lost_total} of "
              f"{holds_total} cylinder holds not detected by two sensors): RMS position error (mm) / yaw error "
              "(deg) per solved sensor")
        conv = np.sqrt(np.mean(np.square(errs["conventional (eq. 12-13)"]), axis=0))
        for name, e in errs.items():
            if not e:
                print(f"  {name:36s} no result ({failures[name]} failures)")
                continue
            rms = np.sqrt(np.mean(np.square(e), axis=0))
            cells = [f"{rms[j, 0] * 1e3:6.2f} mm {np.degrees(rms[j, 1]):.3f} deg" for j in range(len(rms))]
            ratio = " ".join(f"{rms[j, 0] / conv[j, 0]:.2f}" for j in range(len(rms)))
            sd = ""
            if name in sds and sds[name]:
                msd = np.mean(sds[name], axis=0)
                sd = (" | reported 1-sigma " + ", ".join(f"{msd[j, 0] * 1e3:.2f} mm" for j in range(len(msd)))
                      + f" | NEES {np.mean(nees[name]):.1f} (expected {3 * len(msd)}, mean over "
                      f"{len(nees[name])})")
                met = all(rms[j, 0] <= TARGET_POSITION and rms[j, 1] <= TARGET_YAW
                          and (conv[j, 0] <= 0.003 or rms[j, 0] <= conv[j, 0] / 3) for j in range(len(rms)))
                sd += " | target " + ("met" if met else "not met")
            fail = f" ({failures[name]} failed)" if failures[name] else ""
            print(f"  {name:36s} {' | '.join(cells)} | x conventional {ratio}{sd}{fail}")
        if floors:
            fl = np.sqrt(np.mean(np.square(floors), axis=0))
            print(f"  {'common range scale (no estimator)':36s} " + " | ".join(f"{f * 1e3:6.2f} mm" for f in fl)
                  + " | the RMS of |mean true scale| x distance from the reference: no calibration with a cylinder "
                  "alone removes it (docs/multi_calib.md)")
        if warned:
            print("  default solve warned: " + "; ".join(sorted(warned)))

if __name__ == "__main__":
    main()
