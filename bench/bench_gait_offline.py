"""Offline gait pipeline throughput (multiples of real time, three LiDARs, one
core) split into its stages, and live latencies.

* detection: leg_detector's LegDetector on every scan (720 samples);
* fusion: combination + association + spline smoothing of both legs;
* steps: contacts + gait parameters;
* reading: gait_offline's read of the shipped mcap recording.
Live: scan -> leg observation (detector compute per scan) and contact ->
released step (data time from the contact to the update that released it, plus
that update's compute), through gait_fusion.sliding_window with its defaults.

    python bench/bench_gait_offline.py
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from gait_fusion.combination import combine
from gait_fusion.evaluation import sim_setup
from gait_fusion.gait_pipeline import FusionConfig, detect_all, detectors_for, fuse, gait_from_trajectories
from gait_fusion.sliding_window import LiveFusion
from lidar_driver.recording import read_scans
from lidar_driver.sim_scene import preset
from lidar_driver.simulator import simulate

ROOT = Path(__file__).resolve().parents[1]


def stages(layout: str) -> None:
    sc = preset(layout, "walk", "normal", seed=3)
    shared, _ = sim_setup(sc)
    scans = list(simulate(sc))
    data_s = sc.duration
    cfg = FusionConfig()
    t0 = time.perf_counter()
    obs, _, _ = detect_all(scans, detectors_for(shared))
    t1 = time.perf_counter()
    fused = combine(obs, {s: shared.pose_of(s) for s in shared.sensors})
    _, _, trajectories = fuse(fused, cfg)
    t2 = time.perf_counter()
    contacts, _, _ = gait_from_trajectories(trajectories, cfg.steps)
    t3 = time.perf_counter()
    total = t3 - t0
    print(f"{layout:8s} {data_s:6.1f} s, {len(scans)} scans, {len(obs)} observations, {len(contacts)} contacts")
    for name, dt in (("detection", t1 - t0), ("fusion", t2 - t1), ("steps", t3 - t2), ("total", total)):
        print(f"   {name:10s} {dt * 1e3:8.1f} ms  {data_s / dt:8.0f}x real time")
    live_latency(scans, shared, obs, data_s)


def live_latency(scans, shared, obs, data_s: float) -> None:
    det = detectors_for(shared)
    per_scan = []
    for s in scans[:300]:
        t0 = time.perf_counter()
        det[s.frame_id].detect(s)
        per_scan.append(time.perf_counter() - t0)
    live = LiveFusion()
    live.set_poses({s: shared.pose_of(s) for s in shared.sensors})
    contact_latency, compute = [], []
    nxt = obs[0].t + live.cfg.hop
    for o in sorted(obs, key=lambda o: o.t):
        live.add(o)
        if o.t >= nxt:
            nxt += live.cfg.hop
            t0 = time.perf_counter()
            u = live.update()
            dt = time.perf_counter() - t0
            compute.append(dt)
            contact_latency += [u.newest - c.t + dt for c in u.contacts]
    per_scan = np.array(per_scan) * 1e3
    compute = np.array(compute) * 1e3
    print(f"   live: scan -> observation {np.median(per_scan):.2f} ms median, {per_scan.max():.2f} ms max; "
          f"update compute {np.median(compute):.1f} ms median, {compute.max():.1f} ms max (hop {live.cfg.hop * 1e3:.0f} ms)")
    if contact_latency:
        cl = np.array(contact_latency)
        print(f"   live: contact -> published contact {cl.mean():.2f} s mean, {cl.max():.2f} s max "
              f"(bound: next swing peak + lag {live.cfg.lag} s + hop {live.cfg.hop} s)")


def reading() -> None:
    bag = ROOT / "data" / "sim" / "triangle_normal" / "triangle_normal.mcap"
    if not bag.exists():
        return
    t0 = time.perf_counter()
    n = sum(1 for _ in read_scans(bag))
    dt = time.perf_counter() - t0
    print(f"reading  {bag.name}: {n} scans in {dt * 1e3:.0f} ms ({9.0 / dt:.0f}x real time for its 9 s)")


def main() -> None:
    for layout in ("triangle", "line"):
        stages(layout)
    reading()
    print("goal: total >= 300x real time for three LiDARs on one core")


if __name__ == "__main__":
    main()
