"""``gait_graph``: one command starts the live graph for a config file.

    gait_graph config/triangle.yaml [--source sim|emulator|serial|replay:<recording>]
               [--params extrinsics.yaml ...] [--calib] [--record DIR] [--rate R] [--run-dir DIR]
               [--dry-run]

Every node is its own process (the packages' console scripts), each given
``--ros-args --params-file <config> [--params-file <extra> ...] --params-file
<run dir>/gait_graph_settings.yaml -r __node:=<name>`` (a later file overrides
an earlier one: a calibration's ``extrinsics.yaml`` replaces the config's
extrinsics; the last file holds gait_graph's own per-node values: each
detector's sensor, the drivers' frame, topic and emulator pty, the simulation
rate).  With ``--source emulator`` every sensor
gets its own RPLIDAR emulator on its own pty, casting rays into the
simulator scene the config's ``sim_lidar`` section names (layout, kind,
speed, seed) as seen by that sensor, and a driver on that pty; all emulators
share one scene clock (``--epoch``), held (the walker stands at its start)
until every driver streams, then started for all at once (the emulators'
stdin ``epoch``; at most SCENE_WAIT s after the sources start, so a dead
sensor does not hold the others) and the walker leaves at the scene's end (``--after-scene
empty``: the end of the data, as when ``sim_lidar`` stops).  Consumers start
first (detectors ``<s>_legs``, ``gait_fusion``, optionally ``multi_calib`` and
``record``, which writes every topic of the graph to a new rosbag2/mcap folder),
then the source (``sim_lidar``, ``<s>_emulator`` + ``<s>_driver``,
``<s>_driver`` on serial ports, or ``replay``) once every scan and leg topic
has its subscriber (``--ready-timeout``), so a replay loses no data; with
``--record`` a replay also waits until the recorder has subscribed every scan
topic, so the session's recording holds every scan (a live source starts as
soon as the consumers are ready, and the recorder joins its topics within its
discovery period).  Output lines are prefixed
with the node name.  Ctrl-C (or SIGTERM) sends SIGINT to every child, waits,
then escalates to SIGTERM and SIGKILL; the drivers stop their motors on
SIGINT.  A consumer that exits with a non-zero code brings the graph down at
once and gait_graph exits non-zero naming it.  A source that ends with a
non-zero code (a replay of a damaged recording) first lets the consumers
flush: the graph stays up ``--flush-wait`` s (the fusion's ``idle_flush``
+ FLUSH_MARGIN), then stops and exits non-zero naming the source and its last
output line (the reason).  A child that finishes cleanly (a replay at its end)
is reported and the rest keep running.
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import yaml

SOURCES = ("sim", "emulator", "serial", "replay:<recording>")
FLUSH_MARGIN = 2.0
"""s beyond the fusion's idle_flush for its final update to be published and delivered"""
RECORD_DISCOVERY = 0.05
"""s between the recorder's graph polls: it joins a new topic within this"""


@dataclass
class NodeSpec:
    """One child process: ``command`` runs it, ``name`` prefixes its output."""

    name: str
    command: list[str]
    env: dict[str, str] = field(default_factory=dict)
    source: bool = False
    """a data source: started only once the consumers are subscribed"""


def load_config(path: Path) -> dict[str, Any]:
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ValueError(f"config {path}: {exc}") from exc
    if not isinstance(data, dict) or not isinstance(data.get("/**", {}).get("ros__parameters"), dict):
        raise ValueError(f"config {path}: needs a '/**: ros__parameters:' section with the shared values")
    return data


def sensors_of(config: dict[str, Any]) -> list[str]:
    sensors = config["/**"]["ros__parameters"].get("sensors")
    if not isinstance(sensors, list) or not sensors or not all(isinstance(s, str) for s in sensors):
        raise ValueError("'/**' ros__parameters needs 'sensors': a non-empty list of names")
    return sensors


