"""gait_offline on a recording without the configured scan topics names the
LaserScan topics the recording has (or every topic when none is a LaserScan)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gait_fusion.offline.gait_offline import main
from lidar_driver.recording import RecordingWriter
from lidar_driver.scan import Scan

CONFIG = Path(__file__).resolve().parents[4] / "config" / "triangle.yaml"


def _recording(path: Path, scan_topic: str | None) -> Path:
    with RecordingWriter(path) as w:
        w.add_topic("/note", "std_msgs/msg/String")
        w.write_message("/note", 10**18, w.typestore.types["std_msgs/msg/String"](data="go"))
        if scan_topic is not None:
            w.write_scan(scan_topic, Scan("front", 1e9, 0.0, -0.0175, 2.8e-4, 0.1, 0.15, 12.0, np.full(360, 2.0)))
    return path


@pytest.mark.parametrize("scan_topic, named", [("/front/scan", "its LaserScan topics: /front/scan"),
                                               (None, "its topics: /note [std_msgs/msg/String]")])
def test_no_configured_scans_names_what_the_recording_has(tmp_path: Path, capsys: pytest.CaptureFixture,
                                                          scan_topic: str | None, named: str) -> None:
    bag = _recording(tmp_path / "rec", scan_topic)
    code = main([str(bag), "--params", str(CONFIG), "-o", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 3
    assert "no LaserScan on ['/lidar1/scan', '/lidar2/scan', '/lidar3/scan']" in err
    assert named in err
