"""The batched detector core gives the per-scan implementation's answer.

Reference: data/golden_detections.npz, the observations (sides, confidences,
times, centres, covariances, point counts) and full stamps of every scan of
fixed recordings, produced by the per-scan implementation before batching
(golden_detections.py).  Tolerance 1e-9 m (and 1e-9 relative on covariances
and times): the batched code does the same arithmetic in another summation
order, so the results differ by rounding (~1e-16 relative) amplified at most
by the few Gauss-Newton iterations -- far below 1e-9 -- unless a different
decision (a cluster kept, an iteration more) were taken, which the test
exists to catch.
"""
from __future__ import annotations

import numpy as np
import pytest
from golden_detections import GOLDEN, cases, flatten, run_per_scan

from leg_detector.detection.detector import LegDetector
from leg_detector.detection.real_scans import REAL_CONFIG

TOL_M = 1e-9


@pytest.fixture(scope="module")
def golden() -> dict[str, np.ndarray]:
    assert GOLDEN.exists(), f"{GOLDEN}: the golden detections (tracked in git) are missing"
    return dict(np.load(GOLDEN))


@pytest.fixture(scope="module")
def recordings():
    return cases()


def _compare(name: str, flat: dict[str, np.ndarray], golden: dict[str, np.ndarray]) -> None:
    ref, got = golden[f"{name}.obs"], flat["obs"]
    assert got.shape == ref.shape, f"{name}: {len(got)} observations, per-scan code gave {len(ref)}"
    np.testing.assert_array_equal(got[:, [0, 1, 2, 11]], ref[:, [0, 1, 2, 11]], err_msg=f"{name}: scan/side/guess/n")
    np.testing.assert_allclose(got[:, 3], ref[:, 3], rtol=0, atol=1e-9, err_msg=f"{name}: confidence")
    np.testing.assert_allclose(got[:, 4], ref[:, 4], rtol=0, atol=1e-9, err_msg=f"{name}: time")
    np.testing.assert_allclose(got[:, 5:7], ref[:, 5:7], rtol=0, atol=TOL_M, err_msg=f"{name}: centre")
    scale = np.abs(ref[:, 7:11]).max(axis=1, keepdims=True)
    np.testing.assert_allclose(got[:, 7:11] / scale, ref[:, 7:11] / scale, rtol=0, atol=1e-9,
                               err_msg=f"{name}: covariance")
    np.testing.assert_allclose(flat["stamps"], golden[f"{name}.stamps"], rtol=0, atol=1e-9, equal_nan=True)


@pytest.fixture(scope="module")
def per_scan(recordings) -> dict[str, tuple[list, dict[str, LegDetector]]]:
    """Each recording through fresh detectors one scan at a time (the live node's
    path): its detections and the detectors afterwards, run once for the module."""
    out = {}
    for name, (scans, dets) in recordings.items():
        fresh = {} if dets is None else {k: LegDetector(d.config) for k, d in dets.items()}
        out[name] = (run_per_scan(scans, fresh), fresh)
    return out


@pytest.mark.parametrize("name", ["shipped_gls", "shipped_ls", "shipped_centroid",
                                  "positive_1.bag", "negative_2_three_lasers.bag"])
def test_per_scan_path_matches_golden(name, golden, per_scan) -> None:
    if name not in per_scan:
        pytest.skip(f"{name} not present")
    _compare(name, flatten(per_scan[name][0]), golden)


@pytest.mark.parametrize("name", ["shipped_gls", "positive_1.bag"])
def test_batched_path_matches_golden(name, golden, recordings, per_scan) -> None:
    """detect_many over all scans of each sensor at once (what gait_offline runs),
    and the same chi-square gate record as the per-scan path (positive_1: the
    measured leg radius changes mid-batch, and the scans after the change are
    fitted again; their first fits are not counted)."""
    if name not in recordings:
        pytest.skip(f"{name} not present")
    scans, dets = recordings[name]
    dets = {} if dets is None else {k: LegDetector(d.config) for k, d in dets.items()}  # fresh tracks
    by_key: dict[str, list[int]] = {}
    for i, (key, _) in enumerate(scans):
        by_key.setdefault(key, []).append(i)
    found = [None] * len(scans)
    for key, idx in by_key.items():
        det = dets.setdefault(key, LegDetector(REAL_CONFIG))
        for i, f in zip(idx, det.detect_many([scans[i][1] for i in idx])):
            found[i] = f
    _compare(name, flatten(found), golden)
    one_by_one = per_scan[name][1]
    assert sorted(dets) == sorted(one_by_one)
    for key, det in dets.items():
        assert det.gate_summary() == one_by_one[key].gate_summary(), key


