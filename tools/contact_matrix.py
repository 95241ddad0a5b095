"""Contact matrix against simulator truth: every true foot contact of the
scenario matrix (triangle slow/normal/fast with three LiDARs and with lidar1
alone, line slow/normal/fast), found or missed, with the reason of each miss,
and every false step.

    python tools/contact_matrix.py [--seeds 0 1 2] [--only triangle] [--verbose]

Per scenario one line: found/true, seen (leg observed before and after the
contact, evaluation.observable), false steps, step-length RMSE (all steps; and
``L>=2``: without the first two contacts' steps, the set every version
measured), contact-time RMSE; the total also over the contacts whose leg is
seen before and after them; with
``--verbose`` (or for a miss) one line per contact: side, time since the walk
started, the found contact's time error, and for a miss a reason:

* ``initiation``: the first contact of the walk (first foot landing after standing);
* ``closing``: the last contact of that leg (it comes to rest);
* ``unseen``: the leg was not observed before and after it (occlusion); with the
  evidence from the simulator: the most noise-free rays that reached that leg in
  one scan of any sensor from 0.2 s before the contact to the end of the walk,
  against the detector's ``min_points`` (fewer: no sensor could measure it);
* ``gap``: the nearest published observations of that leg are > 0.35 s apart around it;
* ``other``.
"""
from __future__ import annotations

import argparse

import numpy as np

from gait_fusion.core.combination import combine
from gait_fusion.offline.pipeline import FusionConfig, detect_all, detectors_for, fuse, gait_from_trajectories
from gait_fusion.testing.evaluation import match, observable, score, sim_setup
from leg_detector.detection.clustering import ClusteringParams
from lidar_driver.geometry import ray_circle_distances
from lidar_driver.sim.raycast import simulate, turn_start
from lidar_driver.sim.scene import preset

THREE = ["lidar1", "lidar2", "lidar3"]
SCENARIOS = [("triangle", sp, s) for sp in ("slow", "normal", "fast") for s in (THREE, ["lidar1"])] + \
            [("line", sp, THREE) for sp in ("slow", "normal", "fast")]


def rays_on_leg(sc, side: str, t0: float, t1: float) -> int:
    """Most noise-free rays of one scan of any sensor whose first hit is ``side``'s
    shin within the sensor's range, over the scans in [t0, t1] (simulator truth)."""
    leg = 0 if side == "left" else 1  # Scenario.circles_at: the walker's left, right shins first
    best = 0
    for sensor in sc.sensors:
        world = sensor.yaw + sensor.bearings()
        directions = np.column_stack((np.cos(world), np.sin(world)))
        origins = np.broadcast_to([[sensor.x, sensor.y]], directions.shape)
        first = int(np.ceil((t0 - sc.t0 - sensor.phase) / sensor.scan_time))
        last = int(np.floor((t1 - sc.t0 - sensor.phase) / sensor.scan_time))
        for turn in range(max(first, 0), last + 1):
            times = turn_start(sc, sensor, turn) + sensor.time_increment * np.arange(sensor.samples_per_turn)
            d = ray_circle_distances(np.ascontiguousarray(origins), directions, *sc.circles_at(times))
            on = (np.argmin(d, axis=1) == leg) & (d[:, leg] >= sensor.range_min) & (d[:, leg] <= sensor.range_max)
            best = max(best, int(on.sum()))
    return best


def _reason(i: int, truth, seen: list[bool], obs_t: dict[str, np.ndarray], sc=None) -> tuple[str, str]:
    """(reason, evidence) of a missed true contact (module docstring)."""
    c = truth[i]
    if i == 0:
        return "initiation", ""
    evidence = ""
    if not seen[i] and sc is not None:
        t = obs_t[c.side]
        since = float(t[t <= c.t][-1]) if np.any(t <= c.t) else sc.t0
        evidence = (f"last seen {c.t - since:.2f} s before, then <= {rays_on_leg(sc, c.side, c.t - 0.2, sc.walker.t_end)}"
                    f" rays/scan on the leg from 0.2 s before to the end (a leg needs {ClusteringParams().min_points})")
    if not any(o.side == c.side for o in truth[i + 1:]):
        return ("closing (unseen)" if not seen[i] else "closing"), evidence
    if not seen[i]:
        return "unseen", evidence
    t = obs_t[c.side]
    before, after = t[t <= c.t], t[t > c.t]
    if len(before) and len(after) and after[0] - before[-1] > 0.35:
        return f"gap {after[0] - before[-1]:.2f}s", ""
    return "other", ""


