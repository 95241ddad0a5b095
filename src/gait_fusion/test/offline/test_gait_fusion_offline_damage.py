"""gait_offline on damaged copies of the shipped recording: undecodable scans are
skipped and counted in summary.json while the steps still agree with truth.json;
storage damage (a cut file) keeps the steps before it, reports the damage in
summary.json and exits 1."""
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from gait_fusion.offline.gait_offline import main as gait_offline
from gait_fusion.testing.evaluation import match
from lidar_driver.recording import Recording

ROOT = Path(__file__).resolve().parents[4]
BAG = ROOT / "data" / "sim" / "triangle_normal" / "triangle_normal.mcap"
PARAMS = ROOT / "config" / "triangle.yaml"
STEP_GOAL = 0.010   # as test_gait_fusion_sim: the step-length goal
BAD = {"/lidar1/scan": (40, 41, 90), "/lidar3/scan": (77,)}


def ranges_count_at(payload: bytes) -> int:
    """Byte offset of the ranges length field of a little-endian LaserScan CDR
    payload: encapsulation (4), stamp (8), frame_id (u32 + text + NUL, padded to 4),
    seven float32 fields (28)."""
    n = int.from_bytes(payload[12:16], "little")
    end = 16 + n
    end += (-(end - 4)) % 4
    return end + 28


class Contact:
    def __init__(self, d: dict) -> None:
        self.side, self.t, self.d = d["side"], float(d["t"]), d


def steps_of(out: Path) -> list[Contact]:
    from gait_fusion.report.tables import step_records
    return [Contact(r) for r in step_records(out / "steps.csv")]


def step_length_rmse(found: list[Contact], truth: list[Contact]) -> tuple[float, int]:
    pairs = match(found, truth, 0.15)
    err = [float(found[j].d["step_length"]) - truth[i].d["step_length"] for i, j in pairs.items()
           if math.isfinite(float(found[j].d["step_length"]))]
    return float(np.sqrt(np.mean(np.square(err)))), len(pairs)


@pytest.fixture(scope="module")
def truth() -> list[Contact]:
    assert BAG.exists(), f"{BAG}: the shipped recording (tracked in git) is missing"
    return [Contact(s) for s in json.loads((BAG.parent / "truth.json").read_text())["steps"]]


def test_undecodable_scans_skipped_counted_and_steps_still_true(tmp_path: Path, truth: list[Contact]) -> None:
    bag = tmp_path / "bad.mcap"
    shutil.copy(BAG, bag)
    data = bag.read_bytes()
    per_topic: dict[str, int] = {}
    times = []
    for m in Recording(BAG).messages(list(BAD)):
        k = per_topic[m.topic] = per_topic.get(m.topic, -1) + 1
        if k in BAD[m.topic]:
            at = ranges_count_at(m.data)
            bad = m.data[:at] + (0x7FFFFFF0).to_bytes(4, "little") + m.data[at + 4:]
            data = data.replace(m.data, bad, 1)   # same length: chunks and index intact
            times.append((m.topic, k, m.log_time_ns))
    bag.write_bytes(data)
    out = tmp_path / "out"
    assert gait_offline([str(bag), "--params", str(PARAMS), "-o", str(out), "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["skipped_messages"]["count"] == 4 and summary["damage"] is None
    named = summary["skipped_messages"]["first"]
    for topic, k, t in times:
        assert any(f"{topic} message {k} (log time {t // 10**9}.{t % 10**9:09d} s)" in n for n in named), named
    rmse, n = step_length_rmse(steps_of(out), truth)
    assert n >= len(truth) - 1 and rmse <= STEP_GOAL


def test_cut_recording_keeps_the_steps_before_the_damage(tmp_path: Path, truth: list[Contact], capsys) -> None:
    data = BAG.read_bytes()
    bag = tmp_path / "cut.mcap"
    bag.write_bytes(data[:int(len(data) * 0.7)])
    last = []
    try:
        for m in Recording(bag).messages():
            last.append(m.log_time_ns)
    except Exception:
        pass
    t_last = max(last) * 1e-9
    out = tmp_path / "out"
    assert gait_offline([str(bag), "--params", str(PARAMS), "-o", str(out), "--quiet"]) == 1
    assert "damaged at byte offset" in capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert "damaged" in summary["damage"] and summary["skipped_messages"]["count"] == 0
    before = [c for c in truth if c.t <= t_last - 0.7]   # settled: the stance after it is in the data
    assert len(before) >= 3
    found = steps_of(out)
    assert len(match(found, before, 0.15)) >= len(before) - 1
