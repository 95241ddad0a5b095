"""Real laser scans recorded by others (../shared/data/real-scans, ROS 1 bags
from angusleigh/leg_tracker; no gait truth): the detector runs on every bag
without error, finds leg pairs where people walk, and none in the empty
rooms.  Whole bags (a walker's first scans are the standing start,
before a pair is published); bench/bench_leg_detector.py --real prints the counts."""
import os
from pathlib import Path

import pytest

from leg_detector.detection.real_scans import REAL_CONFIG, count_pairs

DATA = Path(os.environ["GAIT_REAL_SCANS"])
BAGS = sorted(DATA.glob("*.bag"))
MAX_SCANS = None

pytestmark = pytest.mark.skipif(not BAGS, reason=f"no real scans in {DATA}")


@pytest.mark.parametrize("bag", [b.name for b in BAGS])
def test_detector_on_real_scans(bag: str) -> None:
    counts = count_pairs(DATA / bag, REAL_CONFIG, MAX_SCANS)
    assert counts, f"{bag}: no LaserScan topic read"
    for topic, c in counts.items():
        assert c.scans > 0 and c.rejected == 0, (topic, c)
        if bag.startswith("negative"):
            # empty rooms seen from a moving robot: furniture moves in the sensor frame, and pairs whose
            # identities drift between objects pass the gait check for a few scans at a time (at most
            # 0.53 s), never for SideParams.gait_confirm (0.8 s): nothing is published (measured 0 legs
            # on each laser; 10 / 57 / 62 pair scans without gait_confirm)
            assert c.pair_scans == 0 and c.confident == 0, (topic, c)
        else:
            # people walk past: a published pair in a share of the scans (measured 7.3-41 %)
            assert c.pair_scans >= 0.05 * c.scans, (topic, c)
