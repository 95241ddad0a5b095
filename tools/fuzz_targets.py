"""Fuzz targets for the two byte-level readers of the project, their contract,
the seed corpus and a seeded mutation loop (used where atheris is absent and
by the CI test as a second, deterministic pass).

Targets (each takes the fuzzer's bytes):

* ``stream``: :class:`lidar_driver.rplidar.stream.ScanStreamParser` fed in
  chunks (the first byte picks the answer type and chunk size), its samples
  assembled into turns by :class:`lidar_driver.rplidar.scan_assembly.ScanAssembler`.
  Contract: no exception at all.
* ``mcap``, ``db3``, ``bag``: the bytes written as a ``.mcap`` / ``.db3`` /
  ROS 1 ``.bag`` file and read with :func:`lidar_driver.recording.reader.read_scans`.
  Contract: only :class:`~lidar_driver.recording.errors.RecordingError` (the
  documented ``RecordingDamaged``, or "not a ... file") escapes, with a
  message naming the file.

Every target also checks bounded memory while handling one input: the resident
peak (VmHWM, reset per input) and, where the contract holds
(``HEAP_CONTRACT``), the Python heap peak (tracemalloc) stay below
``MEMORY_FIXED + MEMORY_PER_BYTE * len(input)``.
"""
from __future__ import annotations

import os
import random
import tempfile
import tracemalloc
from collections.abc import Callable
from pathlib import Path

import numpy as np

from lidar_driver.recording import RecordingError, RecordingWriter, read_scans
from lidar_driver.rplidar.emulator import encoder as enc
from lidar_driver.rplidar.protocol import Descriptor
from lidar_driver.rplidar.scan_assembly import AssemblerConfig, ScanAssembler
from lidar_driver.rplidar.stream import ScanStreamParser
from lidar_driver.scan import Scan

CORPUS = Path(__file__).resolve().parents[1] / "test" / "fuzz_corpus"
ANSWER_TYPES = (None, 0x81, 0x82, 0x84, 0x85)
MEMORY_FIXED = 8 << 20
"""bytes: numpy/rosbags working set of one small input (a decoded turn, a typestore lookup)"""
MEMORY_PER_BYTE = 64
"""bytes of heap per input byte: the reader holds the file (1x), the parser its buffer and one
numpy copy of it (2x), decoded samples are 6 int64/float64 arrays per 1.25 input bytes at worst
(0x84: 96 samples in 132 bytes -> ~35x); 64x leaves room for transient concatenations"""
SCRATCH = Path(os.environ.get("FUZZ_SCRATCH", "/dev/shm" if os.path.isdir("/dev/shm") else tempfile.gettempdir()))


class ContractViolation(AssertionError):
    """A target broke its contract (an escaped exception or unbounded memory)."""


# ------------------------------------------------------------------ targets

def stream_target(data: bytes) -> None:
    """Parser + assembler on arbitrary bytes: must never raise."""
    if not data:
        return
    answer_type = ANSWER_TYPES[data[0] % len(ANSWER_TYPES)]
    chunk = 1 + (data[1] if len(data) > 1 else 0) * 3
    body = data[2:]
    parser = ScanStreamParser(answer_type=answer_type, expect_descriptor=answer_type is None,
                              sample_duration_us=100)
    assembler: ScanAssembler | None = None
    for i in range(0, len(body), chunk):
        samples = parser.feed(body[i:i + chunk], 0.001 * i)
        if assembler is None and parser.started:
            assembler = ScanAssembler(AssemblerConfig("fuzz"), parser.answer_type, 1e-4, 115200)
        if assembler is not None and samples.size:
            assembler.add(samples)


def recording_target(suffix: str) -> Callable[[bytes], None]:
    """A target that reads the bytes as a recording file ending in ``suffix``."""

    def target(data: bytes) -> None:
        fd, name = tempfile.mkstemp(suffix=suffix, dir=SCRATCH)
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
            try:
                for _ in read_scans(name):
                    pass
            except RecordingError as exc:
                if Path(name).name not in str(exc):
                    raise ContractViolation(f"error does not name the file: {exc}") from exc
        finally:
            os.unlink(name)

    return target


TARGETS: dict[str, Callable[[bytes], None]] = {
    "stream": stream_target,
    "mcap": recording_target(".mcap"),
    "db3": recording_target(".db3"),
    "bag": recording_target(".bag"),
}


