"""gait_fusion_node: all sensors' leg observations -> both legs' smoothed
trajectories, foot contacts and gait parameters in the reference frame.

Subscribes /<s>/legs/left and /<s>/legs/right (PoseWithCovarianceStamped, see
leg_detector.ros.observation_msg) and /<s>/legs/progress (diagnostic_msgs/
DiagnosticArray: the detector has published every leg up to its stamp, so many on
each topic; live.progress) for every s in ``sensors``; extrinsics.<s> come
from the shared parameters and are applied from the next update on when they
change (multi_calib pushes them).  An update runs every ``hop`` seconds of
data time (so a replay at any rate gives the same result) and once more when
the data stop for ``idle_flush`` s.  The release waits for the slowest active
sensor (sliding_window: ``sensor_wait`` s of data at most, not for one silent
for ``sensor_silence`` s of the steady receive clock).  Publishes (reference frame):

| topic | type | content |
|---|---|---|
| /gait/left/path, /gait/right/path | nav_msgs/Path | settled smoothed trajectory (last ``path_length`` poses) |
| /gait/left/state, /gait/right/state | nav_msgs/Odometry | latest settled position + velocity (twist in the reference orientation) |
| /gait/steps/left, /gait/steps/right | geometry_msgs/PointStamped | foot contact, once its time and place are final (its FC and FO may not be yet); stamp = contact time |
| /gait/parameters | diagnostic_msgs/DiagnosticArray | one status per step ``gait/step/<side>`` (values side, t, x, y, step_length, stride_length, step_time, stride_time, step_width) and ``gait/walk`` (cadence, speed, distance, steps); the step statuses also carry steps.csv's keys (t_data_s, t_rel_s, phases known so far, used, excluded), ``gait/stride/<side>`` one per completed stride (strides.csv's keys), ``gait/bout`` the current bout's summary (docs/output_schema.md); stamp = contact time |
| /gait/markers | visualization_msgs/MarkerArray | trajectories (line strips), contacts as diamonds |
| /diagnostics | diagnostic_msgs/DiagnosticArray | ``gait_fusion: latency`` and counters |

Clock steps (gait_fusion.live.timeline): a sensor whose observation stamps step back
or forward is named in a warning with the size of the step; its observations
are held off the time line (counted: ``off_timeline_<s>``, ``clock_steps_<s>``)
until its clock agrees again, or - when most sensors stepped alike - the old
segment is released in full and the window restarts on the new clock.
"""
from __future__ import annotations

import math
import pathlib
import time
from collections import deque
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PointStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry, Path
from rclpy.clock import Clock, ClockType
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from gait_fusion.core.association import AssociationConfig
from gait_fusion.core.gait_parameters import FIELDS, StepParameters, WalkTally
from gait_fusion.core.spline import DEFAULT_ALPHAS, DEFAULT_KNOT_SPACING, SplineSmoother, check_alphas
from gait_fusion.core.steps import Contact, StepConfig
from gait_fusion.live.progress import ProgressCounter
from gait_fusion.live.sliding_window import LiveFusion, LiveUpdate, WindowConfig
from gait_fusion.live.timeline import Timeline
from gait_fusion.report.build import load_truth, recording_start, write_report
from gait_fusion.report.live import LiveReport
from gait_fusion.ros.path_cdr import path_cdr
from leg_detector.ros.observation_msg import observation_from_msg
from leg_detector.shared import config as sc
from leg_detector.shared.params import SHARED_PARAMETERS, declare_shared
from lidar_driver.node_runtime import FinishingNode, ParameterError, ParameterSet, run_node
from lidar_driver.param_spec import ParamSpec, first_paragraph
from lidar_driver.scan import seconds_to_stamp, stamp_to_seconds

SIDES = ("left", "right")
COLOURS = {"left": (0.1, 0.4, 1.0), "right": (1.0, 0.2, 0.1)}
MARKED_CONTACTS = 200
"""the latest contacts drawn as markers"""
REPORT_STEPS = 20000
"""released steps kept for the session report (~3 h of walking)"""
REPORT_PATH_RATE = 20.0
"""Hz: path samples kept for the report's walk figure"""
REPORT_PATH_SAMPLES = int(3 * 3600 * REPORT_PATH_RATE)


