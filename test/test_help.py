"""Every node executable answers --help with its parameters and exits 0 without
starting rclpy (the installed console scripts, as ``ros2 run`` starts them)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from gait_fusion.ros import node as fusion
from leg_detector.ros import node as detector
from leg_detector.shared.params import SHARED_PARAMETERS
from lidar_driver.param_spec import ParamSpec
from lidar_driver.recording import record_node
from lidar_driver.rplidar import node as rplidar
from lidar_driver.sim import node as sim
from multi_calib.ros import node as calib

INSTALL = Path(__file__).resolve().parents[1] / "install"
REFUSED = 97
GUARD = f"""
import runpy, sys
import rclpy, rclpy.node
def refuse(*args, **kwargs):
    raise SystemExit({REFUSED})
rclpy.init = refuse
rclpy.node.Node.__init__ = refuse
sys.argv = sys.argv[1:]
runpy.run_path(sys.argv[0], run_name="__main__")
"""
"""runs an installed script with rclpy.init and Node() exiting {REFUSED}"""

NODES: list[tuple[str, str, tuple[ParamSpec, ...]]] = [
    ("lidar_driver", "rplidar_node", rplidar.PARAMETERS),
    ("lidar_driver", "sim_lidar", sim.PARAMETERS),
    ("lidar_driver", "record", record_node.PARAMETERS),
    ("leg_detector", "leg_detector_node", detector.PARAMETERS + SHARED_PARAMETERS),
    ("gait_fusion", "gait_fusion_node", fusion.PARAMETERS + SHARED_PARAMETERS),
    ("multi_calib", "calib_node", calib.PARAMETERS + SHARED_PARAMETERS),
]


def _exe(package: str, name: str) -> Path:
    path = INSTALL / package / "lib" / package / name
    assert path.is_file(), f"{path} missing: run make setup"
    return path


def _guarded(exe: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", GUARD, str(exe), *args], capture_output=True, text=True,
                          timeout=60)


@pytest.mark.parametrize(("package", "name", "specs"), NODES, ids=[n for _, n, _ in NODES])
def test_help_lists_every_parameter_and_exits_0(package: str, name: str, specs: tuple[ParamSpec, ...]) -> None:
    exe = _exe(package, name)
    plain = subprocess.run([str(exe), "--help"], capture_output=True, text=True, timeout=60)
    assert plain.returncode == 0, plain.stderr
    for spec in specs:
        assert f"  {spec.name} ({spec.type}, default {spec.default_shown}" in plain.stdout, spec.name
    guarded = _guarded(exe, "--help")
    assert guarded.returncode == 0, f"rclpy started for --help: {guarded.returncode} {guarded.stderr}"
    assert guarded.stdout == plain.stdout


def test_guard_stops_a_node_that_starts() -> None:
    """Without --help the same executable reaches rclpy.init: the guard is what the test above relies on."""
    assert _guarded(_exe("lidar_driver", "sim_lidar")).returncode == REFUSED
    ros_help = _guarded(_exe("lidar_driver", "sim_lidar"), "--ros-args", "-p", "seed:=1", "--help")
    assert ros_help.returncode == REFUSED, "--help after --ros-args belongs to rcl, not to the node"


@pytest.mark.parametrize(("package", "name", "expected"), [
    ("lidar_driver", "sim_record", "with its ground truth"),
    ("multi_calib", "calibrate_bag", "Nothing is written when the calibration fails."),
    ("gait_fusion", "gait_graph", "config graph config: a ros__parameters YAML"),
    ("lidar_driver", "replay", "--loop start again from the beginning"),
])
def test_tool_help_texts(package: str, name: str, expected: str) -> None:
    out = subprocess.run([str(_exe(package, name)), "--help"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0
    assert expected in " ".join(out.stdout.split())
