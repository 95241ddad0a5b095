"""Decode throughput of the RPLIDAR stream parser per format (one core), in
samples/s, and its ratio to the fastest device's rate (S2: 32 k samples/s).
Goal: >= 20x.  Input arrives in 4 KiB reads, as from the port."""
from __future__ import annotations

import time

import numpy as np

from lidar_driver import rplidar_encoder as enc
from lidar_driver.rplidar_protocol import Descriptor
from lidar_driver.rplidar_stream import ScanStreamParser

DEVICE_RATE = 32000.0


def stream(kind: str, samples: int) -> bytes:
    rng = np.random.default_rng(0)
    if kind == "0x81":
        ang = np.arange(samples) * 0.5
        return Descriptor(5, True, 0x81).encode() + enc.encode_standard_nodes(
            ang, rng.uniform(200, 8000, samples), np.full(samples, 40), np.mod(np.arange(samples), 720) == 0)
    per, size, t = {"0x82": (32, 84, 0x82), "0x84": (96, 132, 0x84), "0x85": (40, 84, 0x85)}[kind]
    m = samples // per
    start = np.arange(m) * 4.0
    dist = rng.uniform(600, 3000, (m, per))
    flags = np.zeros(m, bool)
    caps = {"0x82": lambda: enc.encode_legacy_capsules(start, flags, dist, np.full((m, per), 12)),
            "0x84": lambda: enc.encode_ultra_capsules(start, flags, dist),
            "0x85": lambda: enc.encode_dense_capsules(start, flags, dist)}[kind]()
    return Descriptor(size, True, t).encode() + caps.tobytes()


def main() -> None:
    print(f"{'format':8s} {'samples/s':>12s} {'x 32k/s':>8s}")
    for kind in ("0x81", "0x82", "0x84", "0x85"):
        data = stream(kind, 200_000)
        parser = ScanStreamParser(sample_duration_us=31)
        t0 = time.perf_counter()
        n = sum(parser.feed(data[i:i + 4096], 0.0).size for i in range(0, len(data), 4096))
        dt = time.perf_counter() - t0
        print(f"{kind:8s} {n / dt:12.0f} {n / dt / DEVICE_RATE:8.1f}")


if __name__ == "__main__":
    main()
