"""calibrate_bag on a real rosbag2 (mcap) recording of the simulator's triangle
calibration scenario, against the simulator's truth."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import yaml

from leg_detector.shared.frames import Pose2D
from lidar_driver.recording import RecordingWriter
from lidar_driver.sim.raycast import simulate
from lidar_driver.sim.scene import preset
from lidar_driver.sim.truth import GroundTruth
from multi_calib.calib_io import read_extrinsics_yaml
from multi_calib.calibrate_bag import run


def _record(tmp_path, layout="triangle"):
    scen = preset(layout, "calib", seed=7)
    bag = tmp_path / "calib_bag"
    with RecordingWriter(bag) as w:
        for scan in simulate(scen):
            w.write_scan(f"/{scan.frame_id}/scan", scan)
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump({"/**": {"ros__parameters": {
        "sensors": [s.name for s in scen.sensors], "reference_sensor": scen.reference_sensor,
        "cylinder_radius": scen.cylinder.radius, "range_noise_per_m": 0.001, "angle_noise_deg": 0.001}}}))
    return scen, bag, params


def test_calibrate_bag_recovers_truth(tmp_path, capsys):
    scen, bag, params = _record(tmp_path)
    out = tmp_path / "extrinsics.yaml"
    assert run([str(bag), "--params", str(params), "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert printed.count("position ") >= 5 and "residual RMS" in printed
    got = read_extrinsics_yaml(out)
    truth = GroundTruth.from_scenario(scen).extrinsics
    for s, t in truth.items():
        # 1-sigma of the GLS here is ~0.4 mm and ~0.01 deg (see test_multi_calib_gls); 3 mm / 0.1 deg
        # is > 5 sigma, still an order of magnitude below what a wrong association would give
        e = np.array(got[s].as_list()) - t
        assert np.all(np.abs(e[:2]) < 3e-3) and abs(e[2]) < np.deg2rad(0.1), (s, e)


def test_calibrate_bag_explicit_windows_and_failure_writes_nothing(tmp_path):
    scen, bag, params = _record(tmp_path)
    t0 = scen.t0
    wins = [f"{a - t0 + 0.1}:{b - t0 - 0.1}" for a, b in scen.cylinder.windows()]
    first = min(s.phase for s in scen.sensors)     # windows count from the first scan's stamp
    wins = [f"{float(w.split(':')[0]) - first:.3f}:{float(w.split(':')[1]) - first:.3f}" for w in wins]
    out = tmp_path / "ok.yaml"
    args = [str(bag), "--params", str(params), "-o", str(out)]
    assert run(args + sum((["--window", w] for w in wins), [])) == 0
    assert set(read_extrinsics_yaml(out)) == {s.name for s in scen.sensors}
    bad = tmp_path / "bad.yaml"
    assert run([str(bag), "--params", str(params), "-o", str(bad), "--window", wins[0]]) == 1
    assert not bad.exists()


def test_console_script_runs(tmp_path):
    scen, bag, params = _record(tmp_path)
    out = tmp_path / "cli.yaml"
    proc = subprocess.run([sys.executable, "-m", "multi_calib.calibrate_bag", str(bag), "--params",
                           str(params), "-o", str(out)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert isinstance(read_extrinsics_yaml(out)["lidar2"], Pose2D)