def executable(package: str, name: str) -> str:
    """install/<pkg>/lib/<pkg>/<exe>: what ``ros2 run <pkg> <exe>`` runs.  The
    ament index first; else the colcon install roots holding the prefixes on
    AMENT_PREFIX_PATH (a partial rebuild can leave the index incomplete)."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    candidates = []
    try:
        candidates.append(Path(get_package_prefix(package)))
    except PackageNotFoundError:
        roots = {Path(p).parent for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p}
        candidates += [root / package for root in sorted(roots)]
    for prefix in candidates:
        exe = prefix / "lib" / package / name
        if exe.exists():
            return str(exe)
    raise ValueError(f"{package}/{name} is not installed (run make setup and source tools/env.sh)")


SIM_SCENE_DEFAULTS = {"layout": "triangle", "kind": "walk", "speed": "normal", "seed": 0}
"""sim_lidar's own parameter defaults (lidar_driver/sim_lidar_node.py)"""


def emulator_scene(config: dict[str, Any], sensor: str) -> str:
    """``sim:<layout>:<kind>:<speed>:<seed>:<sensor>``: the scene of the config's
    ``sim_lidar`` section (its defaults where unset) as ``sensor`` sees it."""
    section = (config.get("sim_lidar") or {}).get("ros__parameters") or {}
    values = {k: section.get(k, v) for k, v in SIM_SCENE_DEFAULTS.items()}
    for key, value in values.items():
        if not isinstance(value, (str, int, float)) or ":" in str(value):
            raise ValueError(f"sim_lidar.{key} = {value!r}: must be a plain word or number")
    return f"sim:{values['layout']}:{values['kind']}:{values['speed']}:{values['seed']}:{sensor}"


def check_params_files(paths: Sequence[Path]) -> None:
    """Each extra parameter file must be a ROS 2 parameter YAML (a mapping of node sections)."""
    for path in paths:
        try:
            data = yaml.safe_load(Path(path).read_text())
        except (OSError, yaml.YAMLError) as exc:
            raise ValueError(f"--params {path}: {exc}") from exc
        if not isinstance(data, dict) or not all(isinstance(v, dict) and "ros__parameters" in v
                                                 for v in data.values()):
            raise ValueError(f"--params {path}: needs '<node or /**>: ros__parameters:' sections")


EPOCH_AT_SOURCE_START = "@epoch"
"""placeholder of the emulators' ``--epoch``: replaced when the sources start by
that wall time + EPOCH_HOLD, one value for every emulator (one shared scene clock)"""
EPOCH_HOLD = 3600.0
"""s: the emulators start with scene time 0 this far ahead, so the walker stands
at its start until ``Supervisor.start_scene`` moves every emulator's clock (a
fixed lead of 5 s was cut short by a 6-8 s start-up under load)"""
SCENE_WAIT = 20.0
"""s from starting the sources: the scene starts then even if some driver is not
streaming (a dead or missing sensor)"""
SCENE_LEAD = 0.5
"""s from the moment every driver streams to scene time 0 (the command's delivery)"""


SETTINGS_FILE = "gait_graph_settings.yaml"
"""gait_graph's own per-node values, the last parameter file of every node: rcl
prefers a node's section of a file to a ``-p`` override, so ``-p`` could not
replace e.g. the config's ``<s>_driver`` serial port by the emulator's pty"""


