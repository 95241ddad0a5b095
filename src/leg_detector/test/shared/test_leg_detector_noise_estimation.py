"""The noise estimator against simulated scans of known noise (lidar_driver's
ray caster: static room and poles, R_d = k d, bearing noise R_phi): k and R_phi
come back within 4 of the estimator's own standard errors (plus 1 % for the
chi-square trim of the static gate), quantisation and the scan period within
their definitions."""
import numpy as np
import pytest

from leg_detector.shared.noise_estimation import (
    NoiseEstimator,
    _middle,
    estimate_noise,
    range_step_counts,
    range_steps,
    residual_scale,
    scan_period,
    static_bin_rows,
    static_bin_rows_many,
    steps_of_counts,
)
from leg_detector.shared.noise_model import NoiseModel
from lidar_driver.sim.raycast import simulate
from lidar_driver.sim.scene import Scenario, SensorSpec, preset


def _static_scans(k: float, phi_deg: float, duration: float = 4.0, walker: bool = False, seed: int = 1):
    base = preset("triangle", "walk", seed=seed)
    sensor = SensorSpec("lidar1", 2.4, -1.4, np.pi / 2, range_noise_per_m=k, angle_noise_deg=phi_deg)
    sc = Scenario([sensor], "lidar1", walker=base.walker if walker else None, walls=base.walls,
                  poles=base.poles, duration=duration, seed=seed)
    return list(simulate(sc))


@pytest.mark.parametrize("k, phi", [(0.001, 0.001), (0.005, 0.05), (0.01, 0.1), (0.002, 0.2)])
def test_recovers_known_noise(k: float, phi: float) -> None:
    scans = _static_scans(k, phi, walker=True)
    est = NoiseEstimator()
    for s in scans:
        est.add(s.ranges, s.angle_increment, s.stamp, s.scan_time, s.range_min, s.range_max)
    e = est.estimate()
    assert e is not None and e.static_bins > 1000
    assert abs(e.range_noise_per_m - k) <= 4 * e.range_noise_per_m_se + 0.01 * k, e
    # the floor is zero in truth: at the nearest static range it adds at most a few per cent of R_d
    assert e.range_noise_floor <= 0.3 * k * e.range_span[0] + 4 * e.range_noise_floor_se, e
    if phi >= 0.05:        # 0.001 deg is below what 4 s of a 0.5 deg grid can resolve
        assert abs(e.angle_noise_deg - phi) <= 4 * e.angle_noise_deg_se + 0.01 * phi, e
    else:
        assert e.angle_noise_deg <= 4 * e.angle_noise_deg_se + 0.005, e
    assert e.scan_period == pytest.approx(0.1, abs=1e-3) and e.missed_turns == 0
    assert all(step == 0.0 for step in e.range_steps.values())      # float ranges: no quantisation


def test_floor_and_quantisation() -> None:
    """A range-independent floor (quantised ranges on top) is found as sigma_0, k near 0."""
    rng = np.random.default_rng(4)
    n, scans = 720, 60
    angles = np.linspace(-np.pi, np.pi, n, endpoint=False)
    true = 3.0 / np.maximum(np.abs(np.cos(angles)), 0.4)           # a square-ish room, slopes everywhere
    ranges = true + rng.normal(0.0, 0.004, (scans, n))
    ranges = np.round(ranges / 0.002) * 0.002
    e = estimate_noise(ranges, 2 * np.pi / n, stamps=0.1 * np.arange(scans))
    assert e is not None
    # quantisation to 2 mm adds q^2 / 12 to the variance
    expected = np.sqrt(0.004 ** 2 + 0.002 ** 2 / 12)
    assert abs(e.range_noise_floor - expected) <= 4 * e.range_noise_floor_se + 0.01 * expected, e
    assert e.range_noise_per_m <= 4 * e.range_noise_per_m_se + 1e-4, e
    assert set(e.range_steps.values()) == {0.002}


