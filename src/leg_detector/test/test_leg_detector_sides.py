"""Left/right against analytic walking truth (exact ray/circle scans with
occlusion): straight walks across, towards, away, diagonal, three speeds, with
a chair and a second person as clutter."""
import numpy as np
import pytest

from leg_detector.detector import DetectorConfig, LegDetector
from leg_detector.noise_model import NoiseModel
from leg_detector.synthetic import gait_legs, legs_scan

CLUTTER = {"none": np.zeros((0, 2)), "chair": np.array([[0.5, 2.6], [0.9, 2.6]]),
           "person2": np.array([[3.0, -2.0], [3.2, -2.05]])}
WALKS = {  # start, heading, speed, duration, clutter
    "across_slow": ((-3.0, 1.5), 0.0, 0.6, 9.0, "none"),
    "across_normal": ((-3.0, 1.5), 0.0, 1.2, 5.0, "chair"),
    "across_fast": ((-3.0, 1.5), 0.0, 1.8, 3.5, "person2"),
    "towards": ((5.0, 0.3), np.pi, 1.2, 4.0, "none"),
    "away": ((0.8, -0.3), 0.0, 1.2, 4.0, "none"),
    "diagonal": ((-2.0, -2.0), 0.8, 1.2, 4.0, "none"),
}


def _run(start, heading, speed, duration, clutter, seed=0):
    rng = np.random.default_rng(seed)
    det = LegDetector(DetectorConfig())
    extra = CLUTTER[clutter]

    def circles(t):
        legs = gait_legs(t, np.array(start), heading, speed)
        return np.concatenate([legs, np.broadcast_to(extra, (len(t),) + extra.shape)], axis=1)

    correct = wrong = unknown = 0
    for k in range(int(duration / 0.1)):
        for o in det.process(legs_scan(circles, 0.055, NoiseModel(), rng, stamp=k * 0.1)):
            truth = gait_legs(np.array([o.t]), np.array(start), heading, speed)[0]
            d = np.hypot(*(truth - o.centre).T)
            i = int(np.argmin(d))
            if o.side == "unknown":
                unknown += int(d[i] < 0.05)  # clutter left unknown is right
            elif d[i] < 0.05 and o.side == ("left", "right")[i]:
                correct += 1
            else:
                wrong += 1  # wrong side, or a labelled clutter/mixed cluster
    return correct, wrong, unknown


@pytest.mark.parametrize("name", WALKS)
def test_sides_while_walking(name: str) -> None:
    correct, wrong, unknown = _run(*WALKS[name])
    labelled = correct + wrong
    assert correct >= 0.99 * labelled, (name, correct, wrong, unknown)
    assert labelled >= 0.5 * (labelled + unknown), (name, correct, wrong, unknown)