def plan(config_path: Path, source: str, calib: bool = False, rate: float = 1.0,
         resolve: Any = executable, run_dir: Path | None = None,
         params: Sequence[Path] = (), truth_logs: bool = False, record: Path | None = None,
         ready_timeout: float = 30.0) -> list[NodeSpec]:
    """The processes of the graph, consumers first, then the source; ``params``:
    extra parameter files given to every node after the config; ``truth_logs``:
    each emulator logs every sample's truth to ``run_dir/<s>.truth``; ``record``:
    a new folder the recorder writes; a replay waits up to ``ready_timeout`` s until
    its publishers have matched every consumer (and the recorder).  Writes
    ``run_dir/gait_graph_settings.yaml`` (a new temporary folder by default)."""
    config = load_config(config_path)
    sensors = sensors_of(config)
    if not rate > 0:
        raise ValueError(f"--rate {rate}: must be > 0")
    check_params_files(params)
    run_dir = Path(run_dir) if run_dir is not None else Path(tempfile.mkdtemp(prefix="gait_graph_"))
    settings_path = run_dir / SETTINGS_FILE
    files = [a for f in (config_path, *params, settings_path) for a in ("--params-file", str(f))]
    settings: dict[str, dict[str, Any]] = {}

    def node(pkg: str, exe: str, name: str, values: dict[str, Any] | None = None, args: Sequence[str] = (),
             source: bool = False) -> NodeSpec:
        if values:
            settings[name] = {"ros__parameters": values}
        return NodeSpec(name, [resolve(pkg, exe), *args, "--ros-args", *files, "-r", f"__node:={name}"],
                        source=source)

    specs = [node("leg_detector", "leg_detector_node", f"{s}_legs", {"sensor": s}) for s in sensors]
    specs.append(node("gait_fusion", "gait_fusion_node", "gait_fusion"))
    if calib:
        specs.append(node("multi_calib", "calib_node", "multi_calib"))
    if record is not None:
        if Path(record).exists():
            raise ValueError(f"--record {record}: exists already; choose a new folder")
        specs.append(node("lidar_driver", "record", "record", {"discovery_period": RECORD_DISCOVERY},
                          args=["-o", str(record)]))
    if source == "sim":
        values = {"rate": float(rate), "publish_clock": True} if rate != 1.0 else {}
        specs.append(node("lidar_driver", "sim_lidar", "sim_lidar", values, source=True))
    elif source in ("emulator", "serial"):
        # drivers first: they retry the port every 0.5 s, so each connects as soon as its
        # emulator's pty appears and loses little of the scene, whose clock starts with the emulator
        for s in sensors:
            values: dict[str, Any] = {"frame_id": s, "topic_name": f"/{s}/scan"}
            if source == "emulator":
                values["serial_port"] = str(run_dir / f"{s}.pty")
            specs.append(node("lidar_driver", "rplidar_node", f"{s}_driver", values, source=True))
        if source == "emulator":
            for s in sensors:
                args = ["--link", str(run_dir / f"{s}.pty"), "--scene", emulator_scene(config, s),
                        "--epoch", EPOCH_AT_SOURCE_START, "--after-scene", "empty"]
                if truth_logs:
                    args += ["--truth-log", str(run_dir / f"{s}.truth")]
                specs.append(node("lidar_driver", "rplidar_emulator", f"{s}_emulator", source=True, args=args))
    elif source.startswith("replay:") and len(source) > len("replay:"):
        recording = source.split(":", 1)[1]
        if not Path(recording).exists():
            raise ValueError(f"recording {recording} does not exist")
        # only the scans: a recording of a live session also holds legs and /gait/*, which the graph makes itself
        scans = [f"/{s}/scan" for s in sensors]
        # the replay waits until its own publishers have matched every subscriber (the
        # graph above is gait_graph's view; the replay's discovery can lag it by seconds
        # under load: its first 1.5 s of scans were lost, all of a 5x replay's lidar3);
        # a detector, and with --record the recorder, on every scan topic
        args = [recording, "--rate", str(rate), "--topics", *scans,
                "--wait-subscribers", str(ready_timeout), "--min-subscribers", "2" if record is not None else "1"]
        specs.append(node("lidar_driver", "replay", "replay", args=args, source=True))
    else:
        raise ValueError(f"--source {source!r}: choose one of {', '.join(SOURCES)}")
    run_dir.mkdir(parents=True, exist_ok=True)
    settings_path.write_text(yaml.safe_dump(settings or {"gait_graph": {"ros__parameters": {}}}, sort_keys=False))
    return specs


def consumer_topics(sensors: Sequence[str]) -> list[str]:
    """The topics the consumers subscribe: each detector its scan, the fusion every leg."""
    return [f"/{s}/scan" for s in sensors] + [f"/{s}/legs/{side}" for s in sensors for side in ("left", "right")]