def test_random_dropouts_still_measure_the_noise() -> None:
    """A sensor that drops 45 % of its returns at random (a YDLidar X4 at 720 bins) leaves few bins
    with a return in all six scans of a window; the bins with four or more give the noise:
    sigma_0, k and R_phi of a sloped room within 4 standard errors plus 2 %."""
    rng = np.random.default_rng(7)
    n, scans = 720, 120
    angles = np.linspace(-np.pi, np.pi, n, endpoint=False)
    true = 3.0 / np.maximum(np.abs(np.cos(angles)), 0.4)
    slope = np.gradient(true, angles)
    k, phi, floor = 0.004, np.deg2rad(0.15), 0.002
    std = np.sqrt(floor ** 2 + (k * true) ** 2 + (slope * phi) ** 2)
    ranges = true + rng.normal(0.0, 1.0, (scans, n)) * std
    ranges[rng.random((scans, n)) < 0.45] = np.inf
    e = estimate_noise(ranges, 2 * np.pi / n, stamps=0.1 * np.arange(scans))
    assert e is not None and e.static_bins >= 1000, e
    assert abs(e.range_noise_floor - floor) <= 4 * e.range_noise_floor_se + 0.02 * floor, e
    assert abs(e.range_noise_per_m - k) <= 4 * e.range_noise_per_m_se + 0.02 * k, e
    assert abs(e.angle_noise_deg - 0.15) <= 4 * e.angle_noise_deg_se + 0.02 * 0.15, e


def test_moving_sensor_keeps_its_noise() -> None:
    """A sensor moving smoothly (range drifting 3 cm per scan) gives the same noise: s^2 about a line."""
    rng = np.random.default_rng(5)
    n, scans = 720, 60
    true = np.full(n, 2.0) + 0.03 * np.arange(scans)[:, None]
    ranges = true + rng.normal(0.0, 0.005, (scans, n))
    e = estimate_noise(ranges, 2 * np.pi / n)
    assert e is not None
    assert abs(np.hypot(e.range_noise_floor, 2.0 * e.range_noise_per_m) - 0.005) < 0.0003, e


def test_moving_objects_and_edges_are_left_out() -> None:
    rows = static_bin_rows(np.array([[1.0, 1.0, 5.0, 5.0, 5.0], [1.0, 1.0, 5.0, 5.0, 5.0],
                                     [1.0, 1.0, 5.0, 5.0, 5.0]]), 0.01)
    assert len(rows) == 1 and rows[0, 1] == 5.0                     # bins 1 and 2 sit at the jump
    assert rows[0, 3] == 1 and rows[0, 4] == 1                      # 3 - 2 dof, every scan returned


def test_period_and_missed_turns() -> None:
    stamps = np.array([0.0, 0.08, 0.16, 0.32, 0.40])
    assert scan_period(stamps) == (pytest.approx(0.08), 1)


def test_range_steps_per_band() -> None:
    r = np.concatenate([np.arange(1000) * 0.001, 2.0 + np.arange(500) * 0.004])
    steps = range_steps(r.astype(np.float32))
    assert steps["0-1"] == 0.001 and steps["2-4"] == 0.004


def test_residual_scale_of_too_small_a_model() -> None:
    rng = np.random.default_rng(6)
    n = np.full(500, 12)
    chi2 = 9.0 * rng.chisquare(10, 500)                              # noise 3x the model's
    assert residual_scale(chi2, n) == pytest.approx(9.0, rel=0.1)


def test_model_carries_the_floor() -> None:
    m = NoiseModel(0.001, 0.01, 0.003)
    assert m.range_std(np.array([4.0]))[0] == pytest.approx(np.hypot(0.003, 0.004))


