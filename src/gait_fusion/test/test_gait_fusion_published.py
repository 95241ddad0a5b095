"""Offline feeds the association what the live node receives: the detector's
published legs through the real message round trip (observation_to_msg ->
observation_from_msg, as leg_detector_node and gait_fusion_node do) equal
gait_fusion.published.received, field by field, on real detections of a
simulated walk (its start, where the side classifier is still unsure, included)."""
import numpy as np

from gait_fusion.gait_pipeline import detect_all, detect_batch, detectors_for
from gait_fusion.evaluation import sim_setup
from gait_fusion.published import MIN_CONFIDENCE, received
from leg_detector.observation import SIDES
from leg_detector.observation_msg import MIN_CONFIDENCE as DECODER_MIN_CONFIDENCE
from leg_detector.observation_msg import observation_from_msg, observation_to_msg
from lidar_driver.sim_scene import preset
from lidar_driver.simulator import simulate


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
