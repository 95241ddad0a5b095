"""``rplidar_node``: RPLIDAR serial driver publishing the project's LaserScan.

Thin rclpy edge: declares and validates parameters, starts the
:class:`~lidar_driver.rplidar.transport.RplidarSupervisor` (which owns the port,
reconnects by itself and assembles scans), publishes scans with sensor-data
QoS, serves ``start_motor`` / ``stop_motor`` (std_srvs/Empty) and publishes
/diagnostics.  The motor is stopped on shutdown.
"""
from __future__ import annotations

import math
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import LaserScan
from std_srvs.srv import Empty

from lidar_driver.node_runtime import FinishingNode, ParameterSet, run_node
from lidar_driver.param_spec import ParamSpec, first_paragraph
from lidar_driver.rplidar.models import KNOWN_BAUDRATES
from lidar_driver.rplidar.scan_assembly import AUTO_GRID, AssemblerConfig
from lidar_driver.rplidar.transport import DriverConfig, RplidarSupervisor
from lidar_driver.scan import Scan
from lidar_driver.scan_msg import scan_to_msg


def _nonempty(v: Any) -> str | None:
    return None if str(v).strip() else "must not be empty"


def _baud(v: Any) -> str | None:
    return None if v == 0 or v in KNOWN_BAUDRATES else f"must be 0 (auto) or one of {KNOWN_BAUDRATES}"


def _angle(v: Any) -> str | None:
    return None if -math.pi <= v <= math.pi else "must lie in [-pi, pi]"


def _samples(v: Any) -> str | None:
    return None if v == AUTO_GRID or v == 0 or 16 <= v <= 20000 else \
        "must be -1 (fixed grid sized from the first turn), 0 (native) or 16..20000"


def _frequency(v: Any) -> str | None:
    return None if v == 0.0 or 1.0 <= v <= 20.0 else "must be 0 (model default) or 1..20 Hz"


def _positive(v: Any) -> str | None:
    return None if v > 0 else "must be > 0"


def _non_negative(v: Any) -> str | None:
    return None if v >= 0 else "must be >= 0"


PARAMETERS = (
    ParamSpec("serial_port", "/dev/ttyUSB0",
              "serial device or pyserial URL; prefer /dev/serial/by-path/... for several units",
              limits="not empty", validator=_nonempty, read_only=True),
    ParamSpec("serial_baudrate", 0, "baud rate; 0 = try the models' native rates",
              limits=f"0 or one of {list(KNOWN_BAUDRATES)}", validator=_baud, read_only=True),
    ParamSpec("frame_id", "laser", "frame id (= sensor name)", limits="not empty", validator=_nonempty,
              read_only=True),
    ParamSpec("topic_name", "scan", "LaserScan topic", limits="not empty", validator=_nonempty, read_only=True),
    ParamSpec("scan_mode", "", "scan mode name (device list); '' = the device's typical mode", read_only=True),
    ParamSpec("scan_frequency", 0.0, "rotation Hz where the motor allows it (PWM/RPM motors); 0 = the default 600 rpm",
              limits="0 or [1, 20] Hz", validator=_frequency, read_only=True),
    ParamSpec("inverted", False, "mounted upside down (angle_increment > 0)", read_only=True),
    ParamSpec("angle_min", -math.pi, "REP-103 lower angle limit (rad); outside -> inf",
              limits="[-pi, pi], < angle_max", validator=_angle, read_only=True),
    ParamSpec("angle_max", math.pi, "REP-103 upper angle limit (rad)", limits="[-pi, pi]", validator=_angle,
              read_only=True),
    ParamSpec("range_min", 0.05, "m; nearer -> inf", limits=">= 0", validator=_non_negative, read_only=True),
    ParamSpec("range_max", 0.0, "m; farther -> inf; 0 = the mode's maximum", limits=">= 0",
              validator=_non_negative, read_only=True),
    ParamSpec("samples_per_scan", AUTO_GRID, "-1 fixed grid sized from the first turn, 0 native, N fixed grid",
              limits="-1, 0 or [16, 20000]", validator=_samples, read_only=True),
    ParamSpec("watchdog_timeout", 0.5, "s without samples -> close the port, back off (<= 0.5 s), reopen", limits="> 0", validator=_positive,
              read_only=True),
    ParamSpec("diagnostics_period", 1.0, "s between /diagnostics", limits="> 0", validator=_positive,
              read_only=True),
)
"""``rplidar_node``'s parameters (all read-only: set them at start-up)."""