def wait_for_subscribers(topics: Sequence[str], timeout: float, stop: threading.Event,
                         give_up: Callable[[], bool] = lambda: False) -> list[str]:
    """Wait (graph polled) until every topic has a subscriber, ``stop`` is set or
    ``give_up()``; the topics still without one (empty: all ready)."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context, args=[])
    try:
        node = rclpy.create_node("gait_graph", context=context, start_parameter_services=False)
        deadline = time.monotonic() + timeout
        lonely = list(topics)
        while lonely and not stop.is_set() and not give_up() and time.monotonic() < deadline:
            lonely = [t for t in lonely if node.count_subscribers(t) == 0]
            if lonely:
                stop.wait(0.05)
        node.destroy_node()
        return lonely
    finally:
        rclpy.try_shutdown(context=context)


def wait_for_scans(topics: Sequence[str], timeout: float, stop: threading.Event) -> list[str]:
    """Wait until every topic delivered a LaserScan, ``stop`` is set or ``timeout``;
    the topics still silent (empty: all streaming)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import LaserScan

    context = Context()
    rclpy.init(context=context, args=[])
    try:
        node = rclpy.create_node("gait_graph_scene", context=context, start_parameter_services=False)
        silent = set(topics)
        for t in topics:
            node.create_subscription(LaserScan, t, lambda _m, t=t: silent.discard(t), qos_profile_sensor_data)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + timeout
        while silent and not stop.is_set() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        executor.shutdown()
        node.destroy_node()
        return sorted(silent)
    finally:
        rclpy.try_shutdown(context=context)


def start_scene_when_streaming(sup: "Supervisor", sensors: Sequence[str], timeout: float = SCENE_WAIT) -> None:
    """Once every sensor's scans flow (or after ``timeout``), start the emulators' scene."""
    t0 = time.monotonic()
    silent = wait_for_scans([f"/{s}/scan" for s in sensors], timeout, sup.stop)
    if sup.stop.is_set():
        return
    waited = time.monotonic() - t0
    why = (f"every driver streaming after {waited:.1f} s" if not silent else
           f"starting without {silent}, silent after {waited:.1f} s")
    sup.start_scene(time.time() + SCENE_LEAD, why)


