"""The scan assembler's pending turn is bounded: a stream whose start flag never
comes again (a fuzzer's favourite) is dropped at ``max_pending`` samples and
counted, and the next flagged turns assemble normally."""
from __future__ import annotations

import fuzz_targets  # noqa: E402
import numpy as np

from lidar_driver.rplidar.emulator import encoder as enc
from lidar_driver.rplidar.protocol import Descriptor
from lidar_driver.rplidar.scan_assembly import AssemblerConfig, ScanAssembler
from lidar_driver.rplidar.stream import ScanStreamParser

PER_CHUNK = 80            # 0x81 nodes (5 bytes, one sample each) per read
PER_TURN = 800            # samples per turn
PERIOD = 1e-4             # s per sample: 10 kHz -> 12.5 turns/s
RANGE_MM = 2000.0


def _nodes(first: int, count: int, flagged: bool) -> bytes:
    """Standard 0x81 nodes: the S bit is the only turn marker (capsule decoders also
    mark the angle's wrap, so a flagless stream is a 0x81 stream)."""
    k = first + np.arange(count)
    flag = (np.mod(k, PER_TURN) == 0) & flagged
    return enc.encode_standard_nodes(np.mod(k, PER_TURN) * 360.0 / PER_TURN, np.full(count, RANGE_MM),
                                     np.full(count, 20), flag)


def _feed(parser: ScanStreamParser, asm: ScanAssembler, data: bytes, t0: float) -> tuple[list, int]:
    """PER_CHUNK nodes per read, times at the nominal rate; returns (scans, largest pending)."""
    scans, held = [], 0
    for i in range(0, len(data), 5 * PER_CHUNK):
        t = t0 + (i // 5) * PERIOD
        scans += asm.add(parser.feed(data[i:i + 5 * PER_CHUNK], t))
        held = max(held, asm._held)
    return scans, held


def test_stream_without_start_flags_is_bounded_and_counted() -> None:
    parser = ScanStreamParser(sample_duration_us=100)
    asm = ScanAssembler(AssemblerConfig("bound"), 0x81, PERIOD, 1_000_000)
    assert asm.max_pending == 10_000   # 2 turns at 2 Hz at 10 kHz
    # one flagged turn start, then 40 turns (32000 samples) with no flag at all
    unflagged = 40 * PER_TURN
    head = Descriptor(5, True, 0x81).encode() + _nodes(0, 1, True) + _nodes(1, unflagged - 1, False)
    scans, held = _feed(parser, asm, head, 0.0)
    assert scans == []
    assert held <= asm.max_pending
    # dropped once, when one more read's samples passed the bound; then idle until a flag
    assert asm.overflows == 1
    assert asm.max_pending < asm.overflowed_samples <= asm.max_pending + PER_CHUNK
    # flags again: the stream recovers, turns assemble at the device's range
    scans, _ = _feed(parser, asm, _nodes(unflagged, 4 * PER_TURN, True), unflagged * PERIOD)
    assert len(scans) >= 2
    for scan in scans:
        r = np.asarray(scan.ranges)
        # q2 distances (0.25 mm) of a constant 2 m: exact to the quantum, interpolated or not
        assert np.all(np.abs(r[np.isfinite(r)] - RANGE_MM / 1000) <= 0.25e-3)
        assert np.isfinite(r).mean() > 0.95


def test_stream_fuzz_target_memory_holds_on_a_long_flagless_stream() -> None:
    """The fuzz target's memory contract on 200 kB of flagless nodes (the assembler
    started by one flag): resident and heap peaks within the per-input budget."""
    import tracemalloc
    data = bytes((0, 133)) + Descriptor(5, True, 0x81).encode() + _nodes(0, 1, True) + _nodes(1, 40_000, False)
    fuzz_targets.stream_target(data)
    tracemalloc.start()
    try:
        fuzz_targets.checked(fuzz_targets.stream_target)(data)
    finally:
        tracemalloc.stop()
