"""leg_detector_node: one per sensor.  /<sensor>/scan (sensor-data QoS) ->
/<sensor>/legs/left, /<sensor>/legs/right (PoseWithCovarianceStamped, see
observation_msg) and /<sensor>/legs/markers (MarkerArray: centres, 3-sigma
covariance ellipses, walking area); /diagnostics every second (steady clock):
``<node>: counters`` with scans received, scans missing from the stamp sequence,
legs published, detection cost (leg_detector.ros.scan_counts), and ``clock_steps``,
``clock_steps_back``/``_forward``, ``last_clock_step_s`` (lidar_driver.stamp_monitor);
``<node>: sensor model`` with the noise model in use and the one measured from
the sensor's scans (leg_detector.shared.noise_estimation: R_d floor and k,
R_phi, their standard errors, range steps, scan period, missed turns), the
walker's leg radii and the chi-square gate's record (WARN with the measured
residual when it rejects most leg-sized fits).
A scan stamp that steps back, or forward far beyond the scan period while the
scans kept coming, is logged as a warning naming the sensor and the step; the
side tracks restart at that scan (tracking across a clock step is meaningless)
and detection goes on.

The subscription callback only converts and queues a scan; a worker thread
detects whatever has queued in one ``detect_many`` call (the batched fitters:
~0.4 ms a scan in a batch of 90 against ~6 ms alone), so a detector that
falls behind (a fast replay, a loaded machine) catches up instead of letting
the DDS queue overflow.  The results equal scan-by-scan detection; markers are
drawn for the newest scan of a batch only."""
from __future__ import annotations

import threading
import time
from collections import deque
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseWithCovarianceStamped
from rclpy.clock import Clock, ClockType
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import LaserScan
from visualization_msgs.msg import Marker, MarkerArray

from leg_detector.detection.clustering import ClusteringParams
from leg_detector.detection.detector import DEFAULT_RADIUS_ERROR_VAR, DetectorConfig, LegDetector, ScanDetections
from leg_detector.detection.walkway import polygon_from_flat, polygon_in_sensor_frame
from leg_detector.ros.observation_msg import observation_to_msg
from leg_detector.ros.scan_counts import ScanCounts
from leg_detector.shared import config as sc
from leg_detector.shared.observation import METHODS, SIDES
from leg_detector.shared.params import SHARED_PARAMETERS, declare_shared
from lidar_driver.node_runtime import FinishingNode, ParameterError, ParameterSet, run_node
from lidar_driver.param_spec import ParamSpec, first_paragraph
from lidar_driver.scan import seconds_to_stamp
from lidar_driver.scan_msg import (
    SCAN_ORDERS,
    ScanPeriodTracker,
    recognise_convention,
    scan_from_msg,
    to_project_convention,
)
from lidar_driver.stamp_monitor import StampMonitor

SCAN_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50, reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)
"""sensor-data QoS (best effort: matches best-effort and reliable scan publishers) but
50 deep instead of 5: 1 s of one sensor's scans at 5x, while the worker holds the GIL"""
LEGS_DEPTH = 100
"""reliable leg topics: a batch publishes one leg per scan and side in a burst"""
CLOCK_STEP_PERIODS = 5
"""a stamp this many scan periods (and at least CLOCK_STEP_MIN s) back, or ahead while the
scans kept arriving, is a clock step"""
CLOCK_STEP_MIN = 0.5
MAX_BACKLOG = 1000
"""scans queued for detection at most (100 s of one 10 Hz sensor); older ones are dropped, counted"""

COLOURS = {"left": (0.1, 0.4, 1.0), "right": (1.0, 0.2, 0.1), "unknown": (0.6, 0.6, 0.6)}


