"""Recording + truth: rosbags and mcap_ros2 read back identical scans, equal to
what the simulator produced; truth.json round-trips; extrinsics map sensor
points into the reference frame as to_reference() maps world points."""
from __future__ import annotations

import math
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
from mcap_ros2.reader import read_ros2_messages
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from lidar_driver.scan import stamp_to_seconds
from lidar_driver.sim.raycast import simulate
from lidar_driver.sim.record import write_recording
from lidar_driver.sim.scene import preset
from lidar_driver.sim.truth import GroundTruth

WS = Path(__file__).resolve().parents[4]


def fields(msg: object) -> tuple:
    h = msg.header  # type: ignore[attr-defined]
    return (h.frame_id, h.stamp.sec, h.stamp.nanosec, msg.angle_min, msg.angle_increment,  # type: ignore[attr-defined]
            msg.time_increment, msg.scan_time, msg.range_min, msg.range_max,  # type: ignore[attr-defined]
            np.asarray(msg.ranges, dtype=np.float32).tobytes(),  # type: ignore[attr-defined]
            np.asarray(msg.intensities, dtype=np.float32).tobytes())  # type: ignore[attr-defined]


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, object, GroundTruth]:
    scen = preset("triangle", "walk", "normal", seed=5, duration=3.0)
    out = tmp_path_factory.mktemp("rec") / "walk"
    truth = write_recording(scen, out, plot=True)
    return out, scen, truth


def test_rosbags_and_mcap_ros2_read_identical_scans(recording: tuple) -> None:
    out, scen, _ = recording
    with AnyReader([out], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        via_rosbags = [(c.topic, t, fields(reader.deserialize(raw, c.msgtype)))
                       for c, t, raw in reader.messages()]
    mcaps = sorted(out.glob("*.mcap"))
    assert len(mcaps) == 1
    via_mcap = [(m.channel.topic, m.log_time_ns, fields(m.ros_msg)) for m in read_ros2_messages(str(mcaps[0]))]
    expected = list(simulate(scen))
    # whole 0.1 s turns inside 3 s: 30 for the phase-0 sensor, 29 for the two others
    assert len(via_rosbags) == len(via_mcap) == len(expected) == 30 + 29 + 29
    assert sorted(via_rosbags, key=lambda x: (x[1], x[0])) == sorted(via_mcap, key=lambda x: (x[1], x[0]))
    for (topic, log_ns, f), scan in zip(sorted(via_rosbags, key=lambda x: x[1]), expected):
        assert topic == f"/{scan.frame_id}/scan" and f[0] == scan.frame_id
        assert stamp_to_seconds(f[1], f[2]) == pytest.approx(scan.stamp, abs=5e-7)   # float64 ulp at 1.7e9 s
        assert log_ns == f[1] * 1_000_000_000 + f[2]              # log time = stamp
        assert f[4] < 0 and f[5] > 0                               # clockwise convention
        assert f[9] == np.asarray(scan.ranges, dtype=np.float32).tobytes()
    assert (out / "scene.png").stat().st_size > 10_000


def test_truth_round_trip_and_reference_frame(recording: tuple) -> None:
    out, scen, truth = recording
    loaded = GroundTruth.load(out)
    assert loaded.extrinsics == truth.extrinsics
    assert loaded.reference_sensor == "lidar1" and loaded.leg_radius == scen.walker.spec.leg_radius
    assert len(loaded.t) >= 100 * 3.0 and np.diff(loaded.times()).max() <= 0.01
    assert [s["step_length"] for s in loaded.steps] == pytest.approx([s["step_length"] for s in truth.steps],
                                                                     nan_ok=True)
    # a world point seen from every sensor: extrinsics (p_ref = R(yaw) p_s + t) == to_reference(world)
    pole = np.array([scen.poles[0].x, scen.poles[0].y])
    for s in scen.sensors:
        c, sn = math.cos(s.yaw), math.sin(s.yaw)
        p_sensor = np.array([[c, sn], [-sn, c]]) @ (pole - [s.x, s.y])
        x, y, yaw = loaded.extrinsics[s.name]
        ce, se = math.cos(yaw), math.sin(yaw)
        p_ref = np.array([[ce, -se], [se, ce]]) @ p_sensor + [x, y]
        assert p_ref == pytest.approx(loaded.to_reference(pole), abs=1e-9)
    assert loaded.extrinsics["lidar1"] == pytest.approx([0, 0, 0], abs=1e-12)
    ref = loaded.truth_in_reference()
    assert ref.frame == "lidar1"
    for a, b in zip(loaded.contacts, ref.contacts):
        assert [b["x"], b["y"]] == pytest.approx(list(loaded.to_reference(np.array([a["x"], a["y"]]))))
    t = np.array([loaded.t[10] + 0.0025])
    assert loaded.leg_position("left", t)[0] == pytest.approx(scen.walker.positions(t)["left"][0], abs=1e-6)


def test_bad_truth_and_existing_directory_are_reported(tmp_path: Path, recording: tuple) -> None:
    out, scen, _ = recording
    with pytest.raises(FileExistsError, match="exists"):
        write_recording(scen, out)
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "keep.txt").write_text("x")
    with pytest.raises(FileExistsError, match="not a recording"):
        write_recording(scen, tmp_path / "mine", overwrite=True)
    assert (tmp_path / "mine" / "keep.txt").exists()
    (tmp_path / "truth.json").write_text("{not json")
    with pytest.raises(ValueError, match="not valid truth JSON"):
        GroundTruth.load(tmp_path)


def test_cli_writes_a_recording_and_rejects_bad_arguments(tmp_path: Path) -> None:
    exe = WS / "install/lidar_driver/lib/lidar_driver/sim_record"
    out = tmp_path / "cli"
    env = dict(os.environ)
    ok = subprocess.run([str(exe), "--layout", "line", "--kind", "calib", "--duration", "1.0", "--no-plot",
                         "-o", str(out)], capture_output=True, text=True, env=env, timeout=120)
    assert ok.returncode == 0, ok.stderr
    assert (out / "truth.json").exists() and not (out / "scene.png").exists()
    assert GroundTruth.load(out).cylinder_radius == pytest.approx(0.10)
    bad = subprocess.run([str(exe), "--duration", "-1", "-o", str(tmp_path / "x")], capture_output=True,
                         text=True, env=env, timeout=120)
    assert bad.returncode == 2 and "duration" in bad.stderr


def test_shipped_scenario_matches_the_simulator() -> None:
    from itertools import islice

    from lidar_driver.recording import read_scans

    shipped = WS / "data/sim/triangle_normal"
    scen = preset("triangle", "walk", "normal", seed=0)
    fresh = list(islice(simulate(scen), 30))
    stored = [s for _, s in islice(read_scans(shipped), 30)]
    assert [s.frame_id for s in stored] == [s.frame_id for s in fresh]
    for a, b in zip(stored, fresh):
        assert np.array_equal(a.ranges, np.asarray(b.ranges, dtype=np.float32).astype(np.float64))
    truth = GroundTruth.load(shipped)
    assert truth.scenario["duration"] == pytest.approx(scen.duration)
    assert [s["t"] for s in truth.steps] == pytest.approx([s.t for s in scen.walker.steps()])
