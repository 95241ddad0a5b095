"""Two legs in one cluster (standing side by side, one half hidden behind the
other) against the walker family's truth (lidar_driver.sim.gait_family): the
two-circle model split of clustering._best_splits (``split_model``) finds both
legs where the range profile has no notch, each centre within the noise of
the truth."""
import numpy as np
import pytest

from leg_detector.detection.clustering import ClusteringParams, cluster_batch
from leg_detector.detection.detector import DetectorConfig, LegDetector
from leg_detector.detection.scan_points import scan_metadata
from leg_detector.shared.noise_model import NoiseModel
from leg_detector.testing.synthetic import still_legs_scan
from lidar_driver.sim.raycast import simulate
from lidar_driver.sim.scene import preset
from lidar_driver.sim.truth import visible_shins

MATCH = 0.05
"""m: a detected centre within this of a true shin centre is that leg."""
SPLIT = ClusteringParams(split_model=True)


@pytest.fixture(scope="module")
def standing() -> list[tuple[np.ndarray, np.ndarray, np.ndarray, bool]]:
    """Per scan of a walker standing 2 s in the triangle: (visible, true centres
    in the sensor frame (2, 2), detected centres (k, 2), a split cluster)."""
    scen = preset("triangle", "walk", "normal", 0, walker="standing", walker_options={"duration": 2.0})
    walker = scen.walker
    assert walker is not None
    det = LegDetector(DetectorConfig(leg_radius=walker.spec.leg_radius, noise_source="given",
                                     radius_source="given", clustering=SPLIT))
    rows = []
    for scan in simulate(scen):
        sensor = scen.sensor(scan.frame_id)
        c, s = np.cos(sensor.yaw), np.sin(sensor.yaw)
        t = scan.stamp + 0.5 * scan.size * scan.time_increment
        pos = walker.positions(np.array([t]))
        true = np.array([[c * w[0] + s * w[1], -s * w[0] + c * w[1]]
                         for w in (pos[side][0] - [sensor.x, sensor.y] for side in ("left", "right"))])
        found = np.array([o.centre for o in det.candidates(scan, modelled=True)]).reshape(-1, 2)
        pts = det._points([scan], scan_metadata([scan]))
        split = bool(cluster_batch(pts, det.config.leg_radius, SPLIT, det.config.noise).split.any())
        rows.append((visible_shins(scen, scan), true, found, split))
    return rows


def test_standing_legs_side_by_side_are_both_found(standing) -> None:
    visible = found = 0
    errors = []
    for vis, true, centres, _ in standing:
        for j in np.flatnonzero(vis):
            visible += 1
            if len(centres):
                d = np.hypot(*(centres - true[j]).T)
                if d.min() < MATCH:
                    found += 1
                    errors.append(d.min())
    assert visible > 50
    # measured 68 of 74 (0.92); the notch rule alone finds 52 (0.70)
    assert found >= 0.85 * visible, (found, visible)
    # centre error: paper noise at 2-6 m gives sqrt(tr P) of 2-8 mm per leg (measured median 1.9 mm)
    assert np.median(errors) <= 0.008, np.median(errors)


def test_split_clusters_hold_two_true_legs(standing) -> None:
    # every scan with a split cluster has both legs visible and both found
    # within MATCH: no leg is cut in two
    splits = [(vis, true, centres) for vis, true, centres, split in standing if split]
    assert len(splits) >= 15         # measured 20 (12 by the notch alone)
    for vis, true, centres in splits:
        assert vis.all()
        near = [np.hypot(*(centres - p).T).min() < MATCH for p in true]
        assert all(near), (true, centres)


FAR_LEG = 0.07
"""m: the radius of the trousered legs below"""
SCATTER = 0.003
"""m per m: their returns' range noise, 3x the noise model's (real legs are not circles to
the sensor's noise: residual scale 2.7-5.9 on the leg_tracker bags)"""


def _two_legs_with_a_gap(gap: float, rng: np.random.Generator):
    """Two legs side by side 3 m away, ``gap`` m apart edge to edge, nothing behind them
    (the beams between them return nothing), each seen by its three front returns (its
    grazing ones give none, as on the leg_tracker bags): no range notch between them."""
    radius = FAR_LEG
    centres = np.array([[3.0, -(radius + gap / 2)], [3.0, radius + gap / 2]])
    scan = still_legs_scan(centres, radius, NoiseModel(range_noise_per_m=SCATTER), rng)
    bearing = scan.angle_min + scan.angle_increment * np.arange(scan.size)
    for c in centres:   # the returns more than 1.2 sample spacings off each leg's centre bearing: none
        off = np.abs(np.angle(np.exp(1j * (bearing - np.arctan2(c[1], c[0])))))
        scan.ranges[(off > 1.2 * abs(scan.angle_increment)) & (off < 0.03)] = np.inf
    pts = LegDetector(DetectorConfig(leg_radius=radius))._points([scan], scan_metadata([scan]))
    return centres, cluster_batch(pts, radius, SPLIT), pts


def _split_share(rule_samples: int, monkeypatch) -> float:
    """Share of 40 such scans (gaps 1 and 2.5 cm) split into one half per leg, every
    return of a half on its leg within 4 sigma of the range noise."""
    import leg_detector.detection.clustering as clustering
    monkeypatch.setattr(clustering, "GAP_NOTCH_SAMPLES", rule_samples)
    good = 0
    for gap in (0.01, 0.025):
        for seed in range(20):
            centres, clusters, pts = _two_legs_with_a_gap(gap, np.random.default_rng(seed))
            if clusters.size != 2:
                continue
            legs = []
            for j, at in enumerate(clusters.offsets()):
                xy = pts.xy[clusters.rows[at:at + clusters.counts[j]]]
                leg = int(np.argmin(np.hypot(*(centres - xy.mean(axis=0)).T)))
                on = np.abs(np.hypot(*(xy - centres[leg]).T) - FAR_LEG) < 4 * SCATTER * 3.0
                legs.append(leg if on.all() else -1)
            good += sorted(legs) == [0, 1]
    return good / 40


def test_legs_with_no_returns_between_them_are_split_there(monkeypatch) -> None:
    """The run joins the two legs (the jump threshold bridges 0.2 m there); the missing
    samples between them split it as a range notch would, one half per leg (modelled:
    labelled only as the tracked person's pair).  Without the rule only the two-circle
    model split separates them, when the scatter lets it (measured 1.00 against 0.69)."""
    assert _split_share(2, monkeypatch) >= 0.95
    assert _split_share(10 ** 6, monkeypatch) <= 0.85


def test_a_leg_with_dropped_samples_is_not_cut_in_two() -> None:
    """Three samples without a return inside one leg: one cluster (the two halves'
    circles would overlap: not two legs)."""
    radius = 0.07
    scan = still_legs_scan(np.array([[2.0, 0.0]]), radius, NoiseModel(), np.random.default_rng(4))
    hit = np.flatnonzero(np.isfinite(scan.ranges))
    mid = hit[len(hit) // 2]
    scan.ranges[mid - 1:mid + 2] = np.inf
    pts = LegDetector(DetectorConfig(leg_radius=radius))._points([scan], scan_metadata([scan]))
    clusters = cluster_batch(pts, radius, SPLIT)
    assert clusters.size == 1 and not clusters.split.any(), clusters
