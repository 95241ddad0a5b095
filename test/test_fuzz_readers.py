"""Short CI runs of the fuzzers (tools/fuzz_run.py, atheris/libFuzzer, each in its
own process so the address-space cap never touches pytest), the harness checked
against known answers, and the defects the fuzzers found (fixed; each kept as a regression test)."""
from __future__ import annotations

import struct
import subprocess
import sys
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]

import fuzz_targets  # noqa: E402

from lidar_driver.recording import RecordingDamaged, read_scans  # noqa: E402
from lidar_driver.rplidar.stream import ScanStreamParser  # noqa: E402

FUZZ_RUN = ROOT / "tools" / "fuzz_run.py"
REGRESSIONS = fuzz_targets.CORPUS / "regressions"


def fuzz(target: str, *args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(FUZZ_RUN), target, *args], capture_output=True,
                          text=True, timeout=timeout)


# ------------------------------------------------------------ the harness itself

def test_seeds_are_the_truth_they_were_made_from() -> None:
    """The seed recordings hold the three scans they were written from (so the
    mutations start from the readers' real paths, not from the error path)."""
    truth = fuzz_targets._tiny_scans()
    for target in ("mcap", "db3", "bag"):
        path = next((fuzz_targets.CORPUS / target).iterdir())
        got = [s for _, s in read_scans(path)]
        assert len(got) == len(truth), target
        for g, t in zip(got, truth):
            assert g.stamp == pytest.approx(t.stamp, abs=1e-9)   # ns stamps
            np.testing.assert_array_equal(g.ranges, np.asarray(t.ranges, np.float32))


def test_stream_seeds_decode_every_packet() -> None:
    """Each stream seed is a descriptor and whole packets: decoding it discards nothing
    and yields the encoder's sample count: 40 nodes; 6 capsules in two turns (S = 1 at
    capsules 0 and 3 restarts the run, and a run of k capsules decodes k - 1) -> 4 x 32/96/40."""
    want = {"seed_81": 40, "seed_82": 4 * 32, "seed_84": 4 * 96, "seed_85": 4 * 40}
    for path in sorted((fuzz_targets.CORPUS / "stream").iterdir()):
        parser = ScanStreamParser(sample_duration_us=100)
        assert parser.feed(path.read_bytes()[2:], 0.0).size == want[path.name]
        assert parser.counters.discarded_bytes == 0


def test_harness_catches_escapes_and_memory() -> None:
    """A target that raises, or that holds 64 MB for a 1 kB input, breaks the contract."""
    def boom(data: bytes) -> None:
        raise KeyError("escaped")

    def hog(data: bytes) -> None:
        block = np.ones(8 << 20)   # 64 MB, touched: resident and traced
        block.sum()

    tracemalloc.start()
    try:
        with pytest.raises(KeyError):
            fuzz_targets.checked(boom)(b"x" * 1000)
        with pytest.raises(fuzz_targets.ContractViolation, match="peak"):
            fuzz_targets.checked(hog, heap=False)(b"x" * 1000)
        with pytest.raises(fuzz_targets.ContractViolation, match="peak"):
            fuzz_targets.checked(hog, heap=True)(b"x" * 1000)
        fuzz_targets.checked(fuzz_targets.stream_target)(b"\0" * 1000)
    finally:
        tracemalloc.stop()


# ------------------------------------------------------------ CI fuzz runs (~15 s)

@pytest.mark.parametrize("target,runs", [("stream", 400), ("mcap", 50), ("bag", 100)])
def test_fuzz_short_run(target: str, runs: int) -> None:
    """Coverage-guided: no exception escapes (recordings: only RecordingError), memory bounded."""
    out = fuzz(target, f"-runs={runs}", "-max_len=8192", "-seed=1", "-artifact_prefix=/tmp/fuzz_ci_")
    assert out.returncode == 0, out.stderr[-3000:]
    assert f"Done {runs} runs" in out.stderr


def test_fuzz_db3_mutation_run() -> None:
    """The seeded mutation fuzzer on .db3 (found the cut-float-column escape, fixed)."""
    out = fuzz("db3", "--mutation", "60", "--seed", "0")
    assert out.returncode == 0, out.stderr[-2000:]


# ------------------------------------------------------------ defects found (minimal reproducers)

def test_damaged_db3_reports_damage() -> None:
    """The page scanner's cut float column is damage naming file and offset (no struct.error escapes)."""
    with pytest.raises(RecordingDamaged) as err:
        for _ in read_scans(REGRESSIONS / "db3_float_cut.db3"):
            pass
    assert "db3_float_cut.db3" in str(err.value) and err.value.offset is not None


