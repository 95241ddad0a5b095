"""Reading LaserScans from a recording (lidar_driver.recording.reader.read_scans):
the direct mcap path against the path through rosbags (``direct=False``),
measured alternately in the same run,
CPU time of this process, best of N; the scans of both compared bit for bit.
Then the direct path's YAML loader: the rosbag2 subset parser
(lidar_driver.recording.rosbag2_yaml, used) against ``yaml.load(...,
Loader=yaml.CSafeLoader)``, measured alternately in the same run.

    python bench/bench_read_scans.py [--repeat N] [recording ...]

Default recordings: the shipped data/sim/triangle_normal (a rosbag2
directory), its .mcap file alone, and a four-fold copy (bench_gait_offline's
``_long_copy``: per-recording costs weigh as on a real session).
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

import lidar_driver.recording.direct as direct
from lidar_driver.recording import read_scans
from lidar_driver.recording.rosbag2_yaml import load as subset_load

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "data" / "sim" / "triangle_normal"


def cpu(fn) -> float:
    t0 = time.process_time()
    fn()
    return time.process_time() - t0


def identical(path: Path) -> bool:
    """Every (topic, Scan) of both paths equal: fields, types, array bytes."""
    a, b = list(read_scans(path)), list(read_scans(path, direct=False))
    if len(a) != len(b):
        return False
    for (ta, x), (tb, y) in zip(a, b):
        if ta != tb or vars(x).keys() != vars(y).keys():
            return False
        for name, u in vars(x).items():
            v = getattr(y, name)
            if isinstance(u, np.ndarray):
                if u.dtype != v.dtype or u.shape != v.shape or u.tobytes() != v.tobytes():
                    return False
            elif type(u) is not type(v) or (u != v and not (u != u and v != v)):
                return False
    return True


def measure(path: Path, repeat: int) -> None:
    n = sum(1 for _ in read_scans(path))
    first = cpu(lambda: sum(1 for _ in read_scans(path)))
    best = {True: np.inf, False: np.inf}
    for _ in range(repeat):
        for use_direct in (False, True):
            best[use_direct] = min(best[use_direct], cpu(lambda: sum(1 for _ in read_scans(path, direct=use_direct))))
    print(f"{path.name}: {n} scans, scans identical on both paths: {identical(path)}")
    for name, dt in (("through rosbags (before)", best[False]), ("direct (after)", best[True])):
        print(f"   {name:26s} {dt * 1e3:7.1f} ms  {dt / n * 1e6:6.1f} us/scan")
    print(f"   speed-up {best[False] / best[True]:.2f}x (first direct read in this process: {first * 1e3:.1f} ms)")
    yaml_loaders(path, repeat)


def csafe_load(text: str) -> object:
    return yaml.load(text, Loader=yaml.CSafeLoader)


def yaml_loaders(path: Path, repeat: int) -> None:
    """read_scans with the subset parser (before) and with CSafeLoader (after) as the direct path's loader."""
    loaders = {"subset parser (rosbag2_yaml)": subset_load, "yaml.CSafeLoader": csafe_load}
    best = dict.fromkeys(loaders, np.inf)
    scans = {}
    try:
        for _ in range(repeat):
            for name, load in loaders.items():
                direct.load = load
                best[name] = min(best[name], cpu(lambda: sum(1 for _ in read_scans(path))))
        for name, load in loaders.items():
            direct.load = load
            scans[name] = [(t, s.stamp, s.ranges.tobytes(), s.intensities.tobytes()) for t, s in read_scans(path)]
    finally:
        direct.load = subset_load
    a, b = best.values()
    print(f"   YAML loader, scans identical: {len(set(map(repr, scans.values()))) == 1}")
    for name, dt in best.items():
        print(f"   {name:26s} {dt * 1e3:7.2f} ms")
    print(f"   CSafeLoader / subset parser {b / a:.3f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recordings", nargs="*", type=Path)
    parser.add_argument("--repeat", type=int, default=9)
    args = parser.parse_args()
    if args.recordings:
        for path in args.recordings:
            measure(path, args.repeat)
        return
    sys.path.insert(0, str(ROOT / "bench"))
    from bench_gait_offline import _long_copy
    measure(SHIPPED, args.repeat)
    measure(SHIPPED / "triangle_normal.mcap", args.repeat)
    with tempfile.TemporaryDirectory() as tmp:
        measure(_long_copy(SHIPPED / "triangle_normal.mcap", Path(tmp) / "long", 4), args.repeat)


if __name__ == "__main__":
    main()
