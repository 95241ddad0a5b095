"""bench_labelled_legs' reference: a labelled run of two legs side by side gives two centres."""
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "bench"))
import bench_labelled_legs as bench  # noqa: E402


def _arc(centre: np.ndarray, radius: float, n: int, rng: np.random.Generator) -> np.ndarray:
    """The ``n`` points of a circle seen from the origin (the half facing it), 1 mm noise."""
    facing = np.arctan2(-centre[1], -centre[0])
    phi = facing + np.linspace(-1.2, 1.2, n)
    pts = centre + radius * np.column_stack((np.cos(phi), np.sin(phi)))
    return pts + rng.normal(0.0, 0.001, pts.shape)


def test_two_legs_in_one_labelled_run_give_two_reference_centres() -> None:
    rng = np.random.default_rng(3)
    for seed in range(20):
        a = np.array([0.0, 0.8]) + rng.normal(0.0, 0.02, 2)
        b = a + np.array([0.14 + 0.04 * rng.random(), 0.0])
        run = np.concatenate((_arc(b, 0.07, 12, rng), _arc(a, 0.07, 12, rng)))   # one run, no gap
        legs = bench.one_or_two_legs(run)
        assert len(legs) == 2, seed
        centres = np.array([bench.run_centre(p) for p in legs])
        assert np.max(np.hypot(*(centres - np.array([b, a])).T)) < 0.01, (seed, centres)


def test_one_leg_stays_one_reference_centre() -> None:
    rng = np.random.default_rng(4)
    for _ in range(20):
        c = np.array([0.3, 1.0]) + rng.normal(0.0, 0.05, 2)
        legs = bench.one_or_two_legs(_arc(c, 0.06 + 0.03 * rng.random(), 20, rng))
        assert len(legs) == 1
