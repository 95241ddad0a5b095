"""Offline gait pipeline throughput (multiples of real time, three LiDARs, one
core) split into its stages, and live latencies.

* detection: leg_detector's LegDetector on every scan (720 samples), batched
  (gait_pipeline.detect_all, BATCH_SCANS scans per call) against the same code
  with a batch of one (the live node's path), measured in the same run;
* fusion: combination + association + spline smoothing of both legs;
* steps: contacts + gait parameters;
* reading: the shipped mcap recording through read_scans (LaserScan bytes
  parsed in blocks by lidar_driver.recording.cdr_batch) against the generic rosbags
  deserialiser;
* end to end: gait_pipeline.run over read_scans of the shipped recording (what
  gait_offline runs, without writing outputs) against generic reading + batch of
  one, and its split by stage.
Live: scan -> leg observation (detector compute per scan) and contact ->
released step (data time from the contact to the update that released it, plus
that update's compute), through gait_fusion.live.sliding_window with its defaults.

    python bench/bench_gait_offline.py [--accuracy]

``--accuracy`` adds the accuracy tables (``seen``: true contacts whose leg was
observed before and after them, evaluation.observable) against simulator truth (seeds 0-2):
triangle slow/normal/fast with three LiDARs and with lidar1 alone, line
normal/fast, and the penalty sweep alpha1=alpha2=alpha3 in 1e-4..1e-1.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from gait_fusion.core.combination import combine
from gait_fusion.live.sliding_window import LiveFusion
from gait_fusion.offline.pipeline import FusionConfig, detect_all, detectors_for, fuse, gait_from_trajectories, run
from gait_fusion.testing.evaluation import sim_setup
from leg_detector.shared.config import SharedConfig, load_yaml_params
from lidar_driver.recording import LASER_SCAN, Recording, read_scans
from lidar_driver.scan_msg import scan_from_msg
from lidar_driver.sim.raycast import simulate
from lidar_driver.sim.scene import preset

ROOT = Path(__file__).resolve().parents[1]


def _best(fn, repeat: int = 3) -> float:
    """Fastest of ``repeat`` runs, in CPU seconds of this process (one core;
    the machine is shared, CPU time and the minimum are the least disturbed)."""
    best = np.inf
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return best


def stages(layout: str) -> None:
    sc = preset(layout, "walk", "normal", seed=3)
    shared, _ = sim_setup(sc)
    scans = list(simulate(sc))
    data_s = sc.duration
    cfg = FusionConfig()
    obs, _, _ = detect_all(scans, detectors_for(shared))
    one = _best(lambda: detect_all(scans, detectors_for(shared), batch=1))
    batched = _best(lambda: detect_all(scans, detectors_for(shared)))
    fused = combine(obs, {s: shared.pose_of(s) for s in shared.sensors})
    trajectories = fuse(fused, cfg)[2]
    fusion = _best(lambda: fuse(combine(obs, {s: shared.pose_of(s) for s in shared.sensors}), cfg))
    contacts = gait_from_trajectories(trajectories, cfg.steps)[0]
    steps = _best(lambda: gait_from_trajectories(trajectories, cfg.steps))
    print(f"{layout:8s} {data_s:6.1f} s, {len(scans)} scans, {len(obs)} observations, {len(contacts)} contacts")
    rows = (("detection, batch of 1", one), ("detection, batched", batched), ("fusion", fusion), ("steps", steps),
            ("total, batched", batched + fusion + steps))
    for name, dt in rows:
        print(f"   {name:22s} {dt * 1e3:8.1f} ms  {dt / len(scans) * 1e6:7.1f} us/scan  {data_s / dt:8.0f}x real time")
    print(f"   detection speed-up batched / batch of 1: {one / batched:.1f}x")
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


def _generic_scans(bag: Path):
    """Every LaserScan through the generic deserialiser (the baseline)."""
    rec = Recording(bag)
    for msg in rec.messages():
        if msg.msgtype == LASER_SCAN:
            yield msg.topic, scan_from_msg(rec.deserialize(msg))


def _long_copy(bag: Path, out: Path, copies: int) -> Path:
    """The recording ``copies`` times end to end (stamps shifted by its length):
    a longer recording, so the per-recording costs (opening, type parsing)
    weigh as they do on a real session."""
    from dataclasses import replace

    from lidar_driver.recording import RecordingWriter
    scans = list(read_scans(bag))
    span = max(s.stamp for _, s in scans) - min(s.stamp for _, s in scans) + scans[0][1].scan_time
    with RecordingWriter(out) as w:
        for k in range(copies):
            for topic, s in scans:
                w.write_scan(topic, replace(s, stamp=s.stamp + k * span))
    return out


def _read_and_run(bag: Path, shared: SharedConfig, label: str) -> None:
    scans = [s for _, s in read_scans(bag)]
    data_s = max(s.stamp for s in scans) - min(s.stamp for s in scans) + scans[0].scan_time
    fast = _best(lambda: sum(1 for _ in read_scans(bag)))
    generic = _best(lambda: sum(1 for _ in _generic_scans(bag)))
    print(f"{label}: {len(scans)} scans, {data_s:.1f} s of data")
    print("   reading")
    for name, dt in (("generic deserialiser", generic), ("LaserScan fast path", fast)):
        print(f"     {name:26s} {dt * 1e3:8.1f} ms  {dt / len(scans) * 1e6:7.1f} us/scan  {data_s / dt:8.0f}x real time")
    print(f"     reading speed-up: {generic / fast:.1f}x")
    base = _best(lambda: run((s for _, s in _generic_scans(bag)), shared, batch=1), repeat=2)
    new = _best(lambda: run((s for _, s in read_scans(bag)), shared), repeat=2)
    print("   end to end (read + detect + fuse + steps, gait_offline without writing outputs)")
    for name, dt in (("before: generic, 1 scan", base), ("after: fast path, batched", new)):
        print(f"     {name:26s} {dt * 1e3:8.1f} ms  {dt / len(scans) * 1e6:7.1f} us/scan  {data_s / dt:8.0f}x real time")
    print(f"     end-to-end speed-up: {base / new:.1f}x")
    split(scans, shared, fast, data_s)


def split(scans, shared: SharedConfig, reading: float, data_s: float) -> None:
    """The end-to-end time by stage (each stage on the previous one's output)."""
    cfg = FusionConfig()
    poses = {s: shared.pose_of(s) for s in shared.sensors}
    obs = detect_all(scans, detectors_for(shared))[0]
    trajectories = fuse(combine(obs, poses), cfg)[2]
    rows = (("reading", reading), ("detection", _best(lambda: detect_all(scans, detectors_for(shared)))),
            ("fusion", _best(lambda: fuse(combine(obs, poses), cfg))),
            ("steps", _best(lambda: gait_from_trajectories(trajectories, cfg.steps))))
    total = sum(dt for _, dt in rows)
    print("   by stage (each timed alone, best of 3)")
    for name, dt in rows + (("sum", total),):
        print(f"     {name:26s} {dt * 1e3:8.1f} ms  {dt / len(scans) * 1e6:7.1f} us/scan  {data_s / dt:8.0f}x real time")


def reading_and_end_to_end() -> None:
    import tempfile
    bag = ROOT / "data" / "sim" / "triangle_normal" / "triangle_normal.mcap"
    if not bag.exists():
        return
    shared = SharedConfig.from_params(load_yaml_params([ROOT / "config" / "triangle.yaml"], "gait_fusion"))
    _read_and_run(bag, shared, f"{bag.name} (config/triangle.yaml, walkway mask)")
    with tempfile.TemporaryDirectory() as tmp:
        _read_and_run(_long_copy(bag, Path(tmp) / "long", 4), shared, f"{bag.name} x 4 end to end")


def _detections(layout: str, speed: str, seed: int):
    sc = preset(layout, "walk", speed, seed=seed)
    shared, to_ref = sim_setup(sc)
    obs, _, _ = detect_all(simulate(sc), detectors_for(shared))
    return sc, shared, to_ref, obs


def _observable(sc, shared, to_ref, obs, sensors) -> int:
    from gait_fusion.testing.evaluation import observable
    raw = combine([o for o in obs if o.sensor in sensors], {s: shared.pose_of(s) for s in sensors})
    return sum(observable(sc.walker.contacts(), raw, sc.walker, to_ref))


def _score(sc, shared, to_ref, obs, sensors, cfg):
    from gait_fusion.testing.evaluation import score
    poses = {s: shared.pose_of(s) for s in sensors}
    chosen = [o for o in obs if o.sensor in sensors]
    ref = shared.reference_sensor if shared.reference_sensor in sensors else sensors[0]
    # express everything in the chosen reference (lidar1 is the reference in both cases here)
    assert ref == shared.reference_sensor
    _, _, trajectories = fuse(combine(chosen, poses), cfg)
    _, steps, _ = gait_from_trajectories(trajectories, cfg.steps)
    return score(steps, trajectories, sc.walker, to_ref)


def accuracy() -> None:
    from gait_fusion.core.spline import SplineSmoother
    print("\naccuracy vs simulator truth, seeds 0-2 pooled (RMSE; L = step length, W = step width, dt = contact time)")
    print(f"{'layout':8s} {'speed':6s} {'lidars':6s} {'det/true':>8s} {'seen':>4s} {'false':>5s} {'L left mm':>9s} {'L right mm':>10s} "
          f"{'W mm':>6s} {'dt ms':>6s} {'dist mm':>8s} {'traj mm':>7s}")
    cache = {}
    for layout, speeds in (("triangle", ("slow", "normal", "fast")), ("line", ("normal", "fast"))):
        for speed in speeds:
            for sensors in (["lidar1", "lidar2", "lidar3"], ["lidar1"]):
                if layout == "line" and len(sensors) == 1:
                    continue
                rows, seen = [], 0
                for seed in range(3):
                    key = (layout, speed, seed)
                    if key not in cache:
                        cache[key] = _detections(layout, speed, seed)
                    rows.append(_score(*cache[key], sensors, FusionConfig()))
                    seen += _observable(*cache[key], sensors)
                det = sum(r.detected for r in rows)
                true = sum(r.true_contacts for r in rows)
                rm = lambda f: 1e3 * float(np.sqrt(np.nanmean([f(r) ** 2 for r in rows])))
                print(f"{layout:8s} {speed:6s} {len(sensors):6d} {det:4d}/{true:<3d} {seen:4d} {sum(r.false_steps for r in rows):5d} "
                      f"{rm(lambda r: r.step_length_rmse['left']):9.1f} {rm(lambda r: r.step_length_rmse['right']):10.1f} "
                      f"{rm(lambda r: np.nanmean(list(r.step_width_rmse.values()))):6.1f} {rm(lambda r: r.contact_time_rmse):6.0f} "
                      f"{rm(lambda r: r.walking_distance_error):8.1f} {rm(lambda r: np.mean(list(r.trajectory_rmse.values()))):7.1f}")
    print("\npenalty sweep, triangle normal, three LiDARs, seeds 0-2")
    print(f"{'alpha':>7s} {'det/true':>8s} {'L mm':>6s} {'dt ms':>6s} {'traj mm':>7s}")
    for alpha in (1e-4, 1e-3, 1e-2, 3e-2, 1e-1):
        cfg = FusionConfig(smoother=SplineSmoother(alphas=(alpha, alpha, alpha)))
        rows = [_score(*cache[("triangle", "normal", seed)], ["lidar1", "lidar2", "lidar3"], cfg) for seed in range(3)]
        rm = lambda f: 1e3 * float(np.sqrt(np.nanmean([f(r) ** 2 for r in rows])))
        print(f"{alpha:7.0e} {sum(r.detected for r in rows):4d}/{sum(r.true_contacts for r in rows):<3d} "
              f"{rm(lambda r: np.mean(list(r.step_length_rmse.values()))):6.1f} {rm(lambda r: r.contact_time_rmse):6.0f} "
              f"{rm(lambda r: np.mean(list(r.trajectory_rmse.values()))):7.1f}")


def main() -> None:
    for layout in ("triangle", "line"):
        stages(layout)
    reading_and_end_to_end()
    print("goal: total >= 300x real time for three LiDARs on one core")
    if "--accuracy" in sys.argv:
        accuracy()


if __name__ == "__main__":
    main()