class RplidarNode(FinishingNode):
    """ROS node of one RPLIDAR: publishes LaserScans and /diagnostics from a supervised serial connection."""
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("rplidar_node", **kwargs)
        v = ParameterSet(self).declare_all(PARAMETERS)
        port, baud, frame, topic = v["serial_port"], v["serial_baudrate"], v["frame_id"], v["topic_name"]
        mode, freq, inverted = v["scan_mode"], v["scan_frequency"], v["inverted"]
        amin, amax, rmin, rmax = v["angle_min"], v["angle_max"], v["range_min"], v["range_max"]
        nscan, watchdog, diag_period = v["samples_per_scan"], v["watchdog_timeout"], v["diagnostics_period"]
        if amin >= amax:
            from lidar_driver.node_runtime import ParameterError
            raise ParameterError(f"angle_min={amin} must be < angle_max={amax}")
        self._assembler_cfg = AssemblerConfig(frame, nscan, inverted, amin, amax, rmin, rmax)
        self._pub = self.create_publisher(LaserScan, topic, qos_profile_sensor_data)
        self._diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_service(Empty, "start_motor", self._start_motor)
        self.create_service(Empty, "stop_motor", self._stop_motor)
        self._supervisor = RplidarSupervisor(
            DriverConfig(port, baud, mode, freq, watchdog, 0.5, self._assembler_cfg),
            self._publish, self._log)
        self._supervisor.start()
        self.create_timer(diag_period, self._publish_diagnostics)

    def _log(self, level: str, msg: str) -> None:
        logger = self.get_logger()
        if level == "warn":
            logger.warning(msg)
        elif level == "info":
            logger.info(msg)
        else:
            logger.debug(msg)

    def _publish(self, scan: Scan) -> None:
        self._pub.publish(scan_to_msg(scan))

    def _start_motor(self, request: Empty.Request, response: Empty.Response) -> Empty.Response:
        self.get_logger().info("start_motor")
        self._supervisor.request_motor(True)
        return response

    def _stop_motor(self, request: Empty.Request, response: Empty.Response) -> Empty.Response:
        self.get_logger().info("stop_motor")
        self._supervisor.request_motor(False)
        return response

    def _publish_diagnostics(self) -> None:
        st = self._supervisor.status
        status = DiagnosticStatus(name=f"{self.get_name()}: {self._assembler_cfg.frame_id}",
                                  hardware_id=st.info.serial_text if st.info else "")
        if not st.connected:
            status.level, status.message = DiagnosticStatus.ERROR, f"disconnected: {st.last_error}"
        elif st.health and st.health.status == 1:
            status.level, status.message = DiagnosticStatus.WARN, "device health warning"
        else:
            status.level, status.message = DiagnosticStatus.OK, "streaming" if st.motor_on else "motor stopped"
        values = {
            "model": st.info.model_name if st.info else "",
            "firmware": st.info.firmware_text if st.info else "",
            "hardware": str(st.info.hardware) if st.info else "",
            "serial": st.info.serial_text if st.info else "",
            "health": st.health.status_text if st.health else "",
            "health_error_code": str(st.health.error_code) if st.health else "",
            "scan_mode": st.mode.name if st.mode else "",
            "baudrate": str(st.baudrate),
            "motor_control": st.motor,
            "sample_rate_hz": f"{st.sample_rate:.1f}",
            "scans": str(st.scans),
            "checksum_failures": str(st.checksum_failures),
            "discarded_bytes": str(st.discarded_bytes),
            "pending_overflows": str(st.pending_overflows),
            "reconnects": str(st.reconnects),
        }
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag.publish(msg)

    def finish(self) -> None:
        """Stop the driver thread and the device."""
        self._supervisor.shutdown()


def main(args: list[str] | None = None) -> int:
    """Entry point of ``rplidar_node``."""
    return run_node(RplidarNode, args, parameters=PARAMETERS, summary=first_paragraph(__doc__))


if __name__ == "__main__":
    raise SystemExit(main())
