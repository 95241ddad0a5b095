"""The fixed angular grid against the analytic scene at each bin's own bearing.

Device bytes (A1 Express, 0x82: 394 samples a turn, 0.91 deg apart) go through the
parser and the assembler at their due times; the room scene (walls and shin-sized
circles, static) is evaluated at every bin's centre bearing.  Bound per bin: the
range rounding of 0x82 (1 mm: 0.5 mm) plus the chord error of linear
interpolation over one sample step h, h^2/8 max|r''| ~ |r(a+h) - 2 r(a) + r(a-h)| / 8,
taken x2 (the curvature varies over the step), plus |dr/da| times the decoders'
angle truncation (as in test_lidar_driver_rplidar_timing), + float32.  A bin holding its
nearest sample instead is off by |dr/da| times up to h/2: 8 mm on a wall at 2-3 m
and 45 deg, up to 30 mm at a circle's flank, so this fails without the
interpolation."""
from __future__ import annotations

import numpy as np

from lidar_driver.rplidar.emulator.device import EmulatedDevice, room_scene
from lidar_driver.rplidar.models import PROFILES
from lidar_driver.rplidar.scan_assembly import AssemblerConfig, ScanAssembler
from lidar_driver.rplidar.stream import ScanStreamParser

TRUNCATION = np.radians(1 / 64 + 96 / 65536 + 90 / 16384)   # decoders' angle truncation (q6 + q14 + increment)
ONE_SURFACE = 0.05   # m over +-h: the assembler's SURFACE_JUMP_M


def test_bin_ranges_are_the_scene_at_the_bin_bearing() -> None:
    prof = PROFILES["A1"]
    m = prof.mode_named("Express")
    scene = room_scene()
    dev = EmulatedDevice(prof, scene)
    parser = ScanStreamParser(sample_duration_us=max(1, round(m.us_per_sample)))
    asm = ScanAssembler(AssemblerConfig("f", range_max=m.max_distance_m), m.answer_type, m.us_per_sample * 1e-6,
                        prof.baudrate)
    parser.feed(dev._start(m, 100.0), 100.0)
    scans = []
    while len(scans) < 5:
        for p in dev.produce_ahead(0.02):
            scans += asm.add(parser.feed(p.data, p.due))
    h = np.radians(360.0 / 394)
    checked = 0
    for s in scans[1:]:
        a = s.angles()
        truth = scene(a, s.sample_times())
        fin = np.isfinite(s.ranges) & np.isfinite(truth)
        lo, hi = scene(a - h, s.sample_times()), scene(a + h, s.sample_times())
        smooth = fin & (np.abs(hi - lo) <= ONE_SURFACE)   # one surface around the bin: interpolated there
        slope = np.abs(hi - lo)[smooth] / (2 * h)
        bound = 0.0005 + 2 * np.abs(hi - 2 * truth + lo)[smooth] / 8 + slope * TRUNCATION + 1e-6
        err = np.abs(s.ranges[smooth] - truth[smooth])
        assert np.all(err <= bound), f"{np.sum(err > bound)} of {err.size} bins off, worst {err.max() * 1e3:.2f} mm"
        checked += smooth.sum()
    assert checked > 0.5 * 4 * scans[1].size   # steep wall stretches (|dr| > 5 cm a step) keep their nearest sample