def _resident_kb() -> tuple[int, int]:
    """(VmHWM, VmRSS) of this process in kB."""
    status = Path("/proc/self/status").read_text()
    return (int(status.split("VmHWM:")[1].split()[0]), int(status.split("VmRSS:")[1].split()[0]))


def _reset_resident_peak() -> None:
    Path("/proc/self/clear_refs").write_text("5")   # Linux: VmHWM := VmRSS


HEAP_CONTRACT = {"stream": True, "mcap": True, "db3": True, "bag": True}
"""Targets whose heap peak (tracemalloc) meets the budget: all of them since
``recording.py`` checks MCAP / ROS 1 length fields against the file size before
rosbags' indexed readers (which ``read(n)`` with n from the file) see the file."""


def checked(target: Callable[[bytes], None], heap: bool = True) -> Callable[[bytes], None]:
    """``target`` with the memory bound checked per input: resident peak (VmHWM) always,
    heap peak (tracemalloc, must be running) when ``heap``."""

    def run(data: bytes) -> None:
        bound = MEMORY_FIXED + MEMORY_PER_BYTE * len(data)
        _reset_resident_peak()
        rss0 = _resident_kb()[1]
        if heap:
            before = tracemalloc.get_traced_memory()[0]
            tracemalloc.reset_peak()
        target(data)
        grown = (_resident_kb()[0] - rss0) * 1024
        if grown > bound:
            raise ContractViolation(f"resident peak +{grown} B for a {len(data)} B input exceeds {bound} B")
        if heap:
            peak = tracemalloc.get_traced_memory()[1] - before
            if peak > bound:
                raise ContractViolation(f"heap peak {peak} B for a {len(data)} B input exceeds {bound} B")

    return run


# ------------------------------------------------------------------ seeds

