"""The detector at its DEFAULT settings (noise measured from the data, robust
GLS) over the shared leg_tracker bags (../shared/data/real-scans; no labels).

Reference (leg_detector.testing.real_reference, independent of the detector):
leg-sized blobs that stand >= 0.25 m in front of each bin's background (the
80th percentile of its readings, no return counted as far, but for a surface
that drops returns) of a still laser; a scan has a walker when two such blobs
within 5 m lie within 0.8 m.  A reference leg is found when a detected centre
lies within 0.1 m of it; a published leg is on the walker when it lies within
0.15 m of a leg-sized blob of its own scan at any range (a backfilled leg is
published scans after the one it was seen in; leg_detector.testing.real_shares).

Checked: the measured noise model is a Hokuyo-class laser's, the circle fits'
residuals stay within a few of its sigmas (the capped residual scale), the
chi-square gate passes most plausible fits, and the found shares stay at
their measured level.  The targets
(>= 90 % of the walker's legs, >= 95 % of published legs on the walker, legs in >= 95 % of the walker scans) are
not met: strict xfail with the figures."""
import os
from pathlib import Path

import pytest

from leg_detector.testing import real_shares
from lidar_driver.recording.reader import read_scans

DATA = Path(os.environ["GAIT_REAL_SCANS"])
POSITIVE = sorted(p.name for p in DATA.glob("positive_*.bag"))

pytestmark = pytest.mark.skipif(not POSITIVE, reason=f"no real scans in {DATA}")


def _shares(bag: str) -> dict[str, float]:
    return real_shares.shares([s for _, s in read_scans(DATA / bag)])


@pytest.fixture(scope="module")
def shares() -> dict[str, dict[str, float]]:
    return {bag: _shares(bag) for bag in POSITIVE}


@pytest.mark.parametrize("bag", POSITIVE)
def test_measured_noise_fits_the_real_legs(bag: str, shares: dict[str, dict[str, float]]) -> None:
    s = shares[bag]
    assert s["measured"], s
    assert 1.0 <= s["floor_mm"] <= 10.0 and s["phi_deg"] <= 0.1, s      # a Hokuyo-class laser
    # capped chi2 per dof over the model's (detector.RESIDUAL_WARNING): measured 2.7-5.9 -- real legs are
    # not circles to the sensor's 3 mm; far below the ~9.7 of a model too small for every point
    assert 1.0 <= s["residual_scale"] <= 7.0, s
    assert s["gate_pass_share"] >= 0.95, s                                 # measured 0.977-0.992


@pytest.mark.parametrize("bag", POSITIVE)
def test_walker_legs_found_at_measured_level(bag: str, shares: dict[str, dict[str, float]]) -> None:
    s = shares[bag]
    assert s["walker_scans"] >= 20, s
    assert s["legs_found"] >= 0.6, s                   # measured 0.642-0.824
    assert s["walker_scans_with_leg"] >= 0.75, s       # measured 0.791-1.000


@pytest.mark.xfail(strict=True, reason=(
    "issue 14 targets not met at the defaults: 64-82 % of the reference legs found (the misses mostly "
    "in a run 0.17-0.40 m wide that is not split -- two legs, or a leg merged with a neighbour -- or a "
    "split whose halves are dropped while no pair is confirmed there), 79-100 % of walker scans with a "
    "leg, 90-99 % of published legs on the walker (below 95 % on positive_1, 5, 7: the walker's leg "
    "0.15-0.3 m from a merged blob's reference point, legs in front of the background where the "
    "reference has no leg-sized blob, a tracked leg on the robot's structure next to the laser; "
    "bench/bench_real_shares.py --breakdown)"))
def test_issue_14_targets(shares: dict[str, dict[str, float]]) -> None:
    for bag, s in shares.items():
        assert s["legs_found"] >= 0.90 and s["published_on_walker"] >= 0.95, (bag, s)
        assert s["walker_scans_with_leg"] >= 0.95, (bag, s)     # issue 14 item 8
