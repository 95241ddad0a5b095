"""The graph of one ``gait_graph`` run: which processes, with which arguments
and parameter files, in which order.

Every node is its own process (the packages' console scripts), each given
``--ros-args --params-file <config> [--params-file <extra> ...] --params-file
<run dir>/gait_graph_settings.yaml -r __node:=<name>`` (a later file overrides
an earlier one: a calibration's ``extrinsics.yaml`` replaces the config's
extrinsics; the last file holds gait_graph's own per-node values: each
detector's sensor, the drivers' frame, topic and emulator pty, the simulation
rate).  With ``--source emulator`` every sensor gets its own RPLIDAR emulator
on its own pty, casting rays into the simulator scene the config's
``sim_lidar`` section names (layout, kind, speed, seed) as seen by that
sensor, and a driver on that pty.  Consumers come first (detectors
``<s>_legs``, ``gait_fusion``, optionally ``multi_calib`` and ``record``, which
writes every topic of the graph to a new rosbag2/mcap folder), then the
source (``sim_lidar``, ``<s>_emulator`` + ``<s>_driver``, ``<s>_driver`` on
serial ports, or ``replay``).
"""
from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from leg_detector.shared.config import SharedConfig, flatten_ros_params, load_yaml_params
from lidar_driver.params_files import load_params_file, with_setting
from lidar_driver.topic_map import scan_orders_from_params, topics_from_params

SOURCES = ("sim", "emulator", "serial", "replay:<recording>")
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
    """The config YAML as a mapping with a ``/**: ros__parameters:`` section (ValueError naming the file)."""
    data = load_params_file(path, "config")
    if not isinstance(data.get("/**", {}).get("ros__parameters"), dict):
        raise ValueError(f"config {path}: needs a '/**: ros__parameters:' section with the shared values")
    return data


def sensors_of(config: dict[str, Any], path: Path | None = None) -> list[str]:
    """The config's ``sensors`` (ValueError unless a non-empty list of names)."""
    sensors = config["/**"]["ros__parameters"].get("sensors")
    if not isinstance(sensors, list) or not sensors or not all(isinstance(s, str) for s in sensors):
        where = f"config {path}: " if path is not None else ""
        raise ValueError(f"{where}'/**' ros__parameters needs 'sensors': a non-empty list of names, got {sensors!r}")
    return sensors


def check_shared(files: Sequence[Path]) -> None:
    """The shared parameters of the config and the extra files, merged as the nodes merge
    them, are valid (types, sensors, extrinsics of known sensors only); ValueError naming
    the key and the file that set it."""
    try:
        SharedConfig.from_params(load_yaml_params(list(files), "gait_fusion"))
    except ValueError as exc:
        raise ValueError(with_setting(str(exc), files, "gait_fusion")) from None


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
        load_params_file(Path(path), "--params")


EPOCH_AT_SOURCE_START = "@epoch"
"""placeholder of the emulators' ``--epoch``: replaced when the sources start by
that wall time + EPOCH_HOLD, one value for every emulator (one shared scene clock)"""


SETTINGS_FILE = "gait_graph_settings.yaml"
"""gait_graph's own per-node values, the last parameter file of every node: rcl
prefers a node's section of a file to a ``-p`` override, so ``-p`` could not
replace e.g. the config's ``<s>_driver`` serial port by the emulator's pty"""


def plan(config_path: Path, source: str, calib: bool = False, rate: float = 1.0,
         resolve: Any = executable, run_dir: Path | None = None,
         params: Sequence[Path] = (), truth_logs: bool = False, record: Path | None = None,
         ready_timeout: float = 30.0, topics: dict[str, str] | None = None) -> list[NodeSpec]:
    """The processes of the graph, consumers first, then the source; ``params``:
    extra parameter files given to every node after the config; ``truth_logs``:
    each emulator logs every sample's truth to ``run_dir/<s>.truth``; ``record``:
    a new folder the recorder writes; a replay waits up to ``ready_timeout`` s until
    its publishers have matched every consumer (and the recorder).  Writes
    ``run_dir/gait_graph_settings.yaml`` (a new temporary folder by default);
    ``topics``: {sensor: recording topic} a replay publishes as /<sensor>/scan
    (over the config's ``topics: {<s>: TOPIC}``)."""
    config = load_config(config_path)
    sensors = sensors_of(config, config_path)
    if not rate > 0:
        raise ValueError(f"--rate {rate}: must be > 0")
    check_params_files(params)
    check_shared([config_path, *params])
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

    # scan_order: {<s>: ORDER} in /** (what gait_offline and calibrate_bag read) is the sensor's detector's scan_order
    orders = scan_orders_from_params(flatten_ros_params(config["/**"]["ros__parameters"]), sensors)
    specs = [node("leg_detector", "leg_detector_node", f"{s}_legs",
                  {"sensor": s, **({"scan_order": orders[s]} if s in orders else {})}) for s in sensors]
    specs.append(node("gait_fusion", "gait_fusion_node", "gait_fusion"))
    if calib:
        specs.append(node("multi_calib", "calib_node", "multi_calib"))
    if record is not None:
        if Path(record).exists():
            raise ValueError(f"--record {record}: exists already; choose a new folder")
        # under a replay the recorder logs the replayed time (/clock), the time of the scans' headers
        clock = {"use_sim_time": True} if source.startswith("replay:") else {}
        specs.append(node("lidar_driver", "record", "record", {"discovery_period": RECORD_DISCOVERY, **clock},
                          args=["-o", str(record)]))
    if source == "sim":
        sim_values = {"rate": float(rate), "publish_clock": True} if rate != 1.0 else {}
        specs.append(node("lidar_driver", "sim_lidar", "sim_lidar", sim_values, source=True))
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
        mapped = {**topics_from_params(flatten_ros_params(config["/**"]["ros__parameters"])), **(topics or {})}
        stray = sorted(set(mapped) - set(sensors))
        if stray:
            raise ValueError(f"--topic / topics.{stray[0]}: {stray[0]!r} is not one of sensors {list(sensors)}")
        scans = [mapped.get(s, f"/{s}/scan") for s in sensors]
        # the replay waits until its own publishers have matched every subscriber (the
        # graph above is gait_graph's view; the replay's discovery can lag it by seconds
        # under load: its first 1.5 s of scans were lost, all of a 5x replay's lidar3);
        # a detector, and with --record the recorder, on every scan topic
        args = [recording, "--rate", str(rate), "--topics", *scans,
                "--wait-subscribers", str(ready_timeout), "--min-subscribers", "2" if record is not None else "1"]
        if mapped:
            args += ["--remap", *(f"{t}:=/{s}/scan" for s, t in mapped.items())]
        specs.append(node("lidar_driver", "replay", "replay", args=args, source=True))
    else:
        raise ValueError(f"--source {source!r}: choose one of {', '.join(SOURCES)}")
    run_dir.mkdir(parents=True, exist_ok=True)
    settings_path.write_text(yaml.safe_dump(settings or {"gait_graph": {"ros__parameters": {}}}, sort_keys=False))
    return specs


def consumer_topics(sensors: Sequence[str]) -> list[str]:
    """The topics the consumers subscribe: each detector its scan, the fusion every leg."""
    return [f"/{s}/scan" for s in sensors] + [f"/{s}/legs/{side}" for s in sensors for side in ("left", "right")]
