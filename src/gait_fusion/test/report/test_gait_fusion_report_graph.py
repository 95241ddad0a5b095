"""gait_graph --report on a replay of the shipped walk: the live report has
gait_offline's columns, time origin and input identity, and the truth beside
the recording drawn and compared."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from gait_fusion.offline.gait_offline import main as gait_offline

pytestmark = [pytest.mark.ros, pytest.mark.slow]
ROOT = Path(__file__).resolve().parents[4]
SHIPPED = ROOT / "data" / "sim" / "triangle_normal"
CONFIG = ROOT / "config" / "triangle.yaml"


def test_graph_report_matches_offline_conventions(tmp_path):
    live, offline = tmp_path / "live", tmp_path / "offline"
    done = subprocess.run([sys.executable, "-m", "gait_fusion.graph.cli", str(CONFIG), "--source", f"replay:{SHIPPED}",
                           "--rate", "2", "--report", str(live)], capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert f"report: {live / 'report.html'}" in done.stdout + done.stderr
    assert gait_offline([str(SHIPPED), "--params", str(CONFIG), "-o", str(offline), "--quiet"]) == 0
    for name in ("steps.csv", "strides.csv", "bouts.csv"):
        head = [(d / name).read_text().splitlines()[0] for d in (live, offline)]
        assert head[0] == head[1], name
    a, b = (json.loads((d / "summary.json").read_text()) for d in (live, offline))
    assert a["t0_data_s"] == b["t0_data_s"]                  # both count t_rel_s from the first scan
    assert a["input"]["sha256"] == b["input"]["sha256"]
    assert a["truth"]["matched"]["true"] == b["truth"]["matched"]["true"] == 9
    assert a["truth"]["matched"]["matched"] >= 8
    page = (live / "report.html").read_text()
    assert "id=agreement" in page and "Gait report: live graph on triangle_normal" in page
