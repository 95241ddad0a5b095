"""CPU cost of the RPLIDAR emulator streaming the simulated walk (A1 Sensitivity,
0x84: the encoder's angle-compensation fixed point renders each batch of sample
times several times), with the walker positions computed once per batch of
times (rplidar_emulator) against the plain scenario (computed every render),
measured in the same run.

    python bench/bench_rplidar_emulator_scene.py [seconds of stream]
"""
from __future__ import annotations

import sys
import time

from lidar_driver.rplidar.emulator.device import EmulatedDevice
from lidar_driver.rplidar.emulator.server import make_scene
from lidar_driver.rplidar.models import PROFILES
from lidar_driver.sim.scene import preset, scene_ranges


def cpu_per_stream_second(scene: object, mode: str, seconds: float) -> float:
    prof = PROFILES["A1"]
    m = prof.mode_named(mode)
    dev = EmulatedDevice(prof, scene, epoch=0.0)
    dev._start(m, 3.0)
    samples = int(seconds / (m.us_per_sample * 1e-6))
    t0, n = time.process_time(), 0
    while n < samples:
        n += sum(p.truth.time.size for p in dev.produce_ahead(0.04))
    return (time.process_time() - t0) / seconds


def main() -> None:
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 3.0
    scenario = preset("triangle", "walk", "normal", 0)

    def plain(angles, times):   # the baseline: every render recomputes the walker
        return scene_ranges(scenario, "lidar1", angles, scenario.t0 + times)

    for mode in ("Sensitivity", "Express"):
        base = cpu_per_stream_second(plain, mode, seconds)
        memo = cpu_per_stream_second(make_scene("sim:triangle:walk:normal:0:lidar1", "empty"), mode, seconds)
        room = cpu_per_stream_second(make_scene("room"), mode, seconds)
        print(f"A1 {mode:11s}: CPU s per s of stream: plain scenario {base:.3f}, emulator scene {memo:.3f} "
              f"(x{base / memo:.2f} faster), analytic room {room:.3f}")


if __name__ == "__main__":
    main()