def _scan_stream(answer_type: int, packets: int, rng: np.random.Generator) -> bytes:
    """A descriptor and ``packets`` packets of two turns (start flags at each turn)."""
    if answer_type == 0x81:
        ang = np.arange(packets) * 720.0 / packets
        return Descriptor(5, True, 0x81).encode() + enc.encode_standard_nodes(
            ang, rng.uniform(100, 5000, packets), np.full(packets, 20), np.mod(np.arange(packets), packets // 2) == 0)
    per, size = {0x82: (32, 84), 0x84: (96, 132), 0x85: (40, 84)}[answer_type]
    start = np.arange(packets) * 720.0 / packets
    flag = np.mod(np.arange(packets), packets // 2) == 0
    dist = rng.uniform(600, 3000, (packets, per))
    if answer_type == 0x82:
        caps = enc.encode_legacy_capsules(start, flag, dist, rng.integers(0, 64, (packets, per)))
    elif answer_type == 0x84:
        caps = enc.encode_ultra_capsules(start, flag, dist)
    else:
        caps = enc.encode_dense_capsules(start, flag, dist)
    return Descriptor(size, True, answer_type).encode() + caps.tobytes()


def _tiny_scans(n: int = 3, bins: int = 12) -> list[Scan]:
    rng = np.random.default_rng(3)
    return [Scan("lidar1", 10.0 + 0.1 * k, 0.0, -2 * np.pi / bins, 0.1 / bins, 0.1, 0.05, 12.0,
                 rng.uniform(0.5, 3.0, bins).astype(np.float32), np.zeros(bins, dtype=np.float32))
            for k in range(n)]


def _ros1_bag(path: Path, scans: list[Scan]) -> None:
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS1_NOETIC)
    t = ts.types
    with Writer(path) as w:
        conn = w.add_connection("/lidar1/scan", "sensor_msgs/msg/LaserScan", typestore=ts)
        for seq, s in enumerate(scans):
            sec, nsec = int(s.stamp), int(round((s.stamp % 1) * 1e9))
            hdr = t["std_msgs/msg/Header"](seq=seq, stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec),
                                           frame_id=s.frame_id)
            msg = t["sensor_msgs/msg/LaserScan"](
                header=hdr, angle_min=s.angle_min, angle_max=s.angle_max, angle_increment=s.angle_increment,
                time_increment=s.time_increment, scan_time=s.scan_time, range_min=s.range_min,
                range_max=s.range_max, ranges=np.asarray(s.ranges, np.float32),
                intensities=np.asarray(s.intensities, np.float32))
            w.write(conn, int(s.stamp * 1e9), ts.serialize_ros1(msg, conn.msgtype))


def write_seed_corpus(root: Path = CORPUS) -> dict[str, list[Path]]:
    """(Re)create the tiny seed files: ``root/<target>/seed_*``."""
    rng = np.random.default_rng(8)
    out: dict[str, list[Path]] = {}
    stream_dir = root / "stream"
    stream_dir.mkdir(parents=True, exist_ok=True)
    for k, t in enumerate((0x81, 0x82, 0x84, 0x85)):
        body = _scan_stream(t, 40 if t == 0x81 else 6, rng)
        p = stream_dir / f"seed_{t:02x}"
        # first byte 0: wait for the descriptor; second: chunks of 1 + 3*b bytes
        p.write_bytes(bytes((0, 5 + 20 * k)) + body)
        out.setdefault("stream", []).append(p)
    scans = _tiny_scans()
    with tempfile.TemporaryDirectory() as tmp:
        for storage, target in (("mcap", "mcap"), ("sqlite3", "db3")):
            bag = Path(tmp) / storage
            with RecordingWriter(bag, storage=storage) as w:
                for s in scans:
                    w.write_scan("/lidar1/scan", s)
            (root / target).mkdir(parents=True, exist_ok=True)
            src = next(bag.glob(f"*.{target}"))
            dst = root / target / f"seed.{target}"
            dst.write_bytes(src.read_bytes())
            out[target] = [dst]
    (root / "bag").mkdir(parents=True, exist_ok=True)
    dst = root / "bag" / "seed.bag"
    if dst.exists():
        dst.unlink()
    _ros1_bag(dst, scans)
    out["bag"] = [dst]
    return out


def seeds(target: str, root: Path = CORPUS) -> list[bytes]:
    return [p.read_bytes() for p in sorted((root / target).iterdir()) if p.is_file()]


# ------------------------------------------------------------------ mutation fuzzer

def mutate(data: bytes, rng: random.Random) -> bytes:
    """One to four classic mutations: bit flip, byte set, interesting int, insert, delete,
    truncate, duplicate a slice."""
    buf = bytearray(data or b"\0")
    for _ in range(rng.randint(1, 4)):
        op = rng.randrange(7)
        i = rng.randrange(len(buf)) if buf else 0
        if op == 0 and buf:
            buf[i] ^= 1 << rng.randrange(8)
        elif op == 1 and buf:
            buf[i] = rng.randrange(256)
        elif op == 2 and len(buf) >= 4:
            j = rng.randrange(len(buf) - 3)
            buf[j:j + 4] = rng.choice((0, 1, 0x7FFFFFFF, 0xFFFFFFFF, 0x80000000)).to_bytes(4, "little")
        elif op == 3:
            buf[i:i] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 16)))
        elif op == 4 and len(buf) > 1:
            del buf[i:i + rng.randint(1, 16)]
        elif op == 5 and len(buf) > 1:
            del buf[rng.randrange(1, len(buf)):]
        elif buf:
            j = rng.randrange(len(buf))
            buf[i:i] = buf[j:j + rng.randint(1, 64)]
    return bytes(buf)


def mutation_run(target: str, iterations: int, seed: int = 0) -> int:
    """``iterations`` mutated seeds through ``TARGETS[target]`` with the memory check;
    raises ContractViolation (with the reproducer's bytes saved) at the first failure.
    Returns the number of inputs run."""
    run = checked(TARGETS[target], HEAP_CONTRACT[target])
    pool = seeds(target)
    rng = random.Random(seed)
    started = not tracemalloc.is_tracing()
    if started:
        tracemalloc.start()
    try:
        for k in range(iterations):
            data = mutate(rng.choice(pool), rng)
            try:
                run(data)
            except Exception as exc:
                crash = SCRATCH / f"crash-{target}-{seed}-{k}"
                crash.write_bytes(data)
                raise ContractViolation(f"{target} input {k} (saved to {crash}): {type(exc).__name__}: {exc}") from exc
    finally:
        if started:
            tracemalloc.stop()
    return iterations


if __name__ == "__main__":
    for name, paths in write_seed_corpus().items():
        print(name, [f"{p.name} ({p.stat().st_size} B)" for p in paths])
