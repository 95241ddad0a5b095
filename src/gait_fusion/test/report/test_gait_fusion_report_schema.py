"""The written tables against the documented schema (report.schema, docs/output_schema.md)."""
import csv
import json
import math
from pathlib import Path

import pytest

from gait_fusion.report.schema import SUMMARY_KEYS, TABLES, schema_markdown
from gait_fusion.report.tables import input_identity, read_csv, session, summary_document, write_tables
from gait_fusion.testing.walkway import AnalyticWalk

ROOT = Path(__file__).resolve().parents[4]


def written(tmp_path):
    walk = AnalyticWalk(bouts=2, turn_bouts=(1,), stance={"right": 0.6875, "left": 0.5625})
    s = session(walk.records(), t0=1000.0)
    rec = tmp_path / "rec.mcap"
    rec.write_bytes(b"0123456789")
    doc = summary_document(s, input_path=rec, parameters={"leg_radius": 0.055},
                           extrinsics={"lidar1": (0.0, 0.0, 0.0)},
                           sensor_noise={"range_noise_per_m": 0.001, "angle_noise_deg": 0.001, "source": "parameters"})
    write_tables(tmp_path / "out", s, doc)
    return tmp_path / "out", s


def test_docs_page_is_the_schema():
    assert (ROOT / "docs" / "output_schema.md").read_text() == schema_markdown(), \
        "docs/output_schema.md differs from report.schema: regenerate it with schema_markdown()"


@pytest.mark.parametrize("name", ["steps.csv", "strides.csv", "bouts.csv"])
def test_tables_have_the_schema_columns_and_types(tmp_path, name):
    out, _ = written(tmp_path)
    cols = TABLES[name]
    with open(out / name, encoding="utf-8", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == [c.name for c in cols]
    assert len(rows) > 1
    for r in rows[1:]:
        assert len(r) == len(cols)
        for c, v in zip(cols, r):
            if c.type == "int":
                assert v.lstrip("-").isdigit(), (name, c.name, v)
            elif c.type == "flag":
                assert v in ("", "0", "1"), (name, c.name, v)
            elif c.type == "float":
                assert v == "nan" or math.isfinite(float(v)), (name, c.name, v)
            else:
                assert c.name != "side" or v in ("left", "right")


def test_values_round_trip_and_time_convention(tmp_path):
    out, s = written(tmp_path)
    steps = read_csv(out / "steps.csv")
    assert len(steps) == len(s.table) == 24
    assert steps[0]["t_data_s"] == 1024.0 and steps[0]["t_rel_s"] == 24.0
    assert all(r["t_rel_s"] == pytest.approx(r["t_data_s"] - 1000.0) for r in steps)
    right = [r for r in steps if r["side"] == "right" and r["bout"] == 0]
    assert right[2]["stance_time"] == 0.6875 and right[2]["initial_double_support"] == 0.0625
    assert {r["excluded"] for r in steps if r["bout"] == 1} == {"turn"}
    assert sum(r["used"] for r in steps) == 11
    strides = read_csv(out / "strides.csv", TABLES["strides.csv"])
    assert len(strides) == 20 and {r["cycle_time"] for r in strides} == {1.0}
    bouts = read_csv(out / "bouts.csv", TABLES["bouts.csv"])
    assert [b["turn_steps"] for b in bouts] == [0, 12] and bouts[0]["cadence"] == 120.0


def test_summary_json_keys_and_provenance(tmp_path):
    out, _ = written(tmp_path)
    doc = json.loads((out / "summary.json").read_text(), parse_constant=lambda c: pytest.fail(f"non-JSON {c}"))
    assert set(SUMMARY_KEYS) <= set(doc)
    assert doc["input"]["size_bytes"] == 10
    # sha256 of b"0123456789"
    assert doc["input"]["sha256"] == "84d89877f0d4041efb6bf91a16f0248f2fd573e6af05c19f96bedb9f882f7882"
    assert doc["software"]["git_commit"] is None or len(doc["software"]["git_commit"].split("-")[0]) == 40
    assert doc["session"]["symmetry"]["stance_time"]["ratio"] == pytest.approx(0.5625 / 0.6875)
    assert doc["extrinsics"] == {"lidar1": [0.0, 0.0, 0.0]}


def test_directory_recording_identity(tmp_path):
    (tmp_path / "b.mcap").write_bytes(b"x" * 3)
    (tmp_path / "metadata.yaml").write_text("a: 1\n")
    ident = input_identity(tmp_path)
    assert ident["size_bytes"] == 8 and ident["files"] == ["b.mcap", "metadata.yaml"]
    (tmp_path / "b.mcap").write_bytes(b"y" * 3)
    assert input_identity(tmp_path)["sha256"] != ident["sha256"]


def test_footprint_numbers_on_each_foots_side():
    import numpy as np

    from gait_fusion.report.figures import label_offsets
    # walking along +x: the left foot's numbers above (+y), the right foot's below
    pts = np.array([[0.0, -0.1], [0.5, 0.1], [1.0, -0.1], [1.5, 0.1]])
    off = label_offsets(pts, np.array(["right", "left", "right", "left"]))
    assert (off[[1, 3], 1] > 8).all() and (off[[0, 2], 1] < -8).all()
    back = label_offsets(pts[::-1], np.array(["left", "right", "left", "right"]))   # walking back along -x
    assert (back[[0, 2], 1] < -8).all() and (back[[1, 3], 1] > 8).all()
