"""Calibration under the simulator's realistic sensor effects (lidar_driver.sim.effects
"realistic": R_d = 0.0015 d, R_phi = 0.05 deg, mixed pixels, 2-3 samples copied past every
silhouette, range bias +-10 mm and scale +-0.2 % per sensor, A3 quantisation, incidence
noise), against the simulator's truth.  Tolerances: 4.5 sigma of the reported covariance
per component (false-alarm rate < 1e-5 per checked quantity under the model)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from leg_detector.shared.noise_model import NoiseModel
from lidar_driver.sim.effects import EFFECT_PRESETS
from lidar_driver.sim.scene import preset
from multi_calib.calibration import SolveSettings, calibrate
from multi_calib.cylinder_detection import copied_samples
from multi_calib.joint_gls import DEFAULT_RANGE_MODEL, NO_RANGE_MODEL
from multi_calib.position_capture import CapturedPosition
from multi_calib.testing.accuracy import pose_errors
from multi_calib.testing.sim_capture import PAPER_NOISE, SimCapture, capture_preset, capture_scenario

REALISTIC = EFFECT_PRESETS["realistic"]
REALISTIC_NOISE = NoiseModel(0.0015, 0.05)
SIGMAS = 4.5


def realistic_capture(layout: str, seed: int) -> SimCapture:
    """The layout's calibration preset seen through the realistic effects."""
    return capture_scenario(preset(layout, "calib", seed=seed).with_effects(REALISTIC), REALISTIC_NOISE)


def test_copied_samples_at_the_cluster_ends_are_flagged() -> None:
    ranges = np.array([4.31, 4.31, 4.30, 4.28, 4.26, 4.25, 4.25, 4.29, 4.30, 4.30, 4.30])
    # the trailing two repeat the last sample; the leading one repeats its neighbour; a repeat
    # more than EDGE_BINS (4) from an end is a measurement
    assert copied_samples(ranges).tolist() == [True] + [False] * 7 + [False, True, True]
    inner = np.array([4.27, 4.23, 4.22, 4.22, 4.23, 4.232, 4.232, 4.30, 4.30, 4.30])
    assert copied_samples(inner).tolist() == [False] * 2 + [True] + [False] * 3 + [True, False, True, True]
    assert not copied_samples(np.array([4.3, 4.31, 4.3])).any()


@pytest.mark.parametrize("seed", [0, 1])
def test_line_holds_are_detected_despite_copied_edges(seed: int) -> None:
    """At 4.3-4.5 m a bin is 38 mm and a driver copies 2-3 of them past the silhouette: every
    hold of the line preset is still seen by both sensors of its pair, and each sensor's
    cylinder centre lies where the sensor's own range bias and scale put it (b + kappa d along
    its line of sight), within 4.5 sigma of the known-radius fit's noise (eq. 12 with the
    eq. 4 covariances)."""
    cap = realistic_capture("line", seed)
    cyl = cap.scenario.cylinder
    assert cyl is not None
    assert len(cap.positions) == len(cyl.positions)
    for pos in cap.positions:
        assert len(pos.observations) >= 2, pos.notes
        centre = np.array(cyl.positions[pos.index])
        for o in pos.observations:
            spec = cap.scenario.sensor(o.sensor)
            assert spec.effects is not None
            c, s = np.cos(spec.yaw), np.sin(spec.yaw)
            rel = centre - (spec.x, spec.y)
            local = np.array([c * rel[0] + s * rel[1], -s * rel[0] + c * rel[1]])
            d = float(np.hypot(*local))
            expected = local * (1.0 + (spec.effects.range_bias + spec.effects.range_scale * d) / d)
            fit_centre, fit_cov = known_radius_centre(o.points, o.covariances, local, cyl.radius)
            err = fit_centre - expected
            # the fit's covariance, floored at the range quantisation step (4 mm / sqrt(12) per point)
            cov = fit_cov + np.eye(2) * (0.004 ** 2 / 12) / o.n_scans
            assert float(err @ np.linalg.solve(cov, err)) < SIGMAS ** 2 * 2, (o.sensor, pos.index, err)


