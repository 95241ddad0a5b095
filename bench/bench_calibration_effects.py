#!/usr/bin/env python3
"""Calibration under realistic sensor effects: the conventional method (eq. 12-13),
the paper's joint GLS (poses only) and the joint GLS with each sensor's range
bias, against the simulator's truth.

    python bench/bench_calibration_effects.py [--seeds N] [--effects realistic]

Effects (lidar_driver.sim.effects): noise R_d = 0.0015 d, R_phi = 0.05 deg,
mixed pixels, copied edge samples, per-sensor range bias +-10 mm and scale
+-0.2 %, A3 quantisation, incidence noise.  Per layout and method: each solved
sensor's position error (mm) and yaw error (deg), RMS over the seeds, the
reported 1-sigma, and the ratio to the conventional error.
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
from multi_calib.observation import CalibrationError
from multi_calib.position_capture import BlobTimeline, CapturedPosition
from multi_calib.testing.accuracy import pose_errors
from multi_calib.testing.sim_capture import SimCapture

METHODS: dict[str, SolveSettings] = {"GLS poses only (paper)": SolveSettings(range_model=NO_RANGE_MODEL),
           "GLS + range bias (prior 20 mm)": SolveSettings(range_model=RangeModel(bias_sigma=0.02)),
           "GLS + range bias (default)": SolveSettings(),
           "GLS + range bias and scale": SolveSettings(range_model=RangeModel(bias_sigma=0.02, scale_sigma=0.003))}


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
        failures: dict[str, int] = {m: 0 for m in errs}
        lost_total = 0
        for seed in range(args.seeds):
            scen = preset(layout, "calib", seed=seed).with_effects(eff)
            cap, lost = capture(scen, noise)
            lost_total += lost
            for name, settings in METHODS.items():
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
                if name == next(iter(METHODS)):
                    ei = pose_errors(init.poses, cap.truth)
                    errs["conventional (eq. 12-13)"].append(
                        np.array([[np.hypot(*ei[s][:2]), abs(ei[s][2])] for s in res.solved_sensors]))
        print(f"{layout}, effects {args.effects}, {args.seeds} seeds ({lost_total} cylinder positions not detected "
              "by two sensors): RMS position error (mm) / yaw error (deg) per solved sensor")
        conv = np.sqrt(np.mean(np.square(errs["conventional (eq. 12-13)"]), axis=0))
        for name, e in errs.items():
            if not e:
                print(f"  {name:28s} no result ({failures[name]} failures)")
                continue
            rms = np.sqrt(np.mean(np.square(e), axis=0))
            cells = [f"{rms[j, 0] * 1e3:6.2f} mm {np.degrees(rms[j, 1]):.3f} deg" for j in range(len(rms))]
            ratio = " ".join(f"{rms[j, 0] / conv[j, 0]:.2f}" for j in range(len(rms)))
            sd = ""
            if name in sds and sds[name]:
                msd = np.mean(sds[name], axis=0)
                sd = " | reported 1-sigma " + ", ".join(f"{msd[j, 0] * 1e3:.2f} mm" for j in range(len(msd)))
            print(f"  {name:28s} {' | '.join(cells)} | x conventional {ratio}{sd}")


if __name__ == "__main__":
    main()
