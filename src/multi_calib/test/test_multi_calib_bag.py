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


def _reversed_unrecognised(scan):
    """A turn written the way sllidar_ros2 writes it (positive increment, samples in reverse
    acquisition order, the read's duration as scan_time) but with range_min 0.05, which
    ``auto`` does not recognise: only ``scan_order: reversed`` brings it back."""
    from lidar_driver.scan import Scan

    n, read = scan.size, 0.88 * scan.scan_time
    return Scan(scan.frame_id, scan.stamp, scan.angle_min + (n - 1) * scan.angle_increment, -scan.angle_increment,
                read / (n - 1), read, 0.05, scan.range_max, scan.ranges[::-1].copy())


def _written(truth, sensor, stamp):
    """The simulated turn of ``sensor`` written with ``stamp``."""
    turn = min(truth[sensor], key=lambda s: abs(s.stamp - stamp))
    assert abs(turn.stamp - stamp) < 1e-6          # float seconds of 1.7e9: 2.4e-7 s apart
    return turn


def test_calibrate_bag_takes_the_scan_order_of_the_yaml(tmp_path, capsys):
    """``scan_order: {<s>: reversed}`` in the YAML's /**: the scans read back are the simulator's
    turns in acquisition order (bearings and samples exact, scan_time the period measured from the
    stamps); without it they stay as written; a bad order or an unknown sensor is one line, exit 2,
    nothing read."""
    from multi_calib.calibrate_bag import mapped_scans

    scen = preset("triangle", "calib", seed=7)
    truth = {}
    bag = tmp_path / "reversed_bag"
    with RecordingWriter(bag) as w:
        for k, scan in enumerate(simulate(scen)):
            if k < 60:
                truth.setdefault(scan.frame_id, []).append(scan)
                w.write_scan(f"/{scan.frame_id}/scan", _reversed_unrecognised(scan))
    sensors = [s.name for s in scen.sensors]
    topics = {f"/{s}/scan": s for s in sensors}
    orders = {s: "reversed" for s in sensors}
    got = list(mapped_scans(str(bag), topics, {}, [], orders))
    assert len(got) == 60
    for sensor, scan in got:
        ref = _written(truth, sensor, scan.stamp)
        # LaserScan's fields are float32: the bearings and ranges to its rounding
        last = ref.angle_min + (ref.size - 1) * ref.angle_increment
        assert abs(scan.angle_increment - ref.angle_increment) < 1e-9 and abs(scan.angle_min - ref.angle_min) < 1e-6
        assert abs(scan.angle_min + (scan.size - 1) * scan.angle_increment - last) < 1e-5
        np.testing.assert_allclose(scan.ranges, np.where(ref.ranges >= 0.05, ref.ranges, np.inf), rtol=1e-7)
    periods = [scan.scan_time for _, scan in got[len(sensors):]]
    assert np.allclose(periods, _written(truth, got[-1][0], got[-1][1].stamp).scan_time, rtol=0.02), periods
    as_written = next(mapped_scans(str(bag), topics, {}, []))[1]
    assert as_written.angle_increment > 0 > _written(truth, as_written.frame_id, as_written.stamp).angle_increment
    params = tmp_path / "params.yaml"
    for order, says in (({"lidar1": "backwards"}, "scan_order.lidar1: expected one of ['auto', 'acquisition', "
                         "'reversed'], got 'backwards'"), ({"lidar9": "reversed"}, "scan_order.lidar9: 'lidar9' "
                                                           "is not one of sensors")):
        params.write_text(yaml.safe_dump({"/**": {"ros__parameters": {
            "sensors": sensors, "cylinder_radius": scen.cylinder.radius, "scan_order": order}}}))
        assert run([str(bag), "--params", str(params), "-o", str(tmp_path / "x.yaml")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and says in err[0], err
