"""Every node executable stops on SIGINT and on SIGTERM by itself (no SIGKILL),
with nothing logged to a /rosout publisher whose context is gone; a missing
or malformed --params-file and a rejected parameter are one line naming the
file and the key, exit 2."""
from __future__ import annotations

import signal
import subprocess
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TRIANGLE = ROOT / "config" / "triangle.yaml"
ROSOUT_NOISE = "Failed to publish log message to rosout"
STOP_BOUND = 5.0
"""s from the signal to the exit: SIGINT/SIGTERM ends the spin within node_stop.POLL plus
the node's own destroy_node (threads joined with their own timeouts)"""


def exe(package: str, name: str) -> str:
    """install/<pkg>/lib/<pkg>/<exe>: what ``ros2 run <pkg> <exe>`` runs."""
    path = ROOT / "install" / package / "lib" / package / name
    assert path.exists(), f"{path} missing: run make setup"
    return str(path)


def ros_args(node: str, *extra: str) -> list[str]:
    return ["--ros-args", "--params-file", str(TRIANGLE), "-r", f"__node:={node}", *extra]


NODES = {
    "leg_detector_node": lambda tmp: [exe("leg_detector", "leg_detector_node"),
                                      *ros_args("lidar1_legs", "-p", "sensor:=lidar1")],
    "gait_fusion_node": lambda tmp: [exe("gait_fusion", "gait_fusion_node"), *ros_args("gait_fusion")],
    "calib_node": lambda tmp: [exe("multi_calib", "calib_node"), *ros_args("multi_calib")],
    "sim_lidar": lambda tmp: [exe("lidar_driver", "sim_lidar"), *ros_args("sim_lidar")],
    "rplidar_node": lambda tmp: [exe("lidar_driver", "rplidar_node"),
                                 *ros_args("lidar1_driver", "-p", f"serial_port:={tmp / 'no_such_port'}")],
    "record": lambda tmp: [exe("lidar_driver", "record"), "-o", str(tmp / "rec"), *ros_args("record")],
    "replay": lambda tmp: [exe("lidar_driver", "replay"), str(ROOT / "data" / "sim" / "triangle_normal"), "--loop",
                           *ros_args("replay")],
}


def node_in_graph(context: object, name: str) -> Callable[[], bool]:
    """True once a node called ``name`` is in the ROS graph (seen from ``context``)."""
    import rclpy

    probe = rclpy.create_node("shutdown_probe", context=context, start_parameter_services=False)
    return lambda: name in probe.get_node_names()


def start_and_stop(command: list[str], sig: signal.Signals, ready: Callable[[], bool] = lambda: False
                   ) -> tuple[int, str]:
    """Start ``command``, wait (event: its first log line, or ``ready()``) until it runs,
    send ``sig``; its exit code and everything it printed.  The exit must come within
    STOP_BOUND s."""
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            stdin=subprocess.DEVNULL)
    assert proc.stdout is not None
    lines: list[str] = []
    up = threading.Event()

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            lines.append(line)
            up.set()
        up.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + 60.0
        while not up.wait(0.1) and not ready() and time.monotonic() < deadline:
            pass
        assert up.is_set() or ready(), f"{command[0]} neither printed nor joined the graph within 60 s"
        assert proc.poll() is None, "".join(lines)
        proc.send_signal(sig)
        try:
            code = proc.wait(timeout=STOP_BOUND)
        except subprocess.TimeoutExpired:
            pytest.fail(f"{Path(command[0]).name} still running {STOP_BOUND} s after {sig.name}:\n{''.join(lines)}")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    reader.join(timeout=5.0)
    return code, "".join(lines)


@pytest.mark.ros
@pytest.mark.parametrize("name", sorted(NODES))
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_node_stops_on_signal_without_rosout_noise(name: str, sig: signal.Signals, tmp_path: Path,
                                                   ros_context: object) -> None:
    command = NODES[name](tmp_path)
    node = next(a.split(":=", 1)[1] for a in command if a.startswith("__node:="))
    code, out = start_and_stop(command, sig, node_in_graph(ros_context, node))
    assert code == 0, out
    assert ROSOUT_NOISE not in out, out
    assert "Traceback" not in out, out
    if name == "leg_detector_node":   # logged while the node is destroyed: reaches the console, context valid
        assert "counters at exit" in out, out


def run(command: list[str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(command, capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL)


@pytest.mark.ros
def test_params_file_missing_or_malformed_is_one_line(tmp_path: Path) -> None:
    detector = exe("leg_detector", "leg_detector_node")
    missing = run([detector, "--ros-args", "--params-file", str(tmp_path / "nope.yaml"), "-p", "sensor:=lidar1"])
    assert missing.returncode == 2
    assert missing.stderr.strip() == f"leg_detector_node: --params-file {tmp_path / 'nope.yaml'}: does not exist"
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    sensors: [lidar1, lidar2\n")
    malformed = run([detector, "--ros-args", "--params-file", str(bad), "-p", "sensor:=lidar1"])
    assert malformed.returncode == 2
    assert len(malformed.stderr.strip().splitlines()) == 1, malformed.stderr
    assert f"--params-file {bad}: not valid YAML at line 4" in malformed.stderr
    flat = tmp_path / "flat.yaml"
    flat.write_text("sensors: [lidar1]\n")
    no_section = run([detector, "--ros-args", "--params-file", str(flat), "-p", "sensor:=lidar1"])
    assert no_section.returncode == 2
    assert f"--params-file {flat}: sensors must hold 'ros__parameters:'" in no_section.stderr


@pytest.mark.ros
def test_wrong_type_names_file_and_key(tmp_path: Path) -> None:
    bad = tmp_path / "typed.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    sensors: 5\n")
    out = run([exe("leg_detector", "leg_detector_node"), "--ros-args", "--params-file", str(bad),
               "-p", "sensor:=lidar1", "-r", "__node:=lidar1_legs"])
    assert out.returncode == 2
    line = out.stderr.strip().splitlines()[-1]
    assert line.startswith("leg_detector_node [lidar1_legs]: parameter sensors:"), out.stderr
    assert "STRING_ARRAY" in line and f"in {bad}" in line, out.stderr
    assert "Traceback" not in out.stderr
