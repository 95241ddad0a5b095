"""Scan -> points, walkway mask, clustering, bad input, full stamps (Algorithm 1)."""
import numpy as np
import pytest

from leg_detector.detection.clustering import ClusteringParams, segment_clusters
from leg_detector.detection.detector import DetectorConfig, LegDetector
from leg_detector.detection.full_stamps import FullStampTracker, full_stamps
from leg_detector.detection.scan_points import scan_points
from leg_detector.detection.walkway import inside_polygon, polygon_in_sensor_frame
from leg_detector.shared.frames import Pose2D
from leg_detector.shared.noise_model import NoiseModel
from leg_detector.testing.synthetic import N_SAMPLES, PERIOD, still_legs_scan
from lidar_driver.scan import Scan

NOISE = NoiseModel()


def _scan(ranges, **kw) -> Scan:
    n = len(ranges)
    args = dict(frame_id="lidar1", stamp=10.0, angle_min=np.pi, angle_increment=-2 * np.pi / max(n, 1),
                time_increment=PERIOD / max(n, 1), scan_time=PERIOD, range_min=0.05, range_max=12.0)
    args.update(kw)
    return Scan(ranges=np.asarray(ranges, float), **args)


def test_points_drop_invalid_and_carry_sample_times() -> None:
    r = np.full(8, 2.0)
    r[[1, 4]] = [np.inf, np.nan]
    r[5] = 0.01  # below range_min
    pts = scan_points(_scan(r), NOISE)
    assert list(pts.indices) == [0, 2, 3, 6, 7]
    assert pts.times == pytest.approx(10.0 + pts.indices * PERIOD / 8)
    a = np.pi - 2 * np.pi / 8 * pts.indices
    assert pts.xy == pytest.approx(np.column_stack((2 * np.cos(a), 2 * np.sin(a))))
    assert pts.covariances.shape == (5, 2, 2)


@pytest.mark.parametrize("ranges,kw", [
    (np.zeros(0), {}), (np.full(720, np.inf), {}), (np.full(720, np.nan), {}),
    (np.full(720, 2.0), {"angle_increment": np.nan}), (np.full(720, 2.0), {"angle_increment": 0.0}),
])
def test_bad_scans_give_nothing_and_no_exception(ranges, kw) -> None:
    det = LegDetector(DetectorConfig())
    result = det.detect(_scan(ranges, **kw))
    assert result.observations == []


def test_one_point_and_too_small_clusters_give_nothing() -> None:
    r = np.full(720, np.inf)
    r[100] = 2.0                   # one point
    r[300:302] = 1.5               # two points < min_points
    assert LegDetector(DetectorConfig()).process(_scan(r)) == []


def test_radius_larger_than_the_cluster_is_not_a_leg() -> None:
    rng = np.random.default_rng(1)
    scan = still_legs_scan(np.array([[1.5, 0.3]]), 0.02, NOISE, rng)   # a thin chair leg
    det = LegDetector(DetectorConfig(leg_radius=0.15))
    for o in det.process(scan):  # whatever is accepted must be a 0.15 m circle behind the points
        assert np.hypot(*o.centre) > 1.5


def test_two_legs_pressed_together_are_split() -> None:
    rng = np.random.default_rng(2)
    truth = np.array([[2.0, 0.06], [2.02, -0.06]])  # 1 cm gap: no range jump between them
    obs = LegDetector(DetectorConfig()).candidates(still_legs_scan(truth, 0.055, NOISE, rng))
    assert len(obs) == 2
    found = np.array(sorted((o.centre for o in obs), key=lambda c: -c[1]))
    # each centre within 5 sigma of its covariance's largest axis
    for c, t, o in zip(found, truth, sorted(obs, key=lambda o: -o.centre[1])):
        assert np.hypot(*(c - t)) < 5 * np.sqrt(np.linalg.eigvalsh(o.covariance).max())


def test_wall_is_rejected_and_leg_in_front_kept() -> None:
    rng = np.random.default_rng(4)
    scan = still_legs_scan(np.array([[1.5, 0.0]]), 0.055, NOISE, rng)
    a = scan.angles()
    wall = np.where(np.cos(a) > 0.3, 3.0 / np.maximum(np.cos(a), 1e-9), np.inf)
    scan.ranges = np.minimum(scan.ranges, wall)
    obs = LegDetector(DetectorConfig()).candidates(scan)
    assert len(obs) == 1 and np.hypot(*(obs[0].centre - [1.5, 0.0])) < 0.02


def test_seam_of_a_full_turn_is_joined() -> None:
    rng = np.random.default_rng(5)
    scan = still_legs_scan(np.array([[-2.0, 0.0]]), 0.055, NOISE, rng)  # straddles +-pi = index 0
    pts = scan_points(scan, NOISE)
    assert pts.full_turn
    clusters = segment_clusters(pts, 0.055, ClusteringParams(), scan.size)
    assert len(clusters) == 1 and clusters[0].n_points == pts.size


