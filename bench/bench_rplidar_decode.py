"""Decode throughput of the RPLIDAR driver per format (one core), in samples/s.

For each format: the stream parser alone, and the parser + scan assembler
(per-sample times, fixed grid: what the read thread does), fed 4 KiB reads as
from the port, against two references measured in the same run: the fastest
device's rate (S2: 32 k samples/s; goal >= 20x) and pyrplidar, a per-sample
Python port of the SDK, on the same bytes (speed-up = ours / pyrplidar).

    python bench/bench_rplidar_decode.py [--samples N]
"""
from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np
import pyrplidar_protocol as pyr

from lidar_driver.rplidar.emulator import encoder as enc
from lidar_driver.rplidar.protocol import Descriptor
from lidar_driver.rplidar.scan_assembly import AssemblerConfig, ScanAssembler
from lidar_driver.rplidar.stream import ScanStreamParser

DEVICE_RATE = 32000.0
FORMATS = {"0x81": (1, 5), "0x82": (32, 84), "0x84": (96, 132), "0x85": (40, 84)}
PERIOD_US = {"0x81": 100.0, "0x82": 125.0, "0x84": 31.25, "0x85": 31.25}


def packets(kind: str, samples: int) -> bytes:
    """A synthetic scan stream (packets only) of about ``samples`` samples, 600 rpm-like."""
    rng = np.random.default_rng(0)
    per, _ = FORMATS[kind]
    step = 360.0 * 10 * PERIOD_US[kind] * 1e-6   # deg per sample at 10 Hz
    if kind == "0x81":
        ang = np.mod(np.arange(samples) * step, 360.0)
        start = np.concatenate(([True], np.diff(ang) < 0))
        return enc.encode_standard_nodes(ang, rng.uniform(200, 8000, samples), np.full(samples, 40), start)
    m = samples // per
    start = np.mod(np.arange(m) * per * step, 360.0)
    dist = rng.uniform(600, 3000, (m, per))
    flags = np.zeros(m, bool)
    if kind == "0x82":
        caps = enc.encode_legacy_capsules(start, flags, dist, np.full((m, per), 12))
    elif kind == "0x84":
        caps = enc.encode_ultra_capsules(start, flags, dist)
    else:
        caps = enc.encode_dense_capsules(start, flags, dist)
    return caps.tobytes()


def rate(fn: Callable[[], int], min_time: float = 0.3) -> float:
    """Samples/s of ``fn`` (returns samples done), best of repeated runs over min_time."""
    best, spent = 0.0, 0.0
    while spent < min_time:
        t0 = time.perf_counter()
        n = fn()
        dt = time.perf_counter() - t0
        spent += dt
        best = max(best, n / dt)
    return best


def ours(kind: str, data: bytes, assemble: bool) -> Callable[[], int]:
    t = int(kind, 16)
    head = Descriptor(FORMATS[kind][1], True, t).encode()

    def run() -> int:
        parser = ScanStreamParser(sample_duration_us=round(PERIOD_US[kind]))
        asm = ScanAssembler(AssemblerConfig("b", range_max=30.0), t, PERIOD_US[kind] * 1e-6, 1000000)
        stream = head + data
        n = 0
        for i in range(0, len(stream), 4096):
            s = parser.feed(stream[i:i + 4096], i * 1e-5)
            n += s.size
            if assemble:
                asm.add(s)
        return n
    return run


def pyrplidar(kind: str, data: bytes) -> Callable[[], int]:
    per, size = FORMATS[kind]
    cls = {"0x81": pyr.PyRPlidarMeasurement, "0x82": pyr.PyRPlidarScanCapsule,
           "0x84": pyr.PyRPlidarScanUltraCapsule, "0x85": pyr.PyRPlidarScanDenseCapsule}[kind]

    def run() -> int:
        if kind == "0x81":
            return len([cls(data[i:i + 5]) for i in range(0, len(data), 5)])
        caps = [cls(data[i:i + size]) for i in range(0, len(data), size)]
        return sum(len(cls._parse_capsule(a, b)) for a, b in zip(caps, caps[1:]))
    return run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--samples", type=int, default=200_000)
    args = ap.parse_args()
    print(f"{'format':7s} {'parser/s':>11s} {'x32k':>6s} {'+assembler/s':>13s} {'x32k':>6s} "
          f"{'pyrplidar/s':>12s} {'speed-up':>9s}")
    for kind in FORMATS:
        data = packets(kind, args.samples)
        small = data[:len(data) // 20 // FORMATS[kind][1] * FORMATS[kind][1]]
        p = rate(ours(kind, data, False))
        a = rate(ours(kind, data, True))
        ref = rate(pyrplidar(kind, small))
        print(f"{kind:7s} {p:11.0f} {p / DEVICE_RATE:6.1f} {a:13.0f} {a / DEVICE_RATE:6.1f} "
              f"{ref:12.0f} {p / ref:8.0f}x")


if __name__ == "__main__":
    main()
