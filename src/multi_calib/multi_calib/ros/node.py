"""calib_node: live cylinder calibration over DDS (thin rclpy edge of the cores).

Subscribes every /<s>/scan (sensor-data QoS).  std_srvs/Trigger services:
~/capture (the cylinder in the last ``capture_duration`` s of every sensor's
scans becomes one position), ~/solve (eq. 12-13 then the joint GLS), ~/reset,
~/save (write the YAML again).  After a solve it sets its own
``extrinsics.<s>`` parameters, pushes them to the fusion and detector nodes
(rcl_interfaces/SetParameters), writes ``output_path`` and publishes the
latched (transient-local) ~/extrinsics PoseArray, one latched
geometry_msgs/TransformStamped per sensor on ~/transforms/<s> (header.frame_id
= reference, child_frame_id = <s>: the tf convention, p_ref = T p_s) and
~/markers MarkerArray (cylinder positions, sensors, every sensor's last scan
in the reference frame).
"""
from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np
from geometry_msgs.msg import Point, Pose, PoseArray, TransformStamped
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import LaserScan
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray

from leg_detector.shared.frames import Pose2D
from leg_detector.shared.params import SHARED_PARAMETERS, declare_shared
from lidar_driver.node_runtime import ParameterSet, run_node
from lidar_driver.param_spec import ParamSpec, first_paragraph
from lidar_driver.scan import Scan
from lidar_driver.scan_msg import scan_from_msg
from multi_calib.calib_io import write_extrinsics_yaml
from multi_calib.calibration import SolveSettings, calibrate, report_lines
from multi_calib.joint_gls import DEFAULT_RANGE_MODEL, CalibrationResult, default_range_model
from multi_calib.known_length import KnownDistance, parse_known_distance
from multi_calib.observation import CalibrationError
from multi_calib.position_capture import CapturedPosition, capture_position
from multi_calib.target import capture_static_scans

LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE)


def yaw_pose(p: Pose2D) -> Pose:
    """A geometry_msgs/Pose of a 2D pose (yaw as a quaternion about z)."""
    msg = Pose()
    msg.position.x, msg.position.y = p.x, p.y
    msg.orientation.z, msg.orientation.w = math.sin(p.yaw / 2.0), math.cos(p.yaw / 2.0)
    return msg


def transform_of(p: Pose2D, header: Any, child: str) -> TransformStamped:
    """The sensor's pose as a tf-style transform reference -> sensor."""
    msg = TransformStamped(header=header, child_frame_id=child)
    pose = yaw_pose(p)
    msg.transform.translation.x, msg.transform.translation.y = pose.position.x, pose.position.y
    msg.transform.rotation = pose.orientation
    return msg


PARAMETERS = (
    ParamSpec("capture_duration", 1.0, "scans per capture: the last N s (paper: 1 s)", bounds=(0.1, 30.0)),
    ParamSpec("output_path", "extrinsics.yaml", "ros__parameters YAML written after a solve and on ~/save",
              limits="a file path", validator=lambda v: None if v else "must be a file path"),
    ParamSpec("fusion_node", "gait_fusion", "node that receives extrinsics.<s> (empty = none)"),
    ParamSpec("detector_nodes", [""], "nodes that receive extrinsics.<s>; [''] = '<s>_legs' for every sensor"),
    ParamSpec("cylinder_radius_var", SolveSettings.radius_var,
              "variance of the error of cylinder_radius, R_rc (m^2): 1e-6 for a tape "
              "measurement, 1e-10 for a calipered pipe", bounds=(0.0, 1.0)),
    ParamSpec("min_spread", SolveSettings.min_spread, "positions closer than this are coincident (m)",
              bounds=(0.0, 10.0)),
    ParamSpec("max_iterations", SolveSettings.max_iterations, "joint GLS iteration limit", bounds=(1, 1000)),
    ParamSpec("target", "cylinder", "what ~/capture sees: 'cylinder' (one cylinder, moved between captures) or "
              "'static' (a static target of several cylinders, each a position)", limits="cylinder | static",
              validator=lambda v: None if v in ("cylinder", "static") else "must be 'cylinder' or 'static'"),
    ParamSpec("range_bias_sigma", DEFAULT_RANGE_MODEL.bias_sigma,
              "prior 1-sigma of each sensor's range bias, estimated with the poses (m); 0 = pose-only",
              bounds=(0.0, 1.0)),
    ParamSpec("known_distances", [""], "measured distances between captured positions, each "
              "'I:J:METRES[:SD]' (positions as ~/capture names them, SD default 0.001 m): they fix the range "
              "scale common to all sensors; [''] = none", limits="each I:J:METRES[:SD] or ''",
              validator=lambda v: _known_problem(list(v))),
)
"""``calib_node``'s own parameters; it declares the shared ones first (SHARED_PARAMETERS)."""