class Supervisor:
    """Runs child processes, prefixes their output, stops them all together."""

    def __init__(self, specs: Sequence[NodeSpec], out: IO[str] = sys.stdout,
                 grace: float = 5.0, start_gap: float = 0.0, flush_wait: float = 1.0 + FLUSH_MARGIN) -> None:
        self.specs, self.out, self.grace, self.start_gap = list(specs), out, grace, start_gap
        self.flush_wait = flush_wait
        self.procs: dict[str, subprocess.Popen] = {}
        self.last_line: dict[str, str] = {}
        self.failure = ""
        """why the graph stopped with a non-zero code (empty on a clean stop)"""
        self.stop = threading.Event()
        self._lock = threading.Lock()
        self._readers: list[threading.Thread] = []
        self.scene_clocks: list[str] = []
        """the children that took the shared scene epoch (emulators): their stdin is a pipe"""

    def say(self, name: str, line: str) -> None:
        with self._lock:
            self.out.write(f"[{name}] {line.rstrip()}\n")
            self.out.flush()

    def _pump(self, name: str, stream: IO[str]) -> None:
        for line in stream:
            self.say(name, line)
            if line.strip():
                self.last_line[name] = line.strip()

    def start(self, before_source: Callable[[], None] | None = None) -> None:
        """Start every child in order; ``before_source`` runs once before the first source."""
        epoch = ""
        for spec in self.specs:
            if spec.source and before_source is not None:
                before_source()
                before_source = None
            if spec.source and not epoch:
                epoch = f"{time.time() + EPOCH_HOLD:.6f}"
            clocked = EPOCH_AT_SOURCE_START in spec.command
            command = [epoch if a == EPOCH_AT_SOURCE_START else a for a in spec.command]
            if self.stop.is_set():
                return
            env = {**os.environ, "PYTHONUNBUFFERED": "1", "RCUTILS_LOGGING_BUFFERED_STREAM": "0", **spec.env}
            try:
                proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                        stdin=subprocess.PIPE if clocked else subprocess.DEVNULL, text=True,
                                        env=env, start_new_session=True)
            except OSError as exc:
                raise RuntimeError(f"{spec.name}: cannot start {spec.command[0]}: {exc}") from exc
            self.procs[spec.name] = proc
            if clocked:
                self.scene_clocks.append(spec.name)
            reader = threading.Thread(target=self._pump, args=(spec.name, proc.stdout), daemon=True,
                                      name=f"pump-{spec.name}")
            reader.start()
            self._readers.append(reader)
            self.say("gait_graph", f"started {spec.name} (pid {proc.pid})")
            if self.start_gap:
                self.stop.wait(self.start_gap)

    def start_scene(self, epoch: float, why: str) -> None:
        """Move every emulator's scene clock: scene time 0 at ``epoch`` (unix s)."""
        for name in self.scene_clocks:
            stdin = self.procs[name].stdin
            try:
                if stdin is not None:
                    stdin.write(f"epoch {epoch:.6f}\n")
                    stdin.flush()
            except OSError:   # it died: watch() says so
                pass
        self.say("gait_graph", f"scene epoch {epoch:.6f} (unix s, shared by every emulator): {why}")

    def watch(self) -> int:
        """Until Ctrl-C or a child dies: 0 on a clean stop, 1 when a node died (a source:
        after ``flush_wait`` s for the consumers' final flush)."""
        finished: set[str] = set()
        sources = {s.name for s in self.specs if s.source}
        drain_until: float | None = None
        while not self.stop.wait(0.1):
            for name, proc in self.procs.items():
                code = proc.poll()
                if code is None or name in finished:
                    continue
                finished.add(name)
                if code == 0:
                    self.say("gait_graph", f"{name} finished")
                    continue
                why = self._exit_reason(name, code)
                if name in sources and drain_until is None:
                    self.failure = f"source {why}"
                    drain_until = time.monotonic() + self.flush_wait
                    self.say("gait_graph", f"source {why}; the consumers flush for {self.flush_wait:.1f} s, "
                                           "then the graph stops")
                    continue
                if name in sources:
                    continue
                self.failure = why
                self.say("gait_graph", f"{why}; stopping the graph")
                self.shutdown()
                return 1
            if drain_until is not None and time.monotonic() >= drain_until:
                self.say("gait_graph", f"stopping the graph after the flush: {self.failure}")
                self.shutdown()
                return 1
            if len(finished) == len(self.procs):
                break
        self.shutdown()
        return 1 if self.failure else 0

    def _exit_reason(self, name: str, code: int) -> str:
        """'<name> died with exit code N: <its last output line>' (its output read to the end)."""
        for reader in self._readers:
            if reader.name == f"pump-{name}":
                reader.join(timeout=1.0)
        last = self.last_line.get(name, "")
        return f"{name} died with exit code {code}" + (f": {last}" if last else "")

    def shutdown(self) -> None:
        """SIGINT to every running child, wait ``grace``, then SIGTERM, SIGKILL."""
        self.stop.set()
        for sig, wait in ((signal.SIGINT, self.grace), (signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0)):
            alive = [(n, p) for n, p in self.procs.items() if p.poll() is None]
            if not alive:
                break
            if sig != signal.SIGINT:
                self.say("gait_graph", f"{sig.name} to {[n for n, _ in alive]}")
            for _, p in alive:
                try:
                    p.send_signal(sig)
                except ProcessLookupError:
                    pass
            deadline = time.monotonic() + wait
            for _, p in alive:
                try:
                    p.wait(max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    pass
        for reader in self._readers:
            reader.join(timeout=1.0)


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="gait_graph", description=__doc__.split("\n\n")[0])
    p.add_argument("config", type=Path)
    p.add_argument("--source", default="sim", help=f"one of {', '.join(SOURCES)}")
    p.add_argument("--params", type=Path, action="append", default=[], metavar="FILE",
                   help="extra parameter file for every node, after the config (e.g. a calibration's "
                        "extrinsics.yaml); repeatable")
    p.add_argument("--calib", action="store_true", help="also run the calibration node")
    p.add_argument("--record", type=Path, default=None, metavar="DIR",
                   help="also record every topic of the graph to this new rosbag2 (mcap) folder")
    p.add_argument("--rate", type=float, default=1.0, help="replay / simulation speed factor")
    p.add_argument("--grace", type=float, default=5.0, help="seconds between SIGINT and SIGTERM on shutdown")
    p.add_argument("--ready-timeout", type=float, default=30.0,
                   help="wait up to this many seconds for the consumers' subscriptions before starting the source")
    p.add_argument("--run-dir", type=Path, default=None,
                   help="folder for the settings file and the emulators' ptys (default: a temporary one, "
                        "removed at exit)")
    p.add_argument("--truth-logs", action="store_true",
                   help="--source emulator: each emulator logs every sample's truth to <run dir>/<s>.truth "
                        "(lidar_driver.rplidar.emulator.server.read_truth_log); use with --run-dir")
    p.add_argument("--flush-wait", type=float, default=None,
                   help="seconds the consumers get to flush after a source fails, before the graph stops "
                        f"(default: the fusion's idle_flush + {FLUSH_MARGIN})")
    p.add_argument("--dry-run", action="store_true", help="print the commands and exit")
    return p.parse_args(list(argv))