def test_walkway_mask_in_sensor_frame_via_extrinsics() -> None:
    rng = np.random.default_rng(6)
    ref_poly = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 2.0], [0.0, 2.0]])
    pose = Pose2D(1.0, -1.0, np.pi / 2)           # sensor at (1, -1) looking +y of the reference
    poly = polygon_in_sensor_frame(ref_poly, pose)
    inside_ref, outside_ref = np.array([2.0, 1.0]), np.array([2.0, 3.0])
    legs = pose.inverse().apply(np.array([inside_ref, outside_ref]))
    assert list(inside_polygon(legs, poly)) == [True, False]
    obs = LegDetector(DetectorConfig(polygon=poly)).candidates(still_legs_scan(legs, 0.055, NOISE, rng))
    assert len(obs) == 1 and np.hypot(*(pose.apply(obs[0].centre) - inside_ref)) < 0.02


def test_full_stamps_algorithm_1() -> None:
    t = np.array([np.nan, 1.02, np.nan, np.nan, 1.31, np.nan])
    assert full_stamps(t, 0.1) == pytest.approx([0.92, 1.02, 1.12, 1.22, 1.31, 1.41])
    assert np.all(np.isnan(full_stamps(np.full(3, np.nan), 0.1)))
    tr = FullStampTracker(0.1)
    assert [tr.update(x, s) for x, s in ((None, 5.0), (5.13, 5.1), (None, 5.2))] == pytest.approx(
        [5.0, 5.13, 5.23])
    with pytest.raises(ValueError, match="period"):
        full_stamps(t, 0.0)


def test_centre_time_is_when_the_beam_crossed_the_centre() -> None:
    rng = np.random.default_rng(7)
    for bearing in (2.5, 0.3, -1.0, -2.9):
        c = 2.0 * np.array([np.cos(bearing), np.sin(bearing)])
        scan = still_legs_scan(c, 0.055, NOISE, rng, stamp=3.0)
        (obs,) = LegDetector(DetectorConfig()).candidates(scan)
        expected = 3.0 + ((np.pi - bearing) % (2 * np.pi)) / (2 * np.pi / N_SAMPLES) * PERIOD / N_SAMPLES
        assert obs.t == pytest.approx(expected, abs=PERIOD / N_SAMPLES)  # within one sample period


def test_bad_config_rejected_with_reason() -> None:
    with pytest.raises(ValueError, match="centre_method"):
        LegDetector(DetectorConfig(centre_method="magic"))
    with pytest.raises(ValueError, match="max_width"):
        LegDetector(DetectorConfig(clustering=ClusteringParams(max_width=0.5, max_pair_width=0.3)))


def test_a_fit_without_a_positive_definite_covariance_is_not_a_leg() -> None:
    """A nearly collinear cluster's information matrix can round to a negative
    determinant; its inverse (variances of -4e9 and -1e12 m^2 in a walker-family
    run with realistic sensor effects) must not reach the fusion's smoother."""
    from leg_detector.detection.circle_fit import CircleFits
    from leg_detector.detection.detector import PD_MARGIN, plausible_fits, positive_definite
    covs = np.array([[[1e-4, 2e-5], [2e-5, 4e-4]],          # a leg's
                     [[-3.8e9, -6.6e10], [-6.6e10, -1.1e12]],   # the rounded inverse
                     [[1.0, 1.0], [1.0, 1.0]],                 # singular
                     [[1.0, 1.0 - 0.1 * PD_MARGIN], [1.0 - 0.1 * PD_MARGIN, 1.0]],   # singular up to rounding
                     [[1e-4, 2e-5], [2.1e-5, 4e-4]],          # not symmetric
                     [[np.nan, 0.0], [0.0, 1e-4]],
                     [[1e-4, 0.0], [0.0, np.inf]]])
    assert positive_definite(covs).tolist() == [True] + [False] * 6
    n = len(covs)
    # one point per cluster 0.05 m in front of its centre at 1.05 m
    xy, ranges = np.tile([[1.0, 0.0]], (n, 1)), np.ones(n)
    fits = CircleFits(ok=np.ones(n, dtype=bool), centres=np.tile([[1.05, 0.0]], (n, 1)), covariances=covs,
                      iterations=np.ones(n, dtype=int), converged=np.ones(n, dtype=bool),
                      residual_rms=np.zeros(n), chi2=np.zeros(n), n_points=np.ones(n, dtype=int))
    assert plausible_fits(fits, xy, ranges, 0.05).tolist() == [True] + [False] * 6