@pytest.mark.parametrize("preset_name", ["rplidar_a3", "realistic"])
def test_recovers_noise_under_realistic_effects(preset_name: str) -> None:
    """lidar_driver.sim.effects (an independent implementation of the issue's measured effects:
    A3 range steps 1/2/4/8 mm, copied edge samples, mixed pixels, incidence noise, range bias and
    scale): k and R_phi within 4 standard errors plus 3 % / 10 % (the incidence-angle noise and
    the steps add to eq. (A)); each band's step is the coarsest the A3 steps in it share."""
    from lidar_driver.sim.effects import A3_QUANTISATION, parse_effects

    scene = preset("triangle", "walk", seed=1).with_effects(parse_effects(preset_name, []))
    est: dict[str, NoiseEstimator] = {}
    for s in simulate(scene, None, scene.t0 + 6):
        est.setdefault(s.frame_id, NoiseEstimator()).add(s.ranges, s.angle_increment, s.stamp, s.scan_time,
                                                         s.range_min, s.range_max)
    for name, e in est.items():
        x, spec = e.estimate(), scene.sensor(name)
        assert x is not None
        assert abs(x.range_noise_per_m - spec.range_noise_per_m) <= 4 * x.range_noise_per_m_se + 0.03 * spec.range_noise_per_m
        assert abs(x.angle_noise_deg - spec.angle_noise_deg) <= 4 * x.angle_noise_deg_se + 0.1 * spec.angle_noise_deg
        for band, step in x.range_steps.items():
            lo, hi = (float(v) for v in band.split("-"))
            present = [q for i, (upper, q) in enumerate(A3_QUANTISATION)
                       if upper > lo and (i == 0 or A3_QUANTISATION[i - 1][0] < hi)]
            assert step == min(present), (band, step, present)


def test_batched_windows_and_counts_equal_one_at_a_time() -> None:
    """static_bin_rows_many equals static_bin_rows window by window, bit for bit;
    summed range_step_counts of scans equal range_steps of their concatenation; and
    add_many, stopping at the windows a caller estimates at, gives the estimates of
    add scan by scan (every 3rd window, as LegDetector does every TRACK_EVERY)."""
    scans = _static_scans(0.005, 0.05, walker=True, duration=8.0)
    stack = np.stack([s.ranges for s in scans[:48]]).reshape(8, 6, -1)
    incs = [scans[0].angle_increment] * 8
    for one, many in zip([static_bin_rows(w, a) for w, a in zip(stack, incs)], static_bin_rows_many(stack, incs)):
        assert np.array_equal(one, many) and len(one) > 100
    quantised = [np.round(s.ranges / 0.002) * 0.002 for s in scans[:8]]
    counts = [range_step_counts(r) for r in quantised]
    summed = steps_of_counts(np.sum([n for n, _ in counts], axis=0), np.sum([c for _, c in counts], axis=0))
    assert summed == range_steps(np.concatenate(quantised)) and set(summed.values()) == {0.002}
    one_by_one, batched = NoiseEstimator(), NoiseEstimator()
    expected = []
    for s in scans:
        if one_by_one.add(s.ranges, s.angle_increment, s.stamp, s.scan_time, s.range_min, s.range_max) \
                and one_by_one.windows % 3 == 0:
            expected.append(one_by_one.estimate())
    got, remaining, left = [], iter(scans), len(scans)
    while left:
        taken, stopped = batched.add_many(remaining, lambda windows: windows % 3 == 0)
        left -= taken
        if stopped:
            got.append(batched.estimate())
    assert len(expected) >= 3 and got == expected and expected[-1] is not None


def test_middle_is_numpy_median_and_quantile_bit_for_bit() -> None:
    """fit_noise_rows' start and first prediction (``_middle``) are np.quantile(x, 0.5) and
    np.median(x) to the last bit: odd and even sizes, ties, one element, +-0."""
    rng = np.random.default_rng(4)
    samples = [np.array([0.0]), np.array([-0.0, 0.0]), np.array([2.0, 1.0]), np.array([3.0, 1.0, 2.0])]
    for n in list(range(1, 40)) + [999, 1000, 4999]:
        samples += [rng.standard_normal(n), rng.exponential(1e-5, n), rng.integers(0, 4, n) * 1e-6]
    for x in samples:
        before = x.copy()
        assert np.float64(_middle(x, quantile=True)).tobytes() == np.float64(np.quantile(x, 0.5)).tobytes()
        assert np.float64(_middle(x)).tobytes() == np.float64(np.median(x)).tobytes()
        assert np.array_equal(x, before)        # the input is not reordered