def main(args: Sequence[str] | None = None) -> int:
    opts = parse_args(list(sys.argv[1:] if args is None else args))
    if opts.run_dir is not None:
        return run_graph(opts, opts.run_dir.resolve())
    with tempfile.TemporaryDirectory(prefix="gait_graph_") as run_dir:
        return run_graph(opts, Path(run_dir))


def flush_wait(opts: argparse.Namespace) -> float:
    """--flush-wait, else the config's gait_fusion idle_flush (1.0 s by default) + FLUSH_MARGIN."""
    if opts.flush_wait is not None:
        if not opts.flush_wait >= 0:
            raise ValueError(f"--flush-wait {opts.flush_wait}: must be >= 0")
        return float(opts.flush_wait)
    section = load_config(opts.config.resolve()).get("gait_fusion", {}).get("ros__parameters", {})
    return float(section.get("idle_flush", 1.0)) + FLUSH_MARGIN


def run_graph(opts: argparse.Namespace, run_dir: Path) -> int:
    try:
        specs = plan(opts.config.resolve(), opts.source, opts.calib, opts.rate, run_dir=run_dir,
                     params=[p.resolve() for p in opts.params], truth_logs=opts.truth_logs,
                     record=opts.record.resolve() if opts.record else None, ready_timeout=opts.ready_timeout)
        wait = flush_wait(opts)
    except ValueError as exc:
        print(f"gait_graph: {exc}", file=sys.stderr)
        return 2
    if opts.dry_run:
        for s in specs:
            print(f"{s.name}: {' '.join(s.command)}")
        settings = specs[0].command[specs[0].command.index("-r") - 1]
        print(f"# {settings}:\n{Path(settings).read_text()}", end="")
        return 0
    sup = Supervisor(specs, grace=opts.grace, flush_wait=wait)

    def on_signal(signum: int, _frame: object) -> None:
        sup.say("gait_graph", f"{signal.Signals(signum).name}: stopping every node")
        sup.stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    def consumers_ready() -> None:
        if opts.ready_timeout <= 0:
            return
        t0 = time.monotonic()

        def consumer_died() -> bool:
            return any(p.poll() not in (None, 0) for p in sup.procs.values())

        lonely = wait_for_subscribers(consumer_topics(sensors_of(load_config(opts.config.resolve()))),
                                      opts.ready_timeout, sup.stop, consumer_died)
        if consumer_died():
            return
        if lonely:
            sup.say("gait_graph", f"no subscriber on {lonely} after {opts.ready_timeout} s; starting the source anyway")
        elif not sup.stop.is_set():
            sup.say("gait_graph", f"consumers subscribed after {time.monotonic() - t0:.1f} s; starting the source")

    try:
        sup.start(consumers_ready)
    except RuntimeError as exc:
        sup.say("gait_graph", str(exc))
        sup.shutdown()
        return 1
    if sup.scene_clocks:
        threading.Thread(target=start_scene_when_streaming, daemon=True, name="scene-start",
                         args=(sup, sensors_of(load_config(opts.config.resolve())))).start()
    return sup.watch()


if __name__ == "__main__":
    sys.exit(main())
