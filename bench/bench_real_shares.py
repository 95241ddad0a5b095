"""The detector at its defaults on the leg_tracker ROS 1 bags (no labels) against
the mover reference (leg_detector.testing.real_shares, the figures of
src/leg_detector/test/detection/test_real_scans_defaults.py): per bag the legs
found, walker scans with a leg, published legs on the walker; with
``--breakdown`` what the published legs off every mover are.

    python bench/bench_real_shares.py [--breakdown] [--workers 2] [BAG ...]

Bags: $GAIT_REAL_SCANS (default ../shared/data/real-scans/leg_tracker),
positive_*.bag unless named."""
from __future__ import annotations

import argparse
import os
import sys
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from leg_detector.testing.real_shares import OFF_WALKER_KINDS, off_walker, shares
from lidar_driver.recording.reader import read_scans

DEFAULT = Path(__file__).resolve().parents[2] / "shared" / "data" / "real-scans" / "leg_tracker"


def measure(job: tuple[Path, bool]) -> tuple[dict[str, float], Counter[str] | None]:
    """The shares of one bag and, when asked, the kinds of its published legs."""
    bag, breakdown = job
    scans = [s for _, s in read_scans(bag)]
    return shares(scans), off_walker(scans) if breakdown else None


def main(argv: list[str] | None = None) -> int:
    """Print one line per bag (and the breakdown)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("bags", nargs="*")
    ap.add_argument("--breakdown", action="store_true", help="kinds of the published legs off every mover")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    data = Path(os.environ.get("GAIT_REAL_SCANS", DEFAULT))
    bags = [data / b for b in args.bags] or sorted(data.glob("positive_*.bag"))
    if not bags:
        print(f"bench_real_shares: no bags in {data}: nothing measured")
        return 0
    with ProcessPoolExecutor(max(args.workers, 1)) as ex:
        results = list(ex.map(measure, [(b, args.breakdown) for b in bags]))
    for bag, (s, kinds) in zip(bags, results):
        print(f"{bag.name}: legs found {s['legs_found']:.3f}, walker scans with a leg "
              f"{s['walker_scans_with_leg']:.3f}, published on the walker {s['published_on_walker']:.3f} "
              f"({s['walker_scans']:.0f} walker scans)")
        if kinds is not None:
            total = sum(kinds.values())
            print(f"    published {total}: on a mover {kinds['on a mover']}; off: "
                  + ", ".join(f"{k} {kinds[k]}" for k in OFF_WALKER_KINDS))
    return 0


if __name__ == "__main__":
    sys.exit(main())