def scenario(layout: str, speed: str, sensors: list[str], seed: int, verbose: bool, cache: dict) -> dict:
    key = (layout, speed, seed)
    if key not in cache:
        sc = preset(layout, "walk", speed, seed=seed)
        shared, to_ref = sim_setup(sc)
        cache[key] = (sc, shared, to_ref, detect_all(simulate(sc), detectors_for(shared))[0])
    sc, shared, to_ref, obs = cache[key]
    poses = {s: shared.pose_of(s) for s in sensors}
    raw = combine([o for o in obs if o.sensor in sensors], poses)
    kept, _, trajectories = fuse(raw, FusionConfig())
    _, steps, _ = gait_from_trajectories(trajectories, FusionConfig().steps)
    s = score(steps, trajectories, sc.walker, to_ref)
    truth = sc.walker.contacts()
    seen = observable(truth, raw, sc.walker, to_ref)
    pairs = match(steps, truth, 0.15)
    by_t = {round(st.t, 9): st for st in sc.walker.steps()}
    t_go = sc.t0 + sc.walker.spec.standing_before
    obs_t = {name: kept.t[kept.side == code] for code, name in ((0, "left"), (1, "right"))}
    misses = []
    for i, c in enumerate(truth):
        if i in pairs:
            line = f"      {c.side:5s} {c.t - t_go:6.2f} s  found dt {1e3 * (steps[pairs[i]].t - c.t):+5.0f} ms"
        else:
            why, evidence = _reason(i, truth, seen, obs_t, sc)
            misses.append(why)
            line = f"      {c.side:5s} {c.t - t_go:6.2f} s  MISSED ({why}; seen {seen[i]}{'; ' + evidence if evidence else ''})"
        if verbose or i not in pairs:
            print(line)
    used = set(pairs.values())
    for j, st in enumerate(steps):
        if j not in used:
            print(f"      {st.side:5s} {st.t - t_go:6.2f} s  FALSE step")
    return dict(found=len(pairs), true=len(truth), seen=sum(seen), false=s.false_steps, misses=misses,
                found_seen=sum(1 for i in pairs if seen[i]),
                dt=[steps[j].t - truth[i].t for i, j in pairs.items()],
                L2=[steps[j].step_length - by_t[round(truth[i].t, 9)].step_length for i, j in pairs.items()
                    if i >= 2 and round(truth[i].t, 9) in by_t and np.isfinite(steps[j].step_length)],
                L=[v for v in s.step_length_rmse.values()])


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--only", default=None, help="layout (triangle | line)")
    ap.add_argument("--verbose", action="store_true")
    args = ap.parse_args(argv)
    cache: dict = {}
    total = dict(found=0, true=0, false=0, seen=0, found_seen=0)
    print(f"{'layout':8s} {'speed':6s} {'lidars':6s} {'found/true':>10s} {'seen':>4s} {'false':>5s} {'L rmse mm':>9s} {'L>=2 mm':>7s} {'dt ms':>5s}  misses")
    for layout, speed, sensors in SCENARIOS:
        if args.only and layout != args.only:
            continue
        rows = []
        for seed in args.seeds:
            print(f"   seed {seed}: {layout} {speed} {len(sensors)} LiDAR(s)")
            rows.append(scenario(layout, speed, sensors, seed, args.verbose, cache))
        found, true = sum(r["found"] for r in rows), sum(r["true"] for r in rows)
        false = sum(r["false"] for r in rows)
        seen, found_seen = sum(r["seen"] for r in rows), sum(r["found_seen"] for r in rows)
        L = 1e3 * float(np.sqrt(np.nanmean(np.square([x for r in rows for x in r["L"]]))))
        misses = [m for r in rows for m in r["misses"]]
        dt = 1e3 * float(np.sqrt(np.mean(np.square([x for r in rows for x in r["dt"]]))))
        L2 = 1e3 * float(np.sqrt(np.mean(np.square([x for r in rows for x in r["L2"]]))))
        print(f"{layout:8s} {speed:6s} {len(sensors):6d} {found:5d}/{true:<4d} {seen:4d} "
              f"{false:5d} {L:9.1f} {L2:7.1f} {dt:5.0f}  {', '.join(misses)}")
        for k in total:
            total[k] += locals()[k]
    print(f"total: {total['found']}/{total['true']} = {100 * total['found'] / max(total['true'], 1):.1f} %, "
          f"false steps {total['false']}; of the contacts whose leg is seen before and after: "
          f"{total['found_seen']}/{total['seen']}")


if __name__ == "__main__":
    main()