_CLUSTERING = ClusteringParams()
PARAMETERS = (
    ParamSpec("sensor", "", "sensor name: subscribes /<sensor>/scan, frame <sensor>",
              limits=f"required; a name matching `{sc.SENSOR_NAME.pattern}`",
              validator=lambda v: "-p sensor:=<name> is required (one of sensors)" if v == ""
              else sc.check_sensors([v]), read_only=True),
    ParamSpec("radius_error_var", DEFAULT_RADIUS_ERROR_VAR,
              "R_{r_h,e}: variance of the leg radius error (m^2); Table 3's 0.01 read as std", bounds=(0.0, 0.01)),
    ParamSpec("gamma_c", 1e-4, "GLS stop threshold on ||c_e|| (m), Table 3", bounds=(1e-9, 0.01)),
    ParamSpec("max_iterations", 30, "GLS iteration cap", bounds=(1, 1000)),
    ParamSpec("centre_method", "gls", "centre estimator: gls (eq. 5-11), ls (eq. 12), centroid",
              limits=f"one of {list(METHODS)}",
              validator=lambda v: None if v in METHODS else f"must be one of {METHODS}"),
    ParamSpec("chi2_gate", 0.999, "reject a GLS fit whose chi2 exceeds this chi-square(n-2) quantile (1 = off)",
              bounds=(0.5, 1.0)),
    ParamSpec("cluster_jump_min", _CLUSTERING.jump_min, "fixed part of the break distance (m)",
              bounds=(0.005, 1.0)),
    ParamSpec("cluster_jump_factor", _CLUSTERING.jump_factor, "break distance per nominal point spacing r*dphi",
              bounds=(0.0, 50.0)),
    ParamSpec("min_points", _CLUSTERING.min_points, "fewest points of a leg", bounds=(2, 1000)),
    ParamSpec("max_leg_width", _CLUSTERING.max_width, "largest chord of one leg (m)", bounds=(0.01, 2.0)),
    ParamSpec("max_pair_width", _CLUSTERING.max_pair_width, "largest chord of two legs pressed together (m)",
              bounds=(0.01, 3.0)),
    ParamSpec("max_residual_rms", _CLUSTERING.max_residual_rms, "largest RMS circle residual of a leg (m)",
              bounds=(1e-4, 0.5)),
    ParamSpec("split_pressed_legs", _CLUSTERING.split_model, "split a cluster without a range notch where two "
              "leg circles explain it under the noise model and better than one, where they are the tracked "
              "person's two legs (a standing pair, a leg half hidden behind the other)"),
    ParamSpec("scan_order", "auto", "sample order of the incoming scans: auto (recognise the driver, "
              "docs/sensor_conventions.md), acquisition (ranges[0] taken first), reversed (ranges[-1] first)",
              limits=f"one of {list(SCAN_ORDERS)}",
              validator=lambda v: None if v in SCAN_ORDERS else f"must be one of {list(SCAN_ORDERS)}"),
    ParamSpec("polygon", None, "walking area x1, y1, ... in this sensor's frame; empty = use the "
              "shared walkway through extrinsics", type="double_array", limits="empty or >= 3 finite vertices",
              validator=lambda v: sc.check_polygon(list(v))),
)
"""``leg_detector_node``'s own parameters; it declares the shared ones too (SHARED_PARAMETERS)."""


def progress_msg(sensor: str, scans: list[Any], held_from: float, published: dict[str, int]) -> DiagnosticArray:
    """``/<s>/legs/progress``: every leg up to header.stamp is out, ``published`` (values
    ``published_left``, ``published_right``: legs published on each topic so far) of them.
    The stamp is the end of the newest scan's turn of ``scans`` (the batch just published;
    data time), or just before ``held_from``, the oldest leg the detector holds for a
    backfill (LegDetector.held_from).  The fusion waits for a detector working off a
    backlog, or holding a new pair's legs, by it, and not for one whose scans show no leg;
    the counts tell it when it has taken every leg the report covers (other topics)."""
    end = max(float(sc.stamp) + max(float(sc.time_increment), 0.0) * int(sc.size) for sc in scans)
    end = min(end, held_from - 1e-6)
    msg = DiagnosticArray()
    msg.header.frame_id = sensor
    msg.header.stamp.sec, msg.header.stamp.nanosec = seconds_to_stamp(end)
    msg.status.append(DiagnosticStatus(level=DiagnosticStatus.OK, name=f"{sensor}: progress", hardware_id=sensor,
                                       values=[KeyValue(key=f"published_{side}", value=str(n))
                                               for side, n in sorted(published.items())]))
    return msg


