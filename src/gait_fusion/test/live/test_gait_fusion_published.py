"""Offline feeds the association what the live node receives: the detector's
published legs through the real message round trip (observation_to_msg ->
observation_from_msg, as leg_detector_node and gait_fusion_node do) equal
gait_fusion.live.published.received, field by field, on real detections of a
simulated walk (its start, where the side classifier is still unsure, included)."""
import numpy as np

from gait_fusion.core.combination import combine
from gait_fusion.live.published import MIN_CONFIDENCE, received, received_times
from gait_fusion.offline.pipeline import detect_all, detect_batch, detect_fused, detectors_for
from gait_fusion.testing.evaluation import sim_setup
from leg_detector.ros.observation_msg import MIN_CONFIDENCE as DECODER_MIN_CONFIDENCE
from leg_detector.ros.observation_msg import observation_from_msg, observation_to_msg
from leg_detector.shared.observation import SIDES
from lidar_driver.sim.raycast import simulate
from lidar_driver.sim.scene import preset


def _fields(o):
    return (o.sensor, o.side, o.side_confidence, o.t, tuple(np.ravel(o.centre)), tuple(np.ravel(o.covariance)),
            o.n_points, o.method, o.guess)


def test_offline_observations_equal_the_decoded_messages():
    assert MIN_CONFIDENCE == DECODER_MIN_CONFIDENCE
    sc = preset("triangle", "walk", "normal", seed=1, duration=4.0)
    shared, _ = sim_setup(sc)
    scans = list(simulate(sc))
    found = detect_batch(scans, detectors_for(shared))
    live, unsure = [], 0
    for f in found:
        for side, o in f.publications():  # what leg_detector_node publishes, backfill first
            live.append(observation_from_msg(observation_to_msg(o), side))
            unsure += o.side_confidence < MIN_CONFIDENCE
    offline = [o for f in found for o in received(f)]
    assert len(live) > 50 and unsure > 0  # both decodings exercised
    assert sum(len(f.backfill) for f in found) > 20  # the standing start, published late
    assert [_fields(o) for o in offline] == [_fields(o) for o in live]
    assert [_fields(o) for o in detect_all(scans, detectors_for(shared))[0]] == [_fields(o) for o in live]
    assert all(o.guess in SIDES for o in offline)  # clutter is never published


def test_fused_columns_equal_the_combined_observations():
    """detect_fused (the offline pipeline's path: columns, vectorised stamp
    decoding) gives bit for bit what combine() makes of the decoded objects,
    on a walk with a stop in mid-pass (unsure sides when it resumes, 41 of 415
    observations) and a backfill."""
    sc = preset("triangle", "walk", "normal", seed=2, walker="stop_mid", walker_options={})
    shared, _ = sim_setup(sc)
    scans = list(simulate(sc))
    poses = {s: shared.pose_of(s) for s in shared.sensors}
    obs, n, ignored = detect_all(scans, detectors_for(shared))
    fused, n2, ignored2 = detect_fused(scans, detectors_for(shared), poses)
    expected = combine(obs, poses)
    assert (n2, ignored2) == (n, ignored) and len(fused) == len(obs) > 50
    assert fused.sensors == expected.sensors
    for name in ("t", "centre", "covariance", "side", "sensor", "guess", "confidence"):
        got, want = getattr(fused, name), getattr(expected, name)
        assert got.dtype == want.dtype and np.array_equal(got, want), name
    assert (fused.side == -1).any() and (fused.side != -1).any()


def test_received_times_round_like_the_stamp_round_trip():
    """Half-nanosecond ties, negative and large times: as seconds_to_stamp then stamp_to_seconds."""
    from lidar_driver.scan import seconds_to_stamp, stamp_to_seconds
    rng = np.random.default_rng(4)
    t = np.concatenate([1.7e9 + rng.uniform(0, 1e4, 500), rng.uniform(-5, 5, 500), [0.5e-9, 1.5e-9, 2.5e-9, 0.0]])
    expected = np.array([stamp_to_seconds(*seconds_to_stamp(float(x))) for x in t])
    assert np.array_equal(received_times(t), expected)
