"""gait_graph --record: the recorder follows the replay's /clock (log time =
the replayed time the scans' headers carry), and wall time with a live source."""
from __future__ import annotations

from pathlib import Path

import yaml

from gait_fusion.graph import plan

CONFIG = Path(__file__).resolve().parents[4] / "config" / "triangle.yaml"
SHIPPED = Path(__file__).resolve().parents[4] / "data" / "sim" / "triangle_normal"


def _record_parameters(tmp_path: Path, source: str) -> dict:
    run_dir = tmp_path / source.split(":")[0]
    plan(CONFIG, source, resolve=lambda pkg, exe: exe, run_dir=run_dir, record=tmp_path / f"bag_{run_dir.name}")
    return yaml.safe_load((run_dir / "gait_graph_settings.yaml").read_text())["record"]["ros__parameters"]


def test_recorder_clock_follows_the_source(tmp_path: Path) -> None:
    assert _record_parameters(tmp_path, f"replay:{SHIPPED}")["use_sim_time"] is True
    assert "use_sim_time" not in _record_parameters(tmp_path, "sim")
