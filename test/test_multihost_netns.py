"""The graph across "hosts": network namespaces on a bridge, DDS over UDP only.
One namespace per sensor replays that sensor's scans of the shipped recording;
the fusion namespace runs the detectors, the fusion and an outside subscriber.
The steps must arrive and match the simulator's truth."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

import soak  # noqa: E402

SHIPPED = ROOT / "data" / "sim" / "triangle_normal"
PROFILE = ROOT / "config" / "fastdds_udp_only.xml"
SENSORS = ["lidar1", "lidar2", "lidar3"]


def _netns_usable() -> str | None:
    if os.geteuid() != 0:
        return "needs root (ip netns)"
    if shutil.which("ip") is None:
        return "iproute2 'ip' not installed"
    probe = f"probe{os.getpid()}"
    if subprocess.run(["ip", "netns", "add", probe], capture_output=True).returncode != 0:
        return "ip netns add is not permitted here"
    subprocess.run(["ip", "netns", "del", probe], capture_output=True)
    return None


# alone: three real-time replays across network namespaces; a second worker's load delays a detector's legs past
# the fusion's windows
pytestmark = [pytest.mark.skipif(_netns_usable() is not None, reason=str(_netns_usable())), pytest.mark.alone]


def ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True)


@pytest.fixture
def hosts() -> list[str]:
    tag = f"{os.getpid() % 10000}"
    br, names = f"brg{tag}", [f"gait{tag}"] + [f"lid{k}_{tag}" for k in range(1, 4)]
    subnet = 100 + os.getpid() % 100
    ip("link", "add", br, "type", "bridge")
    ip("link", "set", br, "up")
    try:
        for i, h in enumerate(names):
            ip("netns", "add", h)
            ip("link", "add", f"v{tag}_{i}", "type", "veth", "peer", "name", "eth0", "netns", h)
            ip("link", "set", f"v{tag}_{i}", "master", br, "up")
            ip("-n", h, "addr", "add", f"10.{subnet}.0.{i + 2}/24", "dev", "eth0")
            ip("-n", h, "link", "set", "eth0", "up")
            ip("-n", h, "link", "set", "lo", "up")
            ip("-n", h, "route", "add", "224.0.0.0/4", "dev", "eth0")
        yield names
    finally:
        for h in names:
            subprocess.run(["ip", "netns", "del", h], capture_output=True)
        subprocess.run(["ip", "link", "del", br], capture_output=True)


def test_steps_cross_the_bridge_intact(hosts: list[str], tmp_path: Path) -> None:
    env = {"ROS_DOMAIN_ID": str(soak.fresh_domain()), "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET",
           "FASTRTPS_DEFAULT_PROFILES_FILE": str(PROFILE)}
    graph = soak.GraphRun(tmp_path, env)
    fusion_host, driver_hosts = hosts[0], hosts[1:]
    exec_in = lambda h: ["ip", "netns", "exec", h]  # noqa: E731
    files = ["--params-file", str(ROOT / "config" / "triangle.yaml")]
    sub = subprocess.Popen([*exec_in(fusion_host), sys.executable, str(ROOT / "tools" / "example_subscriber.py"),
                            "--json"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                           env={**os.environ, **env})
    try:
        for s in SENSORS:
            graph.start(f"{s}_legs", [soak.lib_exe("leg_detector", "leg_detector_node"), "--ros-args", *files,
                                      "-p", f"sensor:={s}", "-r", f"__node:={s}_legs"], exec_in(fusion_host))
        graph.start("gait_fusion", [soak.lib_exe("gait_fusion", "gait_fusion_node"), "--ros-args", *files,
                                    "-r", "__node:=gait_fusion"], exec_in(fusion_host))
        for s, h in zip(SENSORS, driver_hosts):
            graph.start(f"{s}_replay", [soak.lib_exe("lidar_driver", "replay"), str(SHIPPED), "--topics",
                                        f"/{s}/scan", "--wait-subscribers", "40"], exec_in(h))
        end = time.monotonic() + 90
        while any(graph.procs[f"{s}_replay"].poll() is None for s in SENSORS) and time.monotonic() < end:
            time.sleep(0.2)
        assert {graph.procs[f"{s}_replay"].returncode for s in SENSORS} == {0}, \
            {s: graph.log(f"{s}_replay")[-1500:] for s in SENSORS}
        time.sleep(4.0)   # idle_flush (1 s) + the final update
        sub.send_signal(signal.SIGINT)
        lines = [json.loads(ln) for ln in sub.communicate(timeout=20)[0].splitlines() if ln.startswith("{")]
    finally:
        graph.stop()
        if sub.poll() is None:
            sub.kill()
    steps = [ln["step"] for ln in lines if "step" in ln]
    truth = json.loads((SHIPPED / "truth.json").read_text())["contacts"]
    # each truth contact matched by a released contact of the same side within one scan
    # period (0.1 s) of time: the detectors see the same scans as in a one-host run
    matched = [c for c in truth if any(s["side"] == c["side"] and abs(float(s["t"]) - c["t"]) < 0.1 for s in steps)]
    assert len(matched) >= len(truth) - 2, (len(steps), steps, graph.log("gait_fusion")[-1500:])