class LegDetectorNode(FinishingNode):
    """ROS node of one sensor's leg detector: LaserScans in, left/right leg poses with covariance and diagnostics out."""
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("leg_detector", **kwargs)
        self.params = ParameterSet(self)
        p = self.params
        self.sensor = p.declare_all(PARAMETERS)["sensor"]
        self.shared = declare_shared(p, self, self._on_shared)
        if self.sensor not in self.shared.sensors:
            raise ParameterError(f"sensor={self.sensor!r} rejected: not in sensors {self.shared.sensors}")
        p.on_change(lambda changed: self._rebuild())
        self.detector = LegDetector(self._config())
        s = self.sensor
        self.pubs = {side: self.create_publisher(PoseWithCovarianceStamped, f"/{s}/legs/{side}", LEGS_DEPTH)
                     for side in SIDES}
        self.markers = self.create_publisher(MarkerArray, f"/{s}/legs/markers", 10)
        self.progress = self.create_publisher(DiagnosticArray, f"/{s}/legs/progress", LEGS_DEPTH)
        self.counts = ScanCounts(published={side: 0 for side in SIDES})
        self.stamps: StampMonitor | None = None
        self._period = ScanPeriodTracker()
        self.last_clock_step = float("nan")
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._backlog: deque[tuple[Any, Any, bool]] = deque()   # (scan, header, clock step before it)
        self._wake = threading.Condition()
        self._detector_lock = threading.Lock()
        self._stopping = False
        self._worker = threading.Thread(target=self._work, name=f"{s}_detect", daemon=True)
        self._worker.start()
        self.create_subscription(LaserScan, f"/{s}/scan", self._on_scan, SCAN_QOS)
        # steady clock: the counters are also wanted after a use_sim_time replay stopped /clock
        self.create_timer(1.0, self._publish_counts, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"leg detector on /{s}/scan, method {self.detector.config.centre_method}")

    def _config(self) -> DetectorConfig:
        g = self.params.get
        cl = ClusteringParams(g("cluster_jump_min"), g("cluster_jump_factor"), g("min_points"),
                              g("max_leg_width"), g("max_pair_width"), g("max_residual_rms"),
                              g("split_pressed_legs"))
        cfg = DetectorConfig(sensor=self.sensor, leg_radius=self.shared.leg_radius,
                             noise=self.shared.noise_of(self.sensor), noise_source=self.shared.noise_source,
                             radius_source=self.shared.radius_source,
                             radius_error_var=g("radius_error_var"), gamma_c=g("gamma_c"),
                             max_iterations=g("max_iterations"), centre_method=g("centre_method"),
                             polygon=self._polygon(), clustering=cl, chi2_gate=g("chi2_gate"),
                             range_bias=self.shared.range_bias.get(self.sensor, 0.0))
        reason = cfg.check()
        if reason:
            raise ParameterError(reason)
        return cfg

    def _polygon(self) -> np.ndarray:
        own = self.params.get("polygon")
        if own is not None and len(own):
            return polygon_from_flat(list(own))
        ref = self.shared.walkway_polygon()
        if not len(ref):
            return ref
        try:
            return polygon_in_sensor_frame(ref, self.shared.pose_of(self.sensor))
        except KeyError:
            self.get_logger().warning(f"walkway set but no extrinsics.{self.sensor} yet: no mask",
                                      throttle_duration_sec=10.0)
            return np.zeros((0, 2))

    def _on_shared(self, shared: sc.SharedConfig) -> None:
        self.shared = shared

    def _rebuild(self) -> None:
        try:
            with self._detector_lock:
                self.detector.reconfigure(self._config())
        except (ParameterError, ValueError) as exc:
            self.get_logger().error(f"parameters not applied: {exc}")

    def _on_scan(self, msg: LaserScan) -> None:
        """Convert and queue (cheap); the worker detects."""
        scan = scan_from_msg(msg)
        scan.frame_id = self.sensor          # the sensor's name is its frame (a replayed foreign recording's is not)
        period = self._period.add(scan.stamp)
        order = str(self.params.get("scan_order"))
        if order != "auto" or recognise_convention(scan) != "project":   # docs/sensor_conventions.md
            scan = to_project_convention(scan, order, period)
        period = scan.scan_time if scan.scan_time > 0 else scan.size * scan.time_increment
        restart = self._clock_step(scan.stamp, period)
        with self._wake:
            if restart:
                self.counts.restart()
            self.counts.scan(scan.stamp, period)
            if len(self._backlog) >= MAX_BACKLOG:
                self._backlog.popleft()
                self.counts.dropped += 1
            self._backlog.append((scan, msg.header, restart))
            self._wake.notify()

    def _clock_step(self, stamp: float, period: float) -> bool:
        """True when ``stamp`` is a clock step (logged): the side tracks restart at this scan."""
        if self.stamps is None:
            limit = max(CLOCK_STEP_MIN, CLOCK_STEP_PERIODS * period)
            self.stamps = StampMonitor(self.sensor, limit, limit)
        event = self.stamps.check(stamp, time.monotonic())
        if event is None or event.kind == "late":
            return False
        self.last_clock_step = event.step
        self.get_logger().warning(f"{event.describe()}: side tracks restarted at this scan, detection goes on "
                                  f"({self.stamps.clock_steps} clock steps so far)")
        return True

    def _work(self) -> None:
        while True:
            with self._wake:
                self._wake.wait_for(lambda: self._backlog or self._stopping)
                if self._stopping:
                    return
                batch = list(self._backlog)
                self._backlog.clear()
            try:
                self._detect(batch)
            except Exception as exc:  # noqa: BLE001 - a bad batch must not stop the detector
                self.get_logger().error(f"detection of {len(batch)} scans failed: {exc!r}")

    def _detect_runs(self, batch: list[tuple[Any, Any, bool]]) -> list[ScanDetections]:
        """Detections of the batch; the detector restarts before a scan after a clock step."""
        cuts = [k for k, (_, _, restart) in enumerate(batch) if restart and k > 0] + [len(batch)]
        out: list[ScanDetections] = []
        with self._detector_lock:
            start = 0
            for cut in cuts:
                if batch[start][2]:
                    self.detector = LegDetector(self.detector.config)
                out += self.detector.detect_many([scan for scan, _, _ in batch[start:cut]])
                start = cut
        return out

    def _detect(self, batch: list[tuple[Any, Any, bool]]) -> None:
        """Detect a batch of queued scans at once, publish their legs in order."""
        t0 = time.perf_counter()
        results = self._detect_runs(batch)
        newest = None
        for (_, header, _), result in zip(batch, results):
            if result.rejected:
                self.get_logger().warning(result.rejected, throttle_duration_sec=5.0)
                continue
            for side, obs in result.publications():  # the backfill (earlier legs, labelled now) first
                self.pubs[side].publish(observation_to_msg(obs))
                self.counts.leg(side)
            newest = (result, header)
        if newest is not None:
            self.markers.publish(self._marker_array(*newest))
        with self._detector_lock:
            held_from = self.detector.held_from()
        self.progress.publish(progress_msg(self.sensor, [scan for scan, _, _ in batch], held_from,
                                           dict(self.counts.published)))
        self.counts.batch(len(batch), time.perf_counter() - t0)

    def finish(self) -> None:
        """Stop the detection thread and log the counters (once)."""
        with self._wake:
            if self._stopping:
                return
            self._stopping = True
            self._wake.notify_all()
        if self._worker is not threading.current_thread():
            self._worker.join(timeout=5.0)
        c = self.counts
        self.get_logger().info(f"counters at exit: {c.received} scans received, {c.missing} missing, "
                               f"{c.dropped} dropped, {sum(c.published.values())} legs published, "
                               f"{c.batches} batches (largest {c.max_batch})")

    def _publish_counts(self) -> None:
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status.append(DiagnosticStatus(level=DiagnosticStatus.OK, name=f"{self.get_name()}: counters",
                                           message=f"/{self.sensor}/scan", hardware_id=self.sensor,
                                           values=[KeyValue(key=k, value=str(v))
                                                   for k, v in self._counter_values().items()]))
        arr.status.append(self._sensor_model_status())
        self.pub_diag.publish(arr)

    def _sensor_model_status(self) -> DiagnosticStatus:
        """``<node>: sensor model``: the noise model in use and the measured one
        (noise_estimation), the walker's leg radii, the chi-square gate's record, whether the
        scene moves (detection.scene_motion); WARN (and a log line) when the gate rejects most
        leg-sized fits or the scene moves."""
        with self._detector_lock:
            det = self.detector
            cfg, estimate, gate, warning = det.config, det.noise_estimate, det.gate_summary(), det.gate_report()
            radii = det.leg_radii()
            scene = det.scene
        values: dict[str, Any] = {"noise_source": cfg.noise_source, "range_noise_per_m": cfg.noise.range_noise_per_m,
                                  "range_noise_floor_m": cfg.noise.range_noise_floor,
                                  "angle_noise_deg": cfg.noise.angle_noise_deg, "radius_source": cfg.radius_source,
                                  "leg_radius_in_use_m": cfg.leg_radius}
        if estimate is not None:
            values.update({f"measured_{k}": v for k, v in estimate.as_dict().items()})
        for side, (r, std, n) in radii.items():
            values[f"leg_radius_{side}_m"], values[f"leg_radius_{side}_std_m"] = r, std
            values[f"leg_radius_{side}_{'confident' if side == 'walker' else 'scans'}"] = n
        values.update(gate)
        values.update({"scene_moving": scene.moving, "scene_moving_scans": scene.moving_scans, "scans": scene.scans})
        level = DiagnosticStatus.OK
        message = "noise measured" if estimate is not None else (
            "noise given" if cfg.noise_source == "given" else "noise not yet measured (too few static returns)")
        if scene.moving:
            warning = ("the scene moves (ranges change from scan to scan: a sensor on a moving robot?); the method "
                       "assumes still sensors, a leg pair is published only after gait_confirm of gait"
                       + (f"; {warning}" if warning is not None else ""))
        if warning is not None:
            level, message = DiagnosticStatus.WARN, warning
            self.get_logger().warning(f"/{self.sensor}/scan: {warning}", throttle_duration_sec=10.0)
        return DiagnosticStatus(level=level, name=f"{self.get_name()}: sensor model", message=message,
                                hardware_id=self.sensor, values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])

    def _counter_values(self) -> dict[str, Any]:
        out: dict[str, Any] = dict(self.counts.as_dict())
        c = self.stamps.counts if self.stamps is not None else {"backward": 0, "forward": 0}
        out.update({"clock_steps": c["backward"] + c["forward"], "clock_steps_back": c["backward"],
                    "clock_steps_forward": c["forward"], "last_clock_step_s": self.last_clock_step})
        return out

    def _marker_array(self, result: ScanDetections, header: Any) -> MarkerArray:
        out = MarkerArray()
        clear = Marker(action=Marker.DELETEALL)
        clear.header = header
        out.markers.append(clear)
        for i, o in enumerate(result.observations):
            vals, vecs = np.linalg.eigh(o.covariance)
            for kind, scale, mid in ((Marker.SPHERE, (0.04, 0.04, 0.04), 2 * i),
                                     (Marker.CYLINDER, None, 2 * i + 1)):
                m = Marker(type=kind, action=Marker.ADD, id=mid, ns="legs")
                m.header = header
                m.pose.position.x, m.pose.position.y = float(o.centre[0]), float(o.centre[1])
                if scale is None:  # 3-sigma ellipse, oriented along P's eigenvectors
                    yaw = float(np.arctan2(vecs[1, 1], vecs[0, 1]))
                    m.pose.orientation.z, m.pose.orientation.w = np.sin(yaw / 2), np.cos(yaw / 2)
                    sd = 6.0 * np.sqrt(np.maximum(vals, 1e-12))
                    scale = (float(sd[1]), float(sd[0]), 0.005)
                else:
                    m.pose.orientation.w = 1.0
                m.scale.x, m.scale.y, m.scale.z = scale
                m.color.r, m.color.g, m.color.b = COLOURS[o.side]
                m.color.a = 0.8
                out.markers.append(m)
        poly = self.detector.config.polygon
        if len(poly) >= 3:
            m = Marker(type=Marker.LINE_STRIP, action=Marker.ADD, id=0, ns="walkway")
            m.header = header
            m.pose.orientation.w = 1.0
            m.scale.x = 0.01
            m.color.g = m.color.a = 1.0
            m.points = [Point(x=float(x), y=float(y)) for x, y in np.vstack((poly, poly[:1]))]
            out.markers.append(m)
        return out


def main(args: list[str] | None = None) -> int:
    """Entry point of ``leg_detector``."""
    return run_node(LegDetectorNode, args, parameters=PARAMETERS + SHARED_PARAMETERS,
                    summary=first_paragraph(__doc__))


if __name__ == "__main__":
    raise SystemExit(main())
