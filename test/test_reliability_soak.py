"""Soak and scale, short form: 8 simulated sensors at 10 Hz through 8 detectors and
the fusion for ~20 s (tools/soak.py runs the hour)."""
from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

import soak  # noqa: E402

SENSORS = 8
DURATION = 20.0
GROWTH_LIMIT_MB = 10.0
"""the issue's goal per node; a leak of one scan (~3 kB) per scan would be 8 kB/s x 14 s = 0.1 MB
here, so the short form only catches gross leaks: the hour-long script is the real check"""
DROP_FRACTION = 0.01
"""scans are best effort: on a loaded 2-core CI machine a detector may miss one; more than
1 % (about 2 of 180 per sensor) means it cannot keep up with 10 Hz"""


@pytest.mark.alone   # a real-time graph of 8 simulators and 8 detectors: a second worker's load makes the simulators fall behind and buffer
def test_eight_sensors_bounded_memory_and_no_drops(tmp_path: Path) -> None:
    report = soak.soak(SENSORS, DURATION, period=1.0, warmup=6.0, log_dir=tmp_path)
    print(report.table())
    assert not report.died, report.table()
    expected = {f"{s}_legs" for s in soak.sensor_names(SENSORS)} | {"gait_fusion"}
    assert expected <= set(report.nodes)
    for name, v in report.nodes.items():
        assert v["growth_mb"] < GROWTH_LIMIT_MB, f"{name} grew {v['growth_mb']:.1f} MB\n{report.table()}"
    for s, c in report.scans.items():
        # 10 Hz over the run minus the simulators' start-up (< 5 s) and the trimmed 2 x 2 s,
        # with 20 % slack for a loaded machine
        assert c["published"] >= 0.8 * 10 * (DURATION - 5 - 4), f"{s}: {c}"
        assert c["dropped"] <= DROP_FRACTION * c["published"], f"{s}: {c}\n{report.table()}"
    # the simulators' clocks never step and the fusion must not think so (one monitor per
    # sensor over both leg topics once took a new track's lagging backfill for clock steps)
    f = report.fusion
    assert f["clock_steps"] == f["switches"] == f["tracebacks"] == f["errors"] == 0, report.table()
