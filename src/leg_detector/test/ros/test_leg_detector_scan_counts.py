"""ScanCounts (pure): the scans missing from a stream are counted from the stamp
gaps, against a stream with known removals (analytic truth)."""
import numpy as np

from leg_detector.ros.scan_counts import ScanCounts

PERIOD = 0.1


def _stream(n: int, removed: set[int], jitter: float, seed: int = 0) -> np.ndarray:
    """Stamps of turns 0..n-1 every PERIOD s with uniform jitter, some turns removed."""
    rng = np.random.default_rng(seed)
    t = 1.7e9 + PERIOD * np.arange(n) + rng.uniform(-jitter, jitter, n)
    return t[[k for k in range(n) if k not in removed]]


def test_missing_scans_counted_from_stamp_gaps() -> None:
    removed = {3, 10, 11, 12, 40, 41, 77}
    counts = ScanCounts()
    # jitter up to a quarter period (an RPLIDAR's turn varies by a few %): rounding still exact
    for stamp in _stream(100, removed, 0.25 * PERIOD):
        counts.scan(float(stamp), PERIOD)
    assert counts.received == 100 - len(removed)
    assert counts.missing == len(removed)
    assert counts.out_of_order == 0


def test_out_of_order_and_first_last_stamps() -> None:
    counts = ScanCounts()
    stamps = _stream(20, set(), 0.0)
    for stamp in [*stamps[:10], stamps[5], *stamps[10:]]:  # one repeated (re-sent) turn
        counts.scan(float(stamp), PERIOD)
    assert counts.out_of_order == 1 and counts.missing == 0
    assert counts.first_stamp == stamps[0] and counts.last_stamp == stamps[-1]


def test_batches_and_legs_in_the_counters() -> None:
    counts = ScanCounts(published={"left": 0, "right": 0})
    counts.leg("left")
    counts.leg("left")
    counts.leg("right")
    counts.batch(3, 0.006)
    counts.batch(1, 0.004)
    d = counts.as_dict()
    assert d["legs_published"] == 3 and d["legs_published_left"] == 2
    assert d["batches"] == 2 and d["max_batch"] == 3 and d["scans_detected"] == 4
    assert abs(d["detect_mean_s"] - 0.0025) < 1e-12
