"""Streaming parser for RPLIDAR scan output: never raises on bad input.

Feed it the bytes read from the port (with their receive time); it finds the
response descriptor (skipping a reset banner or any garbage), frames packets,
resynchronises after garbage the way the SDK does (sync bits of 0x81 nodes,
sync nibbles of capsules, §1.5-1.6 of the protocol notes), drops capsules with
a bad checksum together with the cached predecessor, restarts on a capsule
with S = 1, and returns decoded :class:`Samples` carrying the receive time of
the packet they came in.  Counters say what was lost.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from lidar_driver.rplidar.protocol import (
    DESCRIPTOR_SIZE,
    PACKET_SIZE,
    SYNC1,
    SYNC2,
    AnswerType,
    Descriptor,
    Samples,
    capsule_checksum_ok,
    capsule_start_flag,
    capsule_sync_ok,
    decode_dense_capsules,
    decode_legacy_capsules,
    decode_standard_nodes,
    decode_ultra_capsules,
    standard_node_sync_ok,
)


@dataclass
class StreamCounters:
    """Running counts of the byte stream: discarded bytes, checksum failures, restarts, packets, samples."""
    discarded_bytes: int = 0
    checksum_failures: int = 0
    restarts: int = 0
    packets: int = 0
    samples: int = 0


@dataclass
class ScanStreamParser:
    """Incremental decoder of one scan stream (one device, one started scan).

    ``answer_type`` None waits for a descriptor to learn it; a known type with
    ``expect_descriptor`` False starts framing packets at once."""

    answer_type: int | None = None
    sample_duration_us: int = 100
    expect_descriptor: bool = True
    counters: StreamCounters = field(default_factory=StreamCounters)

    def __post_init__(self) -> None:
        self._buf = bytearray()
        self._offset = 0            # stream offset of _buf[0]
        self._chunks: deque[tuple[int, float]] = deque()  # (end offset, rx time)
        self._cached: np.ndarray | None = None
        self._cached_end = 0
        self._last_sync = False
        self._have_descriptor = not self.expect_descriptor and self.answer_type is not None

    @property
    def packet_size(self) -> int:
        """Bytes per scan packet of the stream's answer type."""
        assert self.answer_type is not None, "packet size before the descriptor"
        return PACKET_SIZE[AnswerType(self.answer_type)]

    @property
    def started(self) -> bool:
        """Whether the stream's answer type is known (its response descriptor seen, or given without one)."""
        return self._have_descriptor

    def feed(self, data: bytes, rx_time: float) -> Samples:
        """Consume ``data`` (received at ``rx_time``); return the samples completed."""
        return self.feed_chunks([(data, rx_time)])

    def feed_chunks(self, chunks: list[tuple[bytes, float]]) -> Samples:
        """Consume several reads, each with its own receive time, in one decoding pass;
        every packet carries the receive time of the read that completed it."""
        for data, rx_time in chunks:
            self._buf += data
            self._chunks.append((self._offset + len(self._buf), rx_time))
        parts: list[Samples] = []
        if not self._have_descriptor:
            self._find_descriptor()
        if self._have_descriptor:
            parts = self._frame_packets()
        self._trim_chunks()
        out = Samples.concat(parts)
        self.counters.samples += out.size
        return out

    # -------------------------------------------------------------- framing

    def _consume(self, n: int, discarded: bool = False) -> None:
        del self._buf[:n]
        self._offset += n
        if discarded:
            self.counters.discarded_bytes += n

    def _find_descriptor(self) -> None:
        while len(self._buf) >= DESCRIPTOR_SIZE:
            i = self._buf.find(bytes((SYNC1, SYNC2)))
            if i < 0:
                self._consume(len(self._buf) - 1, discarded=True)
                return
            self._consume(i, discarded=True)
            if len(self._buf) < DESCRIPTOR_SIZE:
                return
            d = Descriptor.parse(bytes(self._buf[:DESCRIPTOR_SIZE]))
            ok_type = d.answer_type in PACKET_SIZE and d.size == PACKET_SIZE[AnswerType(d.answer_type)]
            if d.loop and ok_type and (self.answer_type is None or d.answer_type == self.answer_type):
                self.answer_type = d.answer_type
                self._consume(DESCRIPTOR_SIZE)
                self._have_descriptor = True
                return
            self._consume(1, discarded=True)

    def _sync_ok(self, b0: np.ndarray, b1: np.ndarray) -> np.ndarray:
        if self.answer_type == AnswerType.MEASUREMENT:
            return standard_node_sync_ok(b0, b1)
        return capsule_sync_ok(b0, b1)

    def _frame_packets(self) -> list[Samples]:
        size = self.packet_size
        parts: list[Samples] = []
        while len(self._buf) >= size:
            view = np.frombuffer(bytes(self._buf), dtype=np.uint8)
            n = view.size // size
            rows = view[:n * size].reshape(n, size)
            ok = self._sync_ok(rows[:, 0], rows[:, 1])
            good = int(n if ok.all() else np.argmin(ok))
            if good:
                parts.append(self._decode_rows(rows[:good].copy()))
                self._consume(good * size)
            if good < n:
                self._resync()
        return parts

    def _resync(self) -> None:
        """Drop bytes up to the next position whose two header bytes pass the sync test."""
        view = np.frombuffer(bytes(self._buf), dtype=np.uint8)
        if view.size < 2:
            return
        cand = np.flatnonzero(self._sync_ok(view[1:-1], view[2:])) + 1 if view.size > 2 else np.zeros(0, int)
        skip = int(cand[0]) if cand.size else view.size - 1
        self._consume(skip, discarded=True)

    # -------------------------------------------------------------- decoding

    def _decode_rows(self, rows: np.ndarray) -> Samples:
        size = rows.shape[1]
        ends = self._offset + size * np.arange(1, rows.shape[0] + 1, dtype=np.int64)
        self.counters.packets += rows.shape[0]
        if self.answer_type == AnswerType.MEASUREMENT:
            a, d, q, s = decode_standard_nodes(rows)
            return Samples(a, d, q, s, self._rx_times(ends), np.zeros_like(ends))
        return self._decode_capsules(rows, ends)

    def _decode_capsules(self, rows: np.ndarray, ends: np.ndarray) -> Samples:
        good = capsule_checksum_ok(rows)
        self.counters.checksum_failures += int((~good).sum())
        restart = capsule_start_flag(rows) & good
        self.counters.restarts += int(restart.sum())
        if self._cached is not None:
            rows = np.concatenate((self._cached[None, :], rows))
            ends = np.concatenate(([self._cached_end], ends))
            good = np.concatenate(([True], good))
            restart = np.concatenate(([False], restart))
        # a run = consecutive good capsules; a bad one or an S=1 one starts a new run
        breaks = ~good | restart
        run_id = np.cumsum(breaks)
        parts = []
        for rid in np.unique(run_id[good]):
            idx = np.flatnonzero((run_id == rid) & good)
            if idx.size >= 2:
                parts.append(self._decode_run(rows[idx], ends[idx]))
        last_ok = bool(good[-1])
        self._cached = rows[-1].copy() if last_ok else None
        self._cached_end = int(ends[-1])
        return Samples.concat(parts)

    def _decode_run(self, run: np.ndarray, ends: np.ndarray) -> Samples:
        t = self.answer_type
        pair_ends = ends[:-1]
        if t == AnswerType.CAPSULED:
            a, d, q, s = decode_legacy_capsules(run)
        elif t == AnswerType.ULTRA_CAPSULED:
            a, d, q, s = decode_ultra_capsules(run)
        else:
            (a, d, q, s), keep, self._last_sync = decode_dense_capsules(
                run, self.sample_duration_us, self._last_sync)
            pair_ends = pair_ends[keep]
        per = a.size // max(pair_ends.size, 1)
        packet_end = np.repeat(pair_ends, per)
        index = np.tile(np.arange(per, dtype=np.int64), pair_ends.size)
        return Samples(a, d, q, s, self._rx_times(packet_end), index)

    def _rx_times(self, packet_end: np.ndarray) -> np.ndarray:
        """Receive time of the read that completed each packet."""
        ends = np.array([c[0] for c in self._chunks], dtype=np.int64)
        times = np.array([c[1] for c in self._chunks], dtype=np.float64)
        i = np.searchsorted(ends, packet_end, side="left")
        return times[np.clip(i, 0, len(times) - 1)]

    def _trim_chunks(self) -> None:
        keep_from = min(self._offset, self._cached_end) if self._cached is not None else self._offset
        while len(self._chunks) > 1 and self._chunks[0][0] < keep_from:
            self._chunks.popleft()