def known_radius_centre(points: np.ndarray, covs: np.ndarray, start: np.ndarray, radius: float
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Weighted Gauss-Newton fit of the centre of a circle of known radius (eq. 12 weighted by
    1/q, q = u^T C u, eq. 9) and its covariance (J^T W J)^-1."""
    c = start.astype(float)
    for _ in range(20):
        diff = points - c
        dist = np.hypot(diff[:, 0], diff[:, 1])
        u = diff / dist[:, None]
        w = 1.0 / np.einsum("ni,nij,nj->n", u, covs, u)
        info = (u * w[:, None]).T @ u
        step = np.linalg.solve(info, (u * (w * (dist - radius))[:, None]).sum(axis=0))
        c = c + step
        if np.linalg.norm(step) < 1e-10:
            break
    return c, np.linalg.inv(info)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_triangle_poses_within_the_reported_covariance(seed: int) -> None:
    """The default solve (range bias and scale per sensor) errs by no more than 4.5 sigma of
    its reported covariance on every component; the paper's pose-only model, whose
    covariance leaves the range errors out, does not (on at least one component of one
    sensor, by the biases and scales of these seeds: 6-10 mm against a 1 mm sigma)."""
    cap = realistic_capture("triangle", seed)
    _, res = calibrate(cap.positions, cap.sensors, "lidar1", cap.radius)
    err = pose_errors(res.poses, cap.truth)
    for s in res.solved_sensors:
        sd = np.sqrt(np.diag(res.pose_covariance(s)))
        assert np.all(np.abs(err[s]) < SIGMAS * sd), (s, err[s], sd)
    _, plain = calibrate(cap.positions, cap.sensors, "lidar1", cap.radius, SolveSettings(range_model=NO_RANGE_MODEL))
    plain_err = pose_errors(plain.poses, cap.truth)
    assert any(np.any(np.abs(plain_err[s]) > SIGMAS * np.sqrt(np.diag(plain.pose_covariance(s))))
               for s in plain.solved_sensors)


def scaled(cap: SimCapture, kappa: float) -> list[CapturedPosition]:
    """The capture as sensors whose ranges all read (1 + kappa) times too long would see it."""
    return [dataclasses.replace(p, observations=[dataclasses.replace(o, points=o.points * (1.0 + kappa))
                                                 for o in p.observations]) for p in cap.positions]


def test_a_scale_common_to_all_sensors_is_not_observable_and_is_reported() -> None:
    """Every sensor reading 0.2 % long scales the whole scene: the poses' translations come
    out 0.2 % long (8 mm at 4 m) whatever the positions, which no cylinder calibration can
    see.  The solve says so, and its 1-sigma includes the prior's share
    (sigma_kappa / sqrt(N) times the distance)."""
    cap = capture_preset("triangle", PAPER_NOISE, seed=3)
    kappa = 0.002
    _, res = calibrate(scaled(cap, kappa), cap.sensors, "lidar1", cap.radius)
    assert any("common to all sensors" in w for w in res.warnings)
    floor = DEFAULT_RANGE_MODEL.scale_sigma / np.sqrt(len(cap.sensors))
    for s in res.solved_sensors:
        truth = cap.truth[s]
        est = res.poses[s]
        sd = np.sqrt(np.diag(res.pose_covariance(s)))
        assert np.hypot(*sd[:2]) >= floor * np.hypot(truth.x, truth.y)
        # the translation is scaled by 1 + kappa, up to the noise of the solve (4.5 sigma)
        expected = (1.0 + kappa) * np.array([truth.x, truth.y])
        solve_sd = np.sqrt(np.maximum(sd[:2] ** 2 - (floor * np.abs(expected)) ** 2, 0.0)) + 1e-4
        assert np.all(np.abs(np.array([est.x, est.y]) - expected) < SIGMAS * solve_sd), (s, est, expected)