def _stamp(msg_header: Any, t: float) -> None:
    msg_header.stamp.sec, msg_header.stamp.nanosec = seconds_to_stamp(t)


def _alphas_reason(v: Any) -> str | None:
    try:
        check_alphas(tuple(float(a) for a in v))
    except (ValueError, TypeError) as exc:
        return str(exc)
    return None


_WINDOW, _ASSOCIATION, _STEPS = WindowConfig(), AssociationConfig(), StepConfig()
PARAMETERS = (
    ParamSpec("window", _WINDOW.window, "sliding window length W (s)", bounds=(0.5, 60.0)),
    ParamSpec("hop", _WINDOW.hop, "smooth every H s of data time", bounds=(0.01, 30.0)),
    ParamSpec("lag", _WINDOW.lag, "settling lag: release samples older than newest - lag (s)", bounds=(0.05, 30.0)),
    ParamSpec("event_lag", _WINDOW.event_lag, "find contacts this far behind a window's end and release each once "
              "its events are final by the spline's kernel (s); at most event_lag_max 0.35 s", bounds=(0.05, 30.0)),
    ParamSpec("path_rate_hz", _WINDOW.path_rate_hz, "rate of the published path samples (Hz)",
              bounds=(1.0, 1000.0)),
    ParamSpec("extrinsics_wait", _WINDOW.extrinsics_wait,
              "hold the release this long (s of data) for a sensor without extrinsics, then go on without it",
              bounds=(0.0, 600.0)),
    ParamSpec("sensor_wait", _WINDOW.sensor_wait,
              "release waits for a sensor at most this far behind the newest observation (s of data)",
              bounds=(0.0, 60.0)),
    ParamSpec("sensor_silence", _WINDOW.sensor_silence,
              "a sensor silent this long (s, steady receive clock) is not waited for", bounds=(0.0, 60.0)),
    ParamSpec("path_length", 3000, "poses kept in each nav_msgs/Path", bounds=(10, 1000000)),
    ParamSpec("knot_spacing", DEFAULT_KNOT_SPACING, "spline knot grid spacing (s)", bounds=(0.001, 1.0)),
    ParamSpec("alphas", list(DEFAULT_ALPHAS), "velocity/acceleration/jerk penalties a1..a3 (eq. 30)",
              limits="3 values >= 0", validator=_alphas_reason),
    ParamSpec("gate", _ASSOCIATION.gate, "Mahalanobis^2 gate of the side association", bounds=(1.0, 1000.0)),
    ParamSpec("max_acceleration", _ASSOCIATION.max_acceleration,
              "shin acceleration bound of the association (m/s^2)", bounds=(1.0, 1000.0)),
    ParamSpec("min_swing_speed", _STEPS.min_swing_speed, "smallest swing peak speed (m/s)", bounds=(0.05, 20.0)),
    ParamSpec("min_stride_time", _STEPS.min_stride_time, "shortest time between two swings of one leg (s)",
              bounds=(0.1, 10.0)),
    ParamSpec("idle_flush", 1.0, "wall seconds without data before the final update (s)", bounds=(0.1, 60.0)),
    ParamSpec("report_dir", "", "write the session report (steps/strides/bouts.csv, summary.json, report.html) "
              "into this folder at the end of the data and at shutdown; empty = none"),
    ParamSpec("report_input", "", "the recording being replayed: the report names it (size, sha256), counts "
              "t_rel_s from its first scan and draws the truth.json beside it; empty = a live session"),
)
"""``gait_fusion_node``'s own parameters; it declares the shared ones too (SHARED_PARAMETERS)."""


LIVE_SETTINGS = frozenset({"window", "hop", "lag", "event_lag", "path_rate_hz", "extrinsics_wait", "sensor_wait",
                           "sensor_silence", "knot_spacing", "alphas", "gate", "max_acceleration",
                           "min_swing_speed", "min_stride_time"})
"""the parameters ``GaitFusionNode._settings`` builds the live core from: a change rebuilds it"""


def progress_from_msg(msg: DiagnosticArray) -> tuple[float, dict[str, int]]:
    """(stamp, legs published per side) of a /<s>/legs/progress report
    (leg_detector.ros.node.progress_msg); ValueError when it is not one."""
    t = stamp_to_seconds(msg.header.stamp.sec, msg.header.stamp.nanosec)
    counts = {kv.key[len("published_"):]: int(kv.value) for st in msg.status for kv in st.values
              if kv.key.startswith("published_")}
    if not math.isfinite(t) or set(counts) != set(SIDES):
        raise ValueError(f"expected a finite stamp and published_left, published_right, got {t} and {sorted(counts)}")
    return t, counts