def _known_problem(items: list[str]) -> str | None:
    """Why ``known_distances`` cannot be used, or None."""
    try:
        known_distances(items)
    except ValueError as exc:
        return str(exc)
    return None


def known_distances(items: list[str]) -> tuple[KnownDistance, ...]:
    """The ``known_distances`` parameter's entries as KnownDistance (empty entries skipped)."""
    return tuple(parse_known_distance(i, "entry") for i in items if i)


class CalibNode(Node):
    """ROS node of the cylinder calibration: captures positions on request, solves, pushes the extrinsics to the other nodes and saves them."""
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("calib_node", **kwargs)
        self.params = ParameterSet(self)
        self.cfg = declare_shared(self.params, self, self._on_shared)
        p = self.params
        self.capture_duration = p.declare_all(PARAMETERS)["capture_duration"]
        self.buffers: dict[str, deque[Scan]] = {s: deque(maxlen=400) for s in self.cfg.sensors}
        self.positions: list[CapturedPosition] = []
        self.result: CalibrationResult | None = None
        self._param_clients: dict[str, AsyncParameterClient] = {}
        for s in self.cfg.sensors:
            self.create_subscription(LaserScan, f"/{s}/scan", lambda m, s=s: self._on_scan(s, m),
                                     qos_profile_sensor_data)
        self.pose_pub = self.create_publisher(PoseArray, "~/extrinsics", LATCHED)
        self.marker_pub = self.create_publisher(MarkerArray, "~/markers", LATCHED)
        self.transform_pubs = {s: self.create_publisher(TransformStamped, f"~/transforms/{s}", LATCHED)
                               for s in self.cfg.sensors}
        for name, cb in (("capture", self._capture), ("solve", self._solve), ("reset", self._reset),
                         ("save", self._save)):
            self.create_service(Trigger, f"~/{name}", cb)
        self.get_logger().info(f"calibrating {self.cfg.sensors} (reference {self.cfg.reference_sensor}, "
                               f"cylinder radius {self.cfg.cylinder_radius} m)")

    def _on_shared(self, cfg: Any) -> None:
        self.cfg = cfg

    def _on_scan(self, sensor: str, msg: LaserScan) -> None:
        try:
            self.buffers[sensor].append(scan_from_msg(msg))
        except (ValueError, TypeError) as exc:
            self.get_logger().warning(f"/{sensor}/scan: unusable message ({exc}); skipped")

    def recent(self, sensor: str) -> list[Scan]:
        """The buffered scans of ``sensor`` within the capture duration before its newest."""
        buf = self.buffers[sensor]
        if not buf:
            return []
        newest = buf[-1].stamp
        return [s for s in buf if s.stamp >= newest - self.params.get("capture_duration") + 1e-6]

    def _capture(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        scans = {s: self.recent(s) for s in self.cfg.sensors}
        first = max((p.index for p in self.positions), default=-1) + 1
        try:
            if self.params.get("target") == "static":
                found, notes = capture_static_scans(first, scans, self.cfg.cylinder_radius, self.cfg.noise)
            else:
                found, notes = [capture_position(first, scans, self.cfg.cylinder_radius, self.cfg.noise)], []
        except CalibrationError as exc:
            res.success, res.message = False, f"capture rejected: {exc}"
        else:
            self.positions.extend(found)
            res.success, res.message = True, "; ".join([p.describe() for p in found] + notes)
        self.get_logger().info(res.message)
        return res

    def _settings(self) -> SolveSettings:
        g = self.params.get
        return SolveSettings(radius_var=g("cylinder_radius_var"), min_spread=g("min_spread"),
                             max_iterations=g("max_iterations"),
                             range_model=default_range_model(g("range_bias_sigma")),
                             known_distances=known_distances(list(g("known_distances"))))

    def _solve(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        try:
            init, result = calibrate(self.positions, self.cfg.sensors, self.cfg.reference_sensor,
                                     self.cfg.cylinder_radius, self._settings())
        except CalibrationError as exc:
            res.success, res.message = False, f"solve failed, nothing changed: {exc}"
            self.get_logger().error(res.message)
            return res
        self.result = result
        lines = report_lines(init, result)
        params = [Parameter(f"extrinsics.{s}", Parameter.Type.DOUBLE_ARRAY, p.as_list())
                  for s, p in result.poses.items()]
        self.set_parameters(params)
        pushed = self._push(params)
        path = self._write(lines)
        self._publish(result)
        res.success = True
        res.message = "\n".join(lines + [f"pushed to {pushed}", f"wrote {path}"])
        self.get_logger().info(res.message)
        return res

    def _targets(self) -> list[str]:
        names = [self.params.get("fusion_node")]
        det = [d for d in self.params.get("detector_nodes") if d]
        names += det if det else [f"{s}_legs" for s in self.cfg.sensors]
        return [n for n in names if n]

    def _push(self, params: list[Parameter]) -> list[str]:
        """Asynchronous SetParameters to every target whose service is up."""
        pushed = []
        for name in self._targets():
            client = self._param_clients.setdefault(name, AsyncParameterClient(self, name))
            if not client.services_are_ready():
                self.get_logger().warning(f"{name}: parameter service not available; extrinsics not pushed")
                continue
            client.set_parameters(params).add_done_callback(lambda f, n=name: self._pushed(n, f))
            pushed.append(name)
        return pushed

    def _pushed(self, name: str, future: Any) -> None:
        resp = future.result()
        bad = [r.reason for r in getattr(resp, "results", []) if not r.successful]
        if bad:
            self.get_logger().error(f"{name} rejected the extrinsics: {bad}")

    def _write(self, lines: list[str]) -> str:
        assert self.result is not None
        path = self.params.get("output_path")
        write_extrinsics_yaml(path, self.result.poses, self.result.reference, comment="\n".join(lines),
                              range_bias=self.result.range_bias)
        return path

    def _save(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        if self.result is None:
            res.success, res.message = False, "nothing to save: call ~/solve first"
        else:
            try:
                res.success, res.message = True, f"wrote {self._write(report_lines_short(self.result))}"
            except OSError as exc:
                res.success, res.message = False, f"cannot write: {exc}"
        return res

    def _reset(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        n = len(self.positions)
        self.positions, self.result = [], None
        res.success, res.message = True, f"dropped {n} captured position(s)"
        return res

    def _publish(self, result: CalibrationResult) -> None:
        msg = PoseArray()
        msg.header.frame_id = result.reference
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.poses = [yaw_pose(result.poses[s]) for s in self.cfg.sensors]
        self.pose_pub.publish(msg)
        for s in self.cfg.sensors:
            self.transform_pubs[s].publish(transform_of(result.poses[s], msg.header, s))
        self.marker_pub.publish(self._markers(result, msg.header))

    def _markers(self, result: CalibrationResult, header: Any) -> MarkerArray:
        out = MarkerArray()
        cyl = Marker(header=header, ns="cylinder", id=0, type=Marker.SPHERE_LIST, action=Marker.ADD)
        cyl.scale.x = cyl.scale.y = cyl.scale.z = 2 * self.cfg.cylinder_radius
        cyl.color.r, cyl.color.a = 1.0, 0.8
        cyl.pose.orientation.w = 1.0
        cyl.points = [Point(x=float(c[0]), y=float(c[1])) for c in result.centres]
        out.markers.append(cyl)
        for i, s in enumerate(self.cfg.sensors):
            pose = result.poses[s]
            arrow = Marker(header=header, ns="sensors", id=i, type=Marker.ARROW, action=Marker.ADD)
            arrow.pose = yaw_pose(pose)
            arrow.scale.x, arrow.scale.y, arrow.scale.z = 0.3, 0.05, 0.05
            arrow.color.g = arrow.color.a = 1.0
            out.markers.append(arrow)
            scans = self.recent(s)
            if scans:
                pts = scans[-1].points()[scans[-1].valid_mask()]
                dots = Marker(header=header, ns=f"scan_{s}", id=i, type=Marker.POINTS, action=Marker.ADD)
                dots.scale.x = dots.scale.y = 0.02
                hue = i / max(len(self.cfg.sensors), 1)
                dots.color.r, dots.color.g, dots.color.b, dots.color.a = hue, 1.0 - hue, 0.5, 1.0
                dots.pose.orientation.w = 1.0
                dots.points = [Point(x=float(x), y=float(y)) for x, y in pose.apply(pts)]
                out.markers.append(dots)
        return out


def report_lines_short(result: CalibrationResult) -> list[str]:
    """One line per sensor: its pose [x, y, yaw] rounded to 6 digits."""
    return [f"{s}: {np.round(p.as_list(), 6).tolist()}" for s, p in result.poses.items()]


def main(args: list[str] | None = None) -> int:
    """Entry point of ``calib_node``."""
    return run_node(CalibNode, args, parameters=SHARED_PARAMETERS + PARAMETERS,
                    summary=first_paragraph(__doc__))


if __name__ == "__main__":
    raise SystemExit(main())
