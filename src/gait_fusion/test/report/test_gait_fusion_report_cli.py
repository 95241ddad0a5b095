"""gait_graph --report as the fusion node's parameters."""
import yaml

from gait_fusion.graph.cli import parse_args, report_params


def test_report_params(tmp_path):
    assert report_params(None, tmp_path, "replay:x") == []
    (path,) = report_params(tmp_path / "out", tmp_path / "run", "replay:data/sim/triangle_normal")
    p = yaml.safe_load(path.read_text())["gait_fusion"]["ros__parameters"]
    assert p["report_dir"] == str((tmp_path / "out").resolve())
    assert p["report_input"].endswith("data/sim/triangle_normal")
    (path,) = report_params(tmp_path / "out", tmp_path / "run", "serial")
    assert "report_input" not in yaml.safe_load(path.read_text())["gait_fusion"]["ros__parameters"]
    assert parse_args(["config/triangle.yaml", "--report", "r"]).report.name == "r"