LEGS_QUEUE = 2000
"""Depth of the leg and progress subscriptions: what arrives while an update runs waits
here (KEEP_LAST drops the oldest beyond it, which ProgressCounter.not_received names)."""

class GaitFusionNode(FinishingNode):
    """ROS node of the live fusion: leg observations of every sensor in, leg paths, contacts and gait parameters out."""
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("gait_fusion", **kwargs)
        self.params = p = ParameterSet(self)
        p.declare_all(PARAMETERS)
        self.shared = declare_shared(p, self, self._on_shared)
        self.live = self._build_live()
        self.live.set_poses(self._poses())
        self.timeline = Timeline()
        p.on_change(self._on_own_change)
        self.ref = self.shared.reference_sensor
        self.pub_path = {s: self.create_publisher(Path, f"/gait/{s}/path", 10) for s in SIDES}
        self.pub_state = {s: self.create_publisher(Odometry, f"/gait/{s}/state", 10) for s in SIDES}
        self.pub_step = {s: self.create_publisher(PointStamped, f"/gait/steps/{s}", 10) for s in SIDES}
        self.pub_params = self.create_publisher(DiagnosticArray, "/gait/parameters", 10)
        self.pub_markers = self.create_publisher(MarkerArray, "/gait/markers", 10)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        for s in self.shared.sensors:
            for side in SIDES:
                self.create_subscription(PoseWithCovarianceStamped, f"/{s}/legs/{side}",
                                         lambda m, s=s, side=side: self._on_leg(m, side, s), LEGS_QUEUE)
            self.create_subscription(DiagnosticArray, f"/{s}/legs/progress", lambda m, s=s: self._on_progress(m, s),
                                     LEGS_QUEUE)
        self.progress = ProgressCounter(self.params.get("sensor_silence"))
        self.path_t = {s: np.zeros(0) for s in SIDES}
        self.path_xy = {s: np.zeros((0, 2)) for s in SIDES}
        """the published paths' poses (last ``path_length``): times and positions"""
        self.walk = WalkTally()
        """the released steps' summary so far, of this time line segment (constant memory)"""
        self.steps_released = 0
        self.contacts: deque[Contact] = deque(maxlen=MARKED_CONTACTS)
        """the latest released contacts (markers)"""
        self.contacts_released = 0
        self.report = LiveReport()
        """per-step keys, completed strides and the bout summary of the released steps"""
        self.released: deque[dict[str, Any]] = deque(maxlen=REPORT_STEPS)
        """the released step records (the session report)"""
        self.report_legs: dict[str, deque[tuple[float, float, float]]] = {
            s: deque(maxlen=REPORT_PATH_SAMPLES) for s in SIDES}
        """the settled path, decimated to REPORT_PATH_RATE (the report's walk figure)"""
        self.report_pending = False
        recording = str(self.params.get("report_input"))
        self.report_input = pathlib.Path(recording) if recording else None
        if self.report_input is not None and self.report_input.exists():
            self.report.t0 = recording_start(self.report_input, self.shared.sensors)
        self.last_rx = time.monotonic()
        self._idle_checks = 0
        self.flushed = True
        self.rejected = 0
        self.received = 0
        self.received_by = {sensor: 0 for sensor in self.shared.sensors}
        # steady clock: with use_sim_time the ROS clock stops with /clock at the end of
        # a replay, and the final update must still come
        self.create_timer(0.1, self._on_idle_check, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"gait fusion of {self.shared.sensors} in frame {self.ref!r}")

    # ------------------------------------------------------------ parameters
    def _settings(self) -> tuple[WindowConfig, SplineSmoother, AssociationConfig, StepConfig]:
        g = self.params.get
        try:
            return (WindowConfig(g("window"), g("hop"), g("lag"), g("path_rate_hz"), g("extrinsics_wait"),
                                 sensor_wait=g("sensor_wait"), sensor_silence=g("sensor_silence"),
                                 event_lag=g("event_lag")),
                    SplineSmoother(tuple(g("alphas")), "grid", g("knot_spacing")),
                    AssociationConfig(gate=g("gate"), max_acceleration=g("max_acceleration")),
                    StepConfig(min_swing_speed=g("min_swing_speed"), min_stride_time=g("min_stride_time")))
        except ValueError as exc:
            raise ParameterError(str(exc)) from exc

    def _build_live(self) -> LiveFusion:
        live = LiveFusion(*self._settings())
        live.expect(self.shared.sensors)
        return live

    def _poses(self) -> dict[str, Any]:
        out = {}
        for s in self.shared.sensors:
            try:
                out[s] = self.shared.pose_of(s)
            except KeyError:
                pass
        return out

    def _on_shared(self, shared: sc.SharedConfig) -> None:
        self.shared = shared
        self.live.set_poses(self._poses())
        self.live.expect(shared.sensors)
        self.get_logger().info(f"extrinsics now known for {sorted(self._poses())}")

    def _on_own_change(self, changed: dict[str, Any]) -> None:
        if "sensor_silence" in changed:
            self.progress.resync = self.params.get("sensor_silence")
        if not LIVE_SETTINGS & set(changed):
            return
        try:
            self.live = self.live.reconfigured(*self._settings())
        except ParameterError as exc:
            self.get_logger().error(f"parameters not applied: {exc}")

    # -------------------------------------------------------------- data path
    def _on_leg(self, msg: PoseWithCovarianceStamped, side: str, topic_sensor: str) -> None:
        try:
            self._take_leg(msg, side)
        finally:   # counted once used (or rejected): a report it completes may release a window
            self._note_progress(self.progress.leg(topic_sensor, side, time.monotonic()))

    def _take_leg(self, msg: PoseWithCovarianceStamped, side: str) -> None:
        try:
            obs = observation_from_msg(msg, side)
        except (ValueError, IndexError) as exc:
            self.rejected += 1
            self.get_logger().warning(f"leg observation rejected: {exc}", throttle_duration_sec=5.0)
            return
        cov = obs.covariance
        if not (np.all(np.isfinite(obs.centre)) and np.all(np.isfinite(cov)) and cov[0, 0] > 0
                and np.linalg.det(cov) > 0 and obs.sensor in self.shared.sensors):
            self.rejected += 1
            self.get_logger().warning(f"leg observation from {obs.sensor!r} rejected: not a known sensor or "
                                      f"covariance not positive definite ({cov.tolist()})",
                                      throttle_duration_sec=5.0)
            return
        admitted = self.timeline.admit(obs, self._data_clock(obs.t))
        for text in admitted.warnings:
            self.get_logger().warning(text)
        for text in admitted.notes:
            self.get_logger().info(text)
        if admitted.switch:
            self._new_segment()
        for o in admitted.use:
            self._add(o)

    def _data_clock(self, stamp: float) -> float:
        """The clock a sensor's stamps are compared with to tell a clock step from a
        pause: the steady clock; on simulated time the ROS clock, which /clock drives
        at the replay's rate (on the steady clock a 10x replay turns every pause of
        the legs into a 10x longer jump), or ``stamp`` itself until /clock has come."""
        clock = self.get_clock()
        if not clock.ros_time_is_active:
            return time.monotonic()
        now = clock.now().nanoseconds
        return now * 1e-9 if now > 0 else float(stamp)

    def _on_progress(self, msg: DiagnosticArray, sensor: str) -> None:
        """A detector's progress report (leg_detector.ros.node.progress_msg)."""
        try:
            report = progress_from_msg(msg)
        except ValueError as exc:
            self.get_logger().warning(f"/{sensor}/legs/progress rejected: {exc}", throttle_duration_sec=5.0)
            return
        self._note_progress(self.progress.report(sensor, *report, time.monotonic()))

    def _note_progress(self, counted: list[tuple[str, float]]) -> None:
        """Hand the reports whose legs have all been taken to the live core; update if due."""
        if not counted:
            return
        now = time.monotonic()
        for sensor, stamp in counted:
            self.live.note_progress(sensor, stamp, received=now)
        if not self.flushed and self.live.due(now):
            self._update(final=False)

    def _new_segment(self) -> None:
        """The time line switched: release all of the old segment, restart the window."""
        if not self.flushed:
            self._update(final=True)
            self.flushed = True
        self.walk = WalkTally()   # the walk summary of the new clock's segment
        self.live = self._build_live()
        self.live.set_poses(self._poses())

    def _add(self, obs: Any) -> None:
        self.last_rx = time.monotonic()
        if self.report.t0 is None:
            self.report.t0 = float(obs.t)   # the session's start: t_rel_s = 0
        self.live.add(obs, received=self.last_rx)
        self.received += 1
        self.received_by[obs.sensor] = self.received_by.get(obs.sensor, 0) + 1
        self.flushed = False
        if self.live.due(self.last_rx):
            self._update(final=False)

    def _on_idle_check(self) -> None:
        idle = not self.flushed and time.monotonic() - self.last_rx > self.params.get("idle_flush")
        # idle on two checks in a row: the first after a long update may come before the legs
        # queued behind it, which the executor takes before the next check
        self._idle_checks = self._idle_checks + 1 if idle else 0
        if self._idle_checks >= 2:
            self._idle_checks = 0
            self._update(final=True)
            self.flushed = True
            late = ", ".join(f"{k} {n}" for k, n in sorted(self.live.after_window.items())) or "none"
            self.get_logger().info(f"end of data: final update after {self.received} observations "
                                   f"({self._received_note()}), {self.steps_released} steps; "
                                   f"after their window: {late}")
            lost = {k: n for k, n in sorted(self.progress.not_received().items()) if n}
            if lost:
                self.get_logger().warning(
                    f"{sum(lost.values())} legs the detectors published never reached the fusion "
                    f"({', '.join(f'{k} {n}' for k, n in lost.items())}): published before it subscribed, or "
                    f"dropped from its full subscription queues while it fell behind (a replay faster than "
                    f"it fuses); the steps near them may be missing")
            self._write_report()

    def _received_note(self) -> str:
        return ", ".join(f"{s} {n}" for s, n in sorted(self.received_by.items()))

    def _update(self, final: bool) -> None:
        t0 = time.perf_counter()
        try:
            u = self.live.update(final=final, now=time.monotonic())
        except ValueError as exc:
            self.get_logger().error(f"update failed, data kept: {exc}", throttle_duration_sec=5.0)
            return
        if u is None:
            return
        steps = u.steps + (self.live.flush() if final else [])
        compute = time.perf_counter() - t0
        self._publish_legs(u)
        self._publish_contacts(u.placed)
        self._publish_steps(steps)
        self._publish_markers()
        self._publish_diagnostics(u, steps, compute)

    # -------------------------------------------------------------- publishing
    def _publish_legs(self, u: LiveUpdate) -> None:
        cap = int(self.params.get("path_length"))
        for side, leg in u.legs.items():
            if not len(leg.t):
                continue
            self.path_t[side] = np.concatenate([self.path_t[side], leg.t])[-cap:]
            self.path_xy[side] = np.concatenate([self.path_xy[side], leg.position[:, :2]])[-cap:]
            self.pub_path[side].publish(path_cdr(self.ref, float(leg.t[-1]), self.path_t[side], self.path_xy[side]))
            kept = self.report_legs[side]
            for t, (x, y) in zip(leg.t.tolist(), leg.position[:, :2].tolist()):
                if not kept or t - kept[-1][0] >= 1.0 / REPORT_PATH_RATE:
                    kept.append((t, x, y))
            odo = Odometry()
            odo.header.frame_id = self.ref
            odo.child_frame_id = f"gait/{side}"  # oriented as the reference frame
            _stamp(odo.header, float(leg.t[-1]))
            odo.pose.pose.position.x, odo.pose.pose.position.y = map(float, leg.position[-1])
            odo.pose.pose.orientation.w = 1.0
            odo.twist.twist.linear.x, odo.twist.twist.linear.y = map(float, leg.velocity[-1])
            self.pub_state[side].publish(odo)

    def _publish_contacts(self, contacts: list[Contact]) -> None:
        for c in contacts:
            msg = PointStamped()
            msg.header.frame_id = self.ref
            _stamp(msg.header, c.t)
            msg.point.x, msg.point.y = c.x, c.y
            self.pub_step[c.side].publish(msg)
            self.contacts.append(c)
            self.contacts_released += 1

    def _publish_steps(self, steps: list[StepParameters]) -> None:
        if not steps:
            return
        arr = DiagnosticArray()
        _stamp(arr.header, steps[-1].t)
        for s in steps:
            if s.t < self.walk.last_t:   # cannot happen within one time line segment
                self.get_logger().warning(f"step at {s.t:.3f} s released after one at {self.walk.last_t:.3f} s: "
                                          "the walk summary restarts")
                self.walk = WalkTally()
            self.walk.add(s)
            self.steps_released += 1
            record = s.as_dict()
            released = self.report.add(record)
            self.released.append(record)
            values = [KeyValue(key=k, value=str(getattr(s, k))) for k in FIELDS]
            values += [KeyValue(key=k, value=str(v)) for k, v in released.step.items() if k not in FIELDS]
            arr.status.append(DiagnosticStatus(level=DiagnosticStatus.OK, name=f"gait/step/{s.side}",
                                               message=f"step {self.steps_released}", hardware_id=self.ref,
                                               values=values))
            for row in released.strides:
                arr.status.append(DiagnosticStatus(level=DiagnosticStatus.OK, name=f"gait/stride/{row['side']}",
                                                   message=f"stride from {row['t_rel_s']:.3f} s", hardware_id=self.ref,
                                                   values=[KeyValue(key=k, value=str(v)) for k, v in row.items()]))
            bout = released.bout
        self.report_pending = True
        arr.status.append(DiagnosticStatus(level=DiagnosticStatus.OK, name="gait/bout",
                                           message=f"bout {bout['bout']} so far", hardware_id=self.ref,
                                           values=[KeyValue(key=k, value=str(v)) for k, v in bout.items()]))
        walk = self.walk.summary()
        arr.status.append(DiagnosticStatus(level=DiagnosticStatus.OK, name="gait/walk", message="so far",
                                           hardware_id=self.ref,
                                           values=[KeyValue(key=k, value=str(v)) for k, v in walk.as_dict().items()]))
        self.pub_params.publish(arr)

    def _write_report(self) -> None:
        """The session report into ``report_dir`` (gait_fusion.report.build.write_report), when set and
        steps came since the last one."""
        folder = str(self.params.get("report_dir"))
        if not folder or not self.report_pending:
            return
        self.report_pending = False
        legs = {s: (np.array([p[0] for p in kept]), np.array([p[1:] for p in kept]).reshape(-1, 2))
                for s, kept in self.report_legs.items() if len(kept) >= 2}
        poses = {s: (p.x, p.y, p.yaw) for s, p in self._poses().items()}
        own = {spec.name: self.params.get(spec.name) for spec in PARAMETERS}
        quality = {"observations_per_sensor": dict(self.received_by),
                   "sensors_used": [s for s, n in self.received_by.items() if n],
                   "rejected_messages": self.rejected, "steps_released": self.steps_released,
                   "after_window": dict(self.live.after_window), **self.timeline.counters(),
                   "legs_not_received": self.progress.not_received()}
        replay = self.report_input if self.report_input is not None and self.report_input.exists() else None
        try:
            truth = load_truth(replay, self.report.t0) if replay is not None else None
            page = write_report(pathlib.Path(folder), list(self.released), t0=self.report.t0, legs=legs, sensors=poses,
                                walkway=self.shared.walkway_polygon(), frame=self.ref,
                                parameters={**own, "sensors": list(self.shared.sensors)}, extrinsics=poses,
                                sensor_noise={"range_noise_per_m": self.shared.range_noise_per_m,
                                              "angle_noise_deg": self.shared.angle_noise_deg,
                                              "source": "parameters"},
                                quality=quality, expected_sensors=self.shared.sensors, truth=truth,
                                input_path=replay,
                                title=f"Gait report: live graph{f' on {replay.name}' if replay else ''}")
        except (OSError, ValueError) as exc:
            self.get_logger().error(f"report not written to {folder}: {exc}")
            return
        self.get_logger().info(f"report: {page}")

    def finish(self) -> None:
        """Write the pending session report (if any)."""
        self._write_report()

    def _publish_markers(self) -> None:
        out = MarkerArray()
        for i, side in enumerate(SIDES):
            if not len(self.path_t[side]):
                continue
            m = Marker(type=Marker.LINE_STRIP, action=Marker.ADD, id=i, ns="gait/trajectory")
            m.header.frame_id = self.ref
            _stamp(m.header, float(self.path_t[side][-1]))
            m.pose.orientation.w = 1.0
            m.scale.x = 0.01
            m.color.r, m.color.g, m.color.b = COLOURS[side]
            m.color.a = 1.0
            m.points = [Point(x=x, y=y) for x, y in self.path_xy[side][::2].tolist()]
            out.markers.append(m)
        if self.contacts:
            out.markers.append(self._contact_marker())
        self.pub_markers.publish(out)

    def _contact_marker(self) -> Marker:
        """The latest contacts as diamonds: one CUBE_LIST (one marker, not one per
        contact: rclpy converts a Marker in ~70 us) whose frame is turned 45 deg
        about z, so every cube stands on its edge; the points are given in that
        turned frame."""
        m = Marker(type=Marker.CUBE_LIST, action=Marker.ADD, id=0, ns="gait/contacts")
        m.header.frame_id = self.ref
        _stamp(m.header, self.contacts[-1].t)
        turn = math.pi / 4
        m.pose.orientation.z, m.pose.orientation.w = math.sin(turn / 2), math.cos(turn / 2)
        cos, sin = math.cos(turn), math.sin(turn)
        m.points = [Point(x=cos * c.x + sin * c.y, y=-sin * c.x + cos * c.y) for c in self.contacts]
        m.colors = [ColorRGBA(r=COLOURS[c.side][0], g=COLOURS[c.side][1], b=COLOURS[c.side][2], a=1.0)
                    for c in self.contacts]
        m.scale.x = m.scale.y = 0.06
        m.scale.z = 0.01
        m.color.a = 1.0
        return m

    def _publish_diagnostics(self, u: LiveUpdate, steps: list[StepParameters], compute: float) -> None:
        now = self.get_clock().now().nanoseconds * 1e-9
        settled = max((leg.t[-1] for leg in u.legs.values() if len(leg.t)), default=math.nan)
        contact_latency = max((now - c.t for c in u.placed), default=math.nan)
        values = {"observation_to_settled_s": now - settled, "data_lag_s": u.newest - settled,
                  "contact_to_step_s": contact_latency, "compute_s": compute,
                  # data-time stamps of this update: its newest observation and the contacts it released
                  # (latency in data time = newest_observation_t - contact t, independent of load and rate)
                  "newest_observation_t": repr(u.newest),
                  "released_contacts": ",".join(repr(c.t) for c in u.placed),
                  # the release waits for the slowest active sensor: its newest stamp, its name, and how
                  # far (data time) it held the release behind the newest observation (<= sensor_wait)
                  "release_watermark_t": repr(u.watermark), "release_held_by": u.slowest,
                  "release_wait_s": u.newest - u.watermark,
                  # windows smoothed between the hop grid's to find a stance or release a contact once final
                  "event_windows": self.live.extra_windows,
                  "buffered_observations": self.live.buffered, "dropped": u.dropped, "relabelled": u.relabelled,
                  "rejected_messages": self.rejected, "received_observations": self.received,
                  **{f"received_observations_{s}": n for s, n in sorted(self.received_by.items())},
                  "steps": self.steps_released,
                  "waiting_for_extrinsics": ",".join(u.waiting_for_extrinsics), "backlog": u.backlog,
                  "backlog_dropped": u.backlog_dropped, **self.timeline.counters(),
                  "legs_not_received": sum(self.progress.not_received().values()),
                  **{f"after_window_{k}": n for k, n in sorted(self.live.after_window.items())}}
        level = DiagnosticStatus.WARN if u.waiting_for_extrinsics else DiagnosticStatus.OK
        msg = (f"waiting for extrinsics of {','.join(u.waiting_for_extrinsics)} (release held up to "
               f"{self.live.cfg.extrinsics_wait:g} s)" if u.waiting_for_extrinsics else "ok")
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status.append(DiagnosticStatus(level=level, name="gait_fusion: latency", message=msg,
                                           hardware_id=self.ref,
                                           values=[KeyValue(key=k, value=str(v)) for k, v in values.items()]))
        self.pub_diag.publish(arr)


def main(args: list[str] | None = None) -> int:
    """Entry point of ``gait_fusion``."""
    return run_node(GaitFusionNode, args, parameters=PARAMETERS + SHARED_PARAMETERS,
                    summary=first_paragraph(__doc__))


if __name__ == "__main__":
    raise SystemExit(main())
