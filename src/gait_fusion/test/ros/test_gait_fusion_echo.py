"""gait_echo over real DDS: steps and parameters published by an in-process
node come out of the installed executable as text lines and as JSON with the
values that were sent; it stops on SIGINT without rosout noise."""
from __future__ import annotations

import json
import signal
import subprocess
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from gait_fusion.ros.echo import known_type, parse_args

ROOT = Path(__file__).resolve().parents[4]
ECHO = ROOT / "install" / "gait_fusion" / "lib" / "gait_fusion" / "gait_echo"


class Echo:
    """gait_echo as a subprocess with its output lines collected."""

    def __init__(self, *args: str) -> None:
        self.proc = subprocess.Popen([str(ECHO), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     stdin=subprocess.DEVNULL)
        self.lines: list[str] = []
        self.changed = threading.Condition()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            with self.changed:
                self.lines.append(line.rstrip("\n"))
                self.changed.notify_all()

    def wait_lines(self, done: Any, timeout: float, publish: Any) -> list[str]:
        """Publish (``publish()``) until ``done(lines)`` (the subscriptions match at an unknown time)."""
        deadline = time.monotonic() + timeout
        with self.changed:
            while not done(self.lines) and time.monotonic() < deadline and self.proc.poll() is None:
                publish()
                self.changed.wait(0.2)
            return list(self.lines)


def publisher_node(context: Any) -> tuple[Any, Any, Any]:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PointStamped

    node = rclpy.create_node("echo_test_source", context=context)
    steps = node.create_publisher(PointStamped, "/gait/steps/left", 10)
    params = node.create_publisher(DiagnosticArray, "/gait/parameters", 10)
    return node, steps, params


def step_messages() -> tuple[Any, Any]:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import PointStamped

    contact = PointStamped()
    contact.header.frame_id = "lidar1"
    contact.header.stamp.sec, contact.header.stamp.nanosec = 1700000003, 308000000
    contact.point.x, contact.point.y = 1.473, -0.25
    values = {"side": "left", "t": "1700000003.308", "x": "1.473", "y": "-0.25", "step_length": "0.646",
              "stride_length": "nan", "step_time": "0.547", "step_width": "0.151"}
    arr = DiagnosticArray()
    arr.status.append(DiagnosticStatus(name="gait/step/left", message="step 2", hardware_id="lidar1",
                                       values=[KeyValue(key=k, value=v) for k, v in values.items()]))
    arr.status.append(DiagnosticStatus(name="gait/walk", message="so far", hardware_id="lidar1",
                                       values=[KeyValue(key="cadence", value="110.5")]))
    return contact, arr


def test_topic_types_follow_the_architecture() -> None:
    assert known_type("/gait/steps/right") == "geometry_msgs/msg/PointStamped"
    assert known_type("/gait/left/path") == "nav_msgs/msg/Path"
    assert known_type("/gait/right/state") == "nav_msgs/msg/Odometry"
    assert known_type("/gait/parameters") == "diagnostic_msgs/msg/DiagnosticArray"
    assert known_type("/lidar2/legs/left") == "geometry_msgs/msg/PoseWithCovarianceStamped"
    assert known_type("/lidar2/scan") == "sensor_msgs/msg/LaserScan"
    assert known_type("/something/else") is None
    assert parse_args([]).topics == ["/gait/steps/left", "/gait/steps/right", "/gait/parameters"]
    with pytest.raises(SystemExit):
        parse_args(["gait/parameters"])   # not absolute


@pytest.mark.ros
def test_json_lines_carry_the_published_values(ros_context: Any) -> None:
    node, steps, params = publisher_node(ros_context)
    contact, arr = step_messages()
    echo = Echo("/gait/steps/left", "/gait/parameters", "--json", "--count", "40")

    def publish() -> None:
        steps.publish(contact)
        params.publish(arr)

    def both(lines: list[str]) -> bool:
        return {json.loads(line)["topic"] for line in lines} == {"/gait/steps/left", "/gait/parameters"}

    echo.wait_lines(both, 60.0, publish)
    lines = echo.wait_lines(lambda lines: False, 60.0, publish)   # until --count 40 ends it
    echo.proc.wait(timeout=30)
    assert echo.proc.returncode == 0, echo.proc.stderr.read() if echo.proc.stderr else ""
    assert len(lines) == 40
    objects = [json.loads(line) for line in lines]
    by_topic = {o["topic"]: o for o in objects}
    assert set(by_topic) == {"/gait/steps/left", "/gait/parameters"}, lines
    point = by_topic["/gait/steps/left"]
    assert point["type"] == "geometry_msgs/msg/PointStamped"
    assert point["stamp"] == pytest.approx(1700000003.308, abs=1e-6)
    assert point["message"]["point"]["x"] == pytest.approx(1.473) and point["message"]["point"]["y"] == -0.25
    assert point["message"]["header"]["frame_id"] == "lidar1"
    status = by_topic["/gait/parameters"]["message"]["status"]
    assert status[0]["name"] == "gait/step/left"
    assert status[0]["values"]["step_length"] == pytest.approx(0.646)
    assert status[0]["values"]["stride_length"] is None   # nan: JSON has none
    assert status[0]["values"]["side"] == "left"
    assert status[1]["values"] == {"cadence": 110.5}
    node.destroy_node()


@pytest.mark.ros
def test_text_lines_and_clean_stop(ros_context: Any) -> None:
    node, steps, params = publisher_node(ros_context)
    contact, arr = step_messages()
    echo = Echo()   # the default topics

    def publish() -> None:
        steps.publish(contact)
        params.publish(arr)

    # one DiagnosticArray prints several lines: wait for its last (gait/walk), not its first
    lines = echo.wait_lines(lambda lines: any(line.startswith("/gait/steps/left") for line in lines)
                            and any(line.startswith("/gait/parameters gait/walk") for line in lines), 60.0, publish)
    echo.proc.send_signal(signal.SIGINT)
    _, err = echo.proc.communicate(timeout=5)
    assert echo.proc.returncode == 0, err
    assert "Failed to publish log message" not in err and "Traceback" not in err, err
    assert "/gait/steps/left t=1700000003.308 s x=1.473 y=-0.250 m (lidar1)" in lines, lines
    step = next(line for line in lines if line.startswith("/gait/parameters step"))
    assert "step left " in step and "step 0.646 m" in step and "stride - m" in step and "width 0.151 m" in step
    assert "/gait/parameters gait/walk [OK] so far: cadence=110.5000" in lines, lines
    node.destroy_node()
