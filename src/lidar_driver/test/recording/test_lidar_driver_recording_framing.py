"""The one MCAP record walker (lidar_driver.recording.framing) on records laid
out by hand after the MCAP spec ("Records": opcode u8, length u64 LE, body),
and ROS bag 2.0 record headers."""
from __future__ import annotations

import struct

import pytest

from lidar_driver.recording.framing import (
    FOOTER_HEAD,
    MCAP_MAGIC,
    McapRecordCut,
    mcap_record,
    mcap_records,
    ros1_fields,
    ros1_record,
)


def record(op: int, body: bytes) -> bytes:
    return bytes([op]) + struct.pack("<Q", len(body)) + body


def test_walker_gives_each_record_and_stops_where_told() -> None:
    parts = [record(0x01, b"\x04\x00\x00\x00ros2"), record(0x05, bytes(30)), record(0x0F, b"\x00" * 4),
             record(0x02, bytes(20))]
    buf = MCAP_MAGIC + b"".join(parts)
    starts = [8]
    for p in parts:
        starts.append(starts[-1] + len(p))
    walked = list(mcap_records(buf, 8, len(buf)))
    assert [(pos, op) for pos, op, _, _ in walked] == [(8, 0x01), (starts[1], 0x05), (starts[2], 0x0F), (starts[3], 0x02)]
    assert [(body, end) for _, _, body, end in walked] == [(s + 9, e) for s, e in zip(starts, starts[1:])]
    assert [op for _, op, _, _ in mcap_records(buf, 8, len(buf), stop=(0x02,))] == [0x01, 0x05, 0x0F]
    assert buf[starts[3]:starts[3] + 9] == FOOTER_HEAD


def test_a_record_cut_by_the_end_is_named() -> None:
    buf = record(0x05, bytes(30))
    with pytest.raises(McapRecordCut) as cut:
        mcap_record(buf, 0, len(buf) - 1)
    assert (cut.value.pos, cut.value.op, cut.value.length) == (0, 0x05, 30)
    with pytest.raises(McapRecordCut) as cut:
        list(mcap_records(buf + b"\x05\x01", 0, len(buf) + 2))   # a second record's header cut after 2 bytes
    assert (cut.value.pos, cut.value.op) == (len(buf), None)


def test_ros1_record_header_fields() -> None:
    fields = [b"op=\x02", b"conn=" + struct.pack("<I", 7), b"time=" + struct.pack("<II", 5, 6)]
    header = b"".join(struct.pack("<i", len(f)) + f for f in fields)
    data = b"payload"
    buf = struct.pack("<i", len(header)) + header + struct.pack("<i", len(data)) + data
    got, body, nxt, cut = ros1_record(buf, 0)
    assert got == {"op": b"\x02", "conn": struct.pack("<I", 7), "time": struct.pack("<II", 5, 6)}
    assert (body, nxt, cut) == (data, len(buf), False)
    assert ros1_record(buf[:-2], 0)[3] is True
    with pytest.raises(ValueError):
        ros1_fields(header[:-1])
