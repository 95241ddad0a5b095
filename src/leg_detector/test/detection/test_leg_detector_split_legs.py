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