@pytest.mark.parametrize("width,serial_type", [(8, 7), (4, 4), (6, 5), (5, 12 + 2 * 5)])
def test_sqlite_record_column_cut_is_value_error(width: int, serial_type: int) -> None:
    """Every column kind cut by one byte raises ValueError (skipped as a damaged cell),
    and the uncut record decodes to its values."""
    from lidar_driver.recording.salvage.sqlite import _record
    body = bytes(range(1, width + 1))
    payload = bytes((2, serial_type)) + body
    assert len(_record(payload)) == 1
    with pytest.raises(ValueError):
        _record(payload[:-1])


def _seed_with(target: str, patch: dict[int, bytes]) -> bytes:
    data = bytearray(next((fuzz_targets.CORPUS / target).iterdir()).read_bytes())
    for at, value in patch.items():
        data[at:at + len(value)] = value
    return bytes(data)


@pytest.mark.parametrize("page_field", [b"\x00\x03", b"\x03\x00"])
def test_db3_implausible_page_size_is_damage(tmp_path: Path, page_field: bytes) -> None:
    """A page size SQLite never writes (3, 768) is damage at the header's offset, not a
    ZeroDivisionError or a byte-by-byte page walk."""
    bad = tmp_path / "pages.db3"
    bad.write_bytes(_seed_with("db3", {16: page_field}))
    with pytest.raises(RecordingDamaged, match="pages.db3") as err:
        for _ in read_scans(bad):
            pass
    assert "page size" in str(err.value)


def test_ros1_empty_op_field_is_skipped(tmp_path: Path) -> None:
    """A record whose header has an empty op= field (no IndexError escapes) inserted
    after the magic: it shifts every record, so the bag header's index_pos no longer
    points at one; the linear scan skips the bogus record, yields the seed's three
    scans, then reports the damage naming the file."""
    seed = next((fuzz_targets.CORPUS / "bag").iterdir()).read_bytes()
    magic = b"#ROSBAG V2.0\n"
    header = struct.pack("<I", 3) + b"op="
    bogus = struct.pack("<I", len(header)) + header + struct.pack("<I", 0)
    bad = tmp_path / "op.bag"
    bad.write_bytes(magic + bogus + seed[len(magic):])
    got: list = []
    with pytest.raises(RecordingDamaged, match="op.bag") as err:
        for _, scan in read_scans(bad):
            got.append(scan)
    truth = fuzz_targets._tiny_scans()
    assert [g.stamp for g in got] == pytest.approx([t.stamp for t in truth], abs=1e-9)
    assert "index_pos" in err.value.reason


@pytest.mark.parametrize("name", ["mcap_huge_length.mcap", "bag_huge_length.bag"])
def test_huge_length_field_is_damage_and_never_resident(name: str) -> None:
    """A length field claiming gigabytes: RecordingDamaged naming the file, and the
    resident peak stays within the per-input budget."""
    data = (REGRESSIONS / name).read_bytes()
    target = fuzz_targets.TARGETS[Path(name).suffix[1:]]
    target(data)   # warm imports / typestores
    fuzz_targets.checked(target, heap=False)(data)
    with pytest.raises(RecordingDamaged, match=name):
        for _ in read_scans(REGRESSIONS / name):
            pass


@pytest.mark.parametrize("name", ["mcap_huge_length.mcap", "bag_huge_length.bag"])
def test_huge_length_field_heap_peak(name: str) -> None:
    """The length pre-check sends the file to the linear scanner before rosbags can
    reserve what the field claims (gigabytes for a 4 kB file): the heap
    peak stays within the per-input budget."""
    data = (REGRESSIONS / name).read_bytes()
    target = fuzz_targets.TARGETS[Path(name).suffix[1:]]
    target(data)
    tracemalloc.start()
    try:
        fuzz_targets.checked(target, heap=True)(data)
    finally:
        tracemalloc.stop()


def test_mcap_footer_offset_off_record_is_salvaged_then_reported(tmp_path: Path) -> None:
    """A footer whose summary start points inside a record: the index is not used, the
    linear scan yields the seed's three scans, then RecordingDamaged names the file,
    the footer's offset and the field."""
    seed = next((fuzz_targets.CORPUS / "mcap").iterdir()).read_bytes()
    footer = len(seed) - 8 - 29                       # footer record: op, u64 length, 20-byte body
    assert seed[footer] == 0x02
    summary_start = struct.unpack_from("<Q", seed, footer + 9)[0]
    bad = tmp_path / "footer.mcap"
    bad.write_bytes(seed[:footer + 9] + struct.pack("<Q", summary_start + 3) + seed[footer + 17:])
    got: list = []
    with pytest.raises(RecordingDamaged, match="footer.mcap") as err:
        for _, scan in read_scans(bad):
            got.append(scan)
    truth = fuzz_targets._tiny_scans()
    assert [g.stamp for g in got] == pytest.approx([t.stamp for t in truth], abs=1e-9)
    assert err.value.offset == footer and "summary start" in err.value.reason
    assert err.value.message_index == len(truth)