def test_polar_bounds_hold_every_inside_point() -> None:
    """Conservative by construction: every sample whose point passes the exact
    even-odd test must pass the polar pre-test (random convex and non-convex
    polygons, some around the sensor, some touching it); and the pre-test must
    actually cut (a polygon away from the sensor leaves most bearings out)."""
    from leg_detector.detection.walkway import inside_polygon, polar_bounds
    rng = np.random.default_rng(4)
    cut = []
    for trial in range(300):
        k = int(rng.integers(3, 9))
        centre = rng.uniform(-4, 4, 2)
        ang = np.sort(rng.uniform(-np.pi, np.pi, k))
        rad = rng.uniform(0.2, 2.5, k)
        poly = centre + np.column_stack((rad * np.cos(ang), rad * np.sin(ang)))
        r = rng.uniform(0.01, 8.0, 20000)
        a = rng.uniform(-np.pi, np.pi, 20000)
        inside = inside_polygon(np.column_stack((r * np.cos(a), r * np.sin(a))), poly)
        bounds = polar_bounds(poly)
        if bounds is None:
            assert inside_polygon(np.zeros((1, 2)), poly)[0] or np.min(np.hypot(*poly.T)) < 2.5, trial
            continue
        assert np.all(bounds.may_contain(r, a)[inside]), trial
        cut.append(1.0 - bounds.may_contain(r, a).mean())
    assert len(cut) > 100 and np.median(cut) > 0.5


def test_ray_ranges_hold_every_inside_point() -> None:
    """The per-bearing range bounds are conservative too: every point passing
    the exact even-odd test lies within its ray's (lo, hi) -- random convex and
    non-convex polygons away from the sensor, random samples plus rays exactly
    through the vertices and points on the vertices and edges (the rounding
    cases); and they cut far more than the polar bounds alone."""
    from leg_detector.detection.walkway import inside_polygon, polar_bounds
    rng = np.random.default_rng(9)
    kept, polar = [], []
    for trial in range(300):
        k = int(rng.integers(3, 9))
        centre = rng.uniform(-6, 6, 2)
        ang = np.sort(rng.uniform(-np.pi, np.pi, k))
        poly = centre + rng.uniform(0.05, 2.5, k)[:, None] * np.column_stack((np.cos(ang), np.sin(ang)))
        if trial % 3 == 0:
            poly = np.round(poly, 1)                  # axis-parallel edges, shared coordinates
        bounds = polar_bounds(poly)
        if bounds is None:
            continue
        edge_t = rng.uniform(0, 1, (k, 50))
        on_edges = (poly[:, None, :] + edge_t[..., None] * (np.roll(poly, -1, axis=0) - poly)[:, None, :]).reshape(-1, 2)
        special = np.vstack((poly, on_edges))
        a = np.concatenate((rng.uniform(-np.pi, np.pi, 20000), np.arctan2(special[:, 1], special[:, 0])))
        r = np.concatenate((rng.uniform(0.01, 14.0, 20000), np.hypot(special[:, 0], special[:, 1])))
        r = np.concatenate((r, r[-len(special):] * (1 + 1e-12), r[-len(special):] * (1 - 1e-12)))
        a = np.concatenate((a, a[-len(special):], a[-len(special):]))
        inside = inside_polygon(np.column_stack((r * np.cos(a), r * np.sin(a))), poly)
        lo, hi = bounds.ray_ranges(a)
        assert np.all((r >= lo) & (r <= hi) | ~inside), trial
        kept.append(np.mean((r >= lo) & (r <= hi)))
        polar.append(bounds.may_contain(r, a).mean())
    assert len(kept) > 100 and np.median(np.array(kept) / np.array(polar)) < 0.9
    # a 1.6 m x 7.6 m walkway seen from near its corner (config/triangle.yaml's lidar2)
    walkway = polar_bounds(np.array([[0.96, -1.76], [0.06, -0.44], [6.33, 3.85], [7.24, 2.53]]))
    a, r = rng.uniform(-np.pi, np.pi, 200000), rng.uniform(0.01, 12.0, 200000)
    lo, hi = walkway.ray_ranges(a)
    polar = walkway.may_contain(r, a)
    assert np.mean((r >= lo) & (r <= hi) & polar) < 0.4 * polar.mean()


def _as_rows(found) -> list[tuple]:
    """Every field of every ScanDetections, floats and arrays as bytes (exact)."""
    def obs(o):
        return (o.sensor, o.side, o.guess, o.method, o.n_points, np.float64(o.side_confidence).tobytes(),
                np.float64(o.t).tobytes(), o.centre.tobytes(), o.covariance.tobytes())
    return [(tuple(map(obs, d.observations)), tuple(map(obs, d.backfill)), d.withheld, d.rejected,
             tuple((k, np.float64(v).tobytes()) for k, v in sorted(d.full_stamps.items()))) for d in found]


@pytest.mark.parametrize("name", ["shipped_gls", "shipped_ls", "negative_2_three_lasers.bag"])
def test_sensors_in_one_batch_equal_each_alone(name, recordings) -> None:
    """detect_sensors (every sensor's clusters and fits in one batch, what
    gait_offline runs) gives each sensor exactly what its own detect_many gives:
    bit for bit, every field (each cluster's arithmetic is its own)."""
    from leg_detector.detection.detector import detect_sensors
    if name not in recordings:
        pytest.skip(f"{name} not present")
    scans, dets = recordings[name]
    keys = sorted({k for k, _ in scans})
    fresh = lambda: {k: LegDetector(REAL_CONFIG if dets is None else dets[k].config) for k in keys}
    by_key = {k: [s for kk, s in scans if kk == k] for k in keys}
    assert len(keys) >= 3
    alone = fresh()
    together = fresh()
    merged = detect_sensors([(together[k], by_key[k]) for k in keys])
    for k, found in zip(keys, merged):
        assert _as_rows(found) == _as_rows(alone[k].detect_many(by_key[k])), k
