"""A measured distance between two cylinder positions fixes the range scale common
to all sensors (multi_calib.known_length), against the simulator's truth: every
sensor of the triangle reads ranges 0.2 % long (a scale no cylinder position
shows), the calibration without a length is off by that scale times each
sensor's distance, with one length it is not."""
from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from lidar_driver.sim.effects import SensorEffects
from lidar_driver.sim.scene import preset
from multi_calib.calibrate_bag import run
from multi_calib.calibration import SolveSettings, calibrate
from multi_calib.joint_gls import DEFAULT_RANGE_MODEL, Extrinsics, common_scale
from multi_calib.known_length import KnownDistance, parse_known_distance
from multi_calib.testing.sim_capture import PAPER_NOISE, capture_scenario

COMMON_SCALE = 0.002


def test_common_scale_without_lengths_is_the_prior_closed_form() -> None:
    """No length: kappa_ref = -mean(rho) with variance sigma^2 / N; the state and covariance are
    the map T -> T (1 - kappa), rho -> rho + kappa of it, written out independently here."""
    rng = np.random.default_rng(2)
    ns, n = 2, 3
    size = 3 * ns + 2 * n
    state = Extrinsics(rng.normal(size=(5, 2)), rng.normal(size=ns), rng.normal(size=(ns, 2)) * 3,
                       rng.normal(size=n) * 0.005, np.array([0.0, 0.001, -0.0004]))
    root = rng.normal(size=(size, size)) * 1e-3
    cov = root @ root.T
    got, got_cov, (kappa, kappa_sd) = common_scale(state, cov, ns, DEFAULT_RANGE_MODEL)
    mean = float(np.mean(state.scales))
    first = 3 * ns + n
    jac = np.eye(size)
    t = np.zeros(size)
    for j in range(ns):
        for a in (1, 2):
            i = 3 * j + a
            jac[i, i] = 1.0 + mean
            jac[i, first:] = state.translations[j, a - 1] / n
            t[i] = state.translations[j, a - 1]
    jac[first:, first:] -= 1.0 / n
    t[first:] = -1.0
    want = jac @ cov @ jac.T + DEFAULT_RANGE_MODEL.scale_sigma ** 2 / n * np.outer(t, t)
    np.testing.assert_allclose(got_cov, want, rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(got.translations, state.translations * (1.0 + mean), rtol=1e-15)
    np.testing.assert_allclose(got.scales, state.scales - mean, atol=1e-18)
    assert kappa == pytest.approx(-mean, abs=1e-18)
    sd = np.sqrt(np.full(n, -1.0 / n) @ cov[first:, first:] @ np.full(n, -1.0 / n)
                 + DEFAULT_RANGE_MODEL.scale_sigma ** 2 / n)
    assert kappa_sd == pytest.approx(sd, rel=1e-12)


@pytest.fixture(scope="module")
def scaled_capture():
    """The triangle's calibration preset, paper noise, every sensor's ranges 0.2 % long."""
    scen = preset("triangle", "calib", seed=3, range_noise_per_m=PAPER_NOISE.range_noise_per_m,
                  angle_noise_deg=PAPER_NOISE.angle_noise_deg)
    scen = dataclasses.replace(scen, sensors=[dataclasses.replace(s, effects=SensorEffects(range_scale=COMMON_SCALE))
                                              for s in scen.sensors])
    return capture_scenario(scen, PAPER_NOISE)


def _errors(result, truth) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per solved sensor: (x, y, yaw) error against the truth and its reported 1-sigma."""
    return {s: (np.array([result.poses[s].x, result.poses[s].y, result.poses[s].yaw]) - np.array(truth[s].as_list()),
                np.sqrt(np.diag(result.pose_covariance(s)))) for s in result.solved_sensors}


def test_a_known_distance_removes_the_common_scale(scaled_capture) -> None:
    cap = scaled_capture
    cyl = cap.scenario.cylinder
    assert cyl is not None
    captured = [p.index for p in cap.positions]
    first, second = max(((a, b) for a in captured for b in captured if a < b),
                        key=lambda ab: np.hypot(*np.subtract(cyl.positions[ab[0]], cyl.positions[ab[1]])))
    length = float(np.hypot(*np.subtract(cyl.positions[first], cyl.positions[second])))
    _, without = calibrate(cap.positions, cap.sensors, "lidar1", cap.radius)
    _, with_length = calibrate(cap.positions, cap.sensors, "lidar1", cap.radius,
                               SolveSettings(known_distances=(KnownDistance(first, second, length, 0.001),)))
    off = _errors(without, cap.truth)
    on = _errors(with_length, cap.truth)
    for s in without.solved_sensors:
        far = np.hypot(cap.truth[s].x, cap.truth[s].y)
        # without a length: the scene is 0.2 % too large, so the translation is off by ~0.2 % of its
        # length (3.9-4.1 m here: ~8 mm), far outside the noise
        assert np.hypot(*off[s][0][:2]) > 0.5 * COMMON_SCALE * far, (s, off[s])
        # with one: within 3.5 sigma of the reported 1-sigma per component, and a third of the error without
        err, sd = on[s]
        assert np.all(np.abs(err) < 3.5 * sd), (s, err, sd)
        assert np.hypot(*err[:2]) < np.hypot(*off[s][0][:2]) / 3, (s, err, off[s][0])
        assert sd[0] < 0.7 * off[s][1][0] and sd[1] < 0.7 * off[s][1][1], (s, sd, off[s][1])
    # the common scale the length gives, within 3 of its sigmas of the truth (the prior, sd 0.066 %
    # for three sensors, pulls it towards 0: the truth here is 3 of the prior's sigmas)
    line = next(x for x in with_length.length_report if x.startswith("common range scale"))
    found = re.search(r"([+-][0-9.]+) % \(1-sigma ([0-9.]+) %\)", line)
    assert found, line
    assert abs(float(found.group(1)) - 100 * COMMON_SCALE) < 3 * float(found.group(2)), line
    assert not any("only a known length" in w for w in with_length.warnings)
    assert any("only a known length" in w for w in without.warnings)


def test_known_distance_arguments_are_checked(tmp_path, capsys) -> None:
    assert parse_known_distance("0:3:2.5") == KnownDistance(0, 3, 2.5, 0.001)
    assert parse_known_distance("1:2:1.25:0.002") == KnownDistance(1, 2, 1.25, 0.002)
    for bad, says in (("0:3", "expected I:J:METRES[:SD_METRES]"), ("a:3:1", "expected I:J:METRES"),
                      ("2:2:1.0", "the same position"), ("0:1:-1", "must be > 0"), ("0:1:1:0", "sd 0.0 m must be > 0")):
        with pytest.raises(ValueError, match=r"^--known-distance"):
            parse_known_distance(bad)
        try:
            parse_known_distance(bad)
        except ValueError as exc:
            assert says in str(exc), (bad, exc)
    params = tmp_path / "p.yaml"
    params.write_text("/**:\n  ros__parameters:\n    sensors: [lidar1, lidar2]\n")
    assert run(["nothing.bag", "--params", str(params), "-o", str(tmp_path / "x.yaml"),
                "--known-distance", "0:0:1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--known-distance '0:0:1': positions 0 and 0 are the same position" in err[0], err
