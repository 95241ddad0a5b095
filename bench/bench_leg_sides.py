"""Live leg detectors' sides and publication on the walker family, against the simulator's truth.

Per family member x layout x sensor, one LegDetector per sensor fed scan by scan
(as leg_detector_node does; shipped config/<layout>.yaml: walkway polygon, leg
radius, noise), everything it publishes on /<s>/legs/left|right (backfill
included) matched to the true shin centres:

* side %      of the published observations during walking bouts, the share on
              the topic of the true leg (anatomical left/right: a pivot turn swaps
              the shins' places, not their identity);
* pub walk / stand / turn %   of the truly visible legs (>= 3 of the sensor's
              rays hit that shin first in that scan: noise-free ray cast at the
              nominal bearings and sample times) the share published from that scan;
* RMSE        per-topic centre error in walking stance (FC to FO; the topic's
              true leg, so a side swap counts with its full error), mm; med = median;
* NEES        mean normalised estimation error squared of those stance centres
              under the published covariance (2 for an honest 2-D covariance; the
              issue's band 1-4), counted where the published leg is the true one
              (within MATCH), so a swap does not dominate it;
* det walk / stand / turn %   of the truly visible legs, the share with a detected
              centre (any label: the detection stage's ceiling on the published share);
* swaps       times a true leg's published topic changes between its consecutive
              observations (per sensor).

The baseline (today's code: ``--baseline REV``, default the commit named below)
runs in the same invocation on the same scans: its leg_detector package is
taken from git (``git archive``) into a temporary directory and run in a
subprocess with that package first on the path.

    python bench/bench_leg_sides.py                       # default matrix, baseline + current
    python bench/bench_leg_sides.py --members pivot_turn standing --layouts triangle
    python bench/bench_leg_sides.py --no-baseline
    python bench/bench_leg_sides.py --no-baseline --effects realistic [--effect mixed_pixels=0] [--bias unknown]

``--effects``: the sensors and shins of lidar_driver.sim.effects (noise levels, mixed
pixels, copied edge samples, range bias and scale, quantisation, elliptic shins); the
detectors measure the noise themselves (their default) and get each sensor's true
range bias as ``range_bias`` (what calibrate_bag estimates and writes), or none with
``--bias unknown``.
"""
from __future__ import annotations

import argparse
import os
import pickle
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BASELINE = "4691c51"
"""The commit whose leg_detector is the baseline (before the sides work)."""
MEMBERS = ("pivot_turn", "stepping_turn", "stop_mid", "standing", "asymmetric", "shuffle", "passes")
OPTIONS: dict[str, dict[str, object]] = {"passes": {"passes": 3}, "standing": {"duration": 6.0}}
MATCH = 0.05
"""m: a published centre farther than this from both true shins is clutter."""
MIN_HITS = 3
"""Rays that must hit a shin first for it to count as truly visible (the clustering's min_points)."""


# ---------------------------------------------------------------- simulation and truth
def simulate_case(member: str, layout: str, speed: str, seed: int, effects: str = "none",
                  switches: tuple[str, ...] = ()):
    """(scans, scenario) of one family member walking ``layout``'s route, paper noise or ``effects``."""
    from lidar_driver.sim.effects import parse_effects
    from lidar_driver.sim.raycast import simulate
    from lidar_driver.sim.scene import preset
    scen = preset(layout, "walk", speed, seed, walker=member, walker_options=OPTIONS.get(member))
    if effects != "none" or switches:
        scen = scen.with_effects(parse_effects(effects, list(switches)))
    return list(simulate(scen)), scen


def range_biases(scen) -> dict[str, float]:
    """Each sensor's true range bias (m; 0 without effects)."""
    return {s.name: (s.effects.range_bias if s.effects is not None else 0.0) for s in scen.sensors}


def visibility(scen, scans) -> np.ndarray:
    """(n_scans, 2) bool: left / right shin hit first by >= MIN_HITS rays of the scan (noise-free)."""
    from lidar_driver.sim.truth import visible_shins
    return np.array([visible_shins(scen, s, MIN_HITS) for s in scans], dtype=bool).reshape(-1, 2)


# ---------------------------------------------------------------- the detectors (runs in either interpreter)
def run_detectors(scans, layout: str, biases: dict[str, float] | None = None) -> dict:
    """Feed each sensor's LegDetector scan by scan (``biases``: each sensor's range_bias, m):
    its publications per scan and the per-scan times."""
    from leg_detector.detection.detector import DetectorConfig, LegDetector
    from leg_detector.detection.walkway import polygon_in_sensor_frame
    from leg_detector.shared.config import SharedConfig, load_yaml_params
    shared = SharedConfig.from_params(load_yaml_params([ROOT / "config" / f"{layout}.yaml"], "gait_fusion"))
    walkway = shared.walkway_polygon()
    biases = biases or {}
    dets = {s: LegDetector(DetectorConfig(sensor=s, leg_radius=shared.leg_radius, noise=shared.noise,
                                          polygon=polygon_in_sensor_frame(walkway, shared.pose_of(s)),
                                          range_bias=biases.get(s, 0.0)))
            for s in sorted({s.frame_id for s in scans})}
    pubs, seen, times = [], [], []
    seen_at: dict[tuple[str, float], int] = {}
    for k, s in enumerate(scans):
        t0 = time.perf_counter()
        found = dets[s.frame_id].detect(s)
        times.append(time.perf_counter() - t0)
        seen += [(k, s.frame_id, float(o.t), float(o.centre[0]), float(o.centre[1])) for o in found.observations]
        seen_at.update({(s.frame_id, float(o.t)): k for o in found.observations})
        for side, o in found.publications():      # a backfilled leg counts for the scan it was seen in
            pubs.append((seen_at.get((s.frame_id, float(o.t)), k), s.frame_id, side, float(o.t), float(o.centre[0]), float(o.centre[1]),
                         float(o.side_confidence), np.asarray(o.covariance, dtype=float).reshape(2, 2)))
    return {"pubs": pubs, "seen": seen, "times": times}


def _worker(path_in: str, path_out: str) -> None:
    with open(path_in, "rb") as f:
        scans, layout = pickle.load(f)
    with open(path_out, "wb") as f:
        pickle.dump(run_detectors(scans, layout), f)


def run_baseline(scans, layout: str, src: Path) -> dict:
    """run_detectors under the baseline's leg_detector package (a subprocess)."""
    with tempfile.TemporaryDirectory() as tmp:
        pin, pout = Path(tmp) / "in.pkl", Path(tmp) / "out.pkl"
        with open(pin, "wb") as f:
            pickle.dump((scans, layout), f)
        env = dict(os.environ, PYTHONPATH=f"{src}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
        subprocess.run([sys.executable, __file__, "--worker", str(pin), str(pout)], check=True, env=env)
        with open(pout, "rb") as f:
            return pickle.load(f)


def baseline_source(rev: str, into: Path) -> Path:
    """The leg_detector package of commit ``rev`` extracted under ``into``; the directory to put on the path."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "src/leg_detector/leg_detector"],
                             check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into / "src" / "leg_detector"


# ---------------------------------------------------------------- scoring
def score(scen, scans, visible: np.ndarray, result: dict) -> dict[str, dict[str, float]]:
    """Per sensor: side %, published % by activity, stance RMSE / median (mm), swaps."""
    walker = scen.walker
    spans = walker.spans()
    starts = np.array([sp.t_begin for sp in spans])

    def activity(t: np.ndarray) -> np.ndarray:
        i = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(spans) - 1)
        return np.array([spans[j].label for j in i])

    stance = {side: [(f.fc_t, f.fo_t) for f in walker.footfalls()
                     if f.side == side and f.bout >= 0 and not f.turn and np.isfinite(f.fc_t) and np.isfinite(f.fo_t)]
              for side in ("left", "right")}
    mid = np.array([s.stamp + 0.5 * s.size * s.time_increment for s in scans])
    act = activity(mid)
    sensors = sorted({s.frame_id for s in scans})
    pubs = result["pubs"]
    out: dict[str, dict[str, float]] = {}
    for name in sensors:
        sensor = scen.sensor(name)
        c, s_ = np.cos(sensor.yaw), np.sin(sensor.yaw)
        mine = [p for p in pubs if p[1] == name]
        published = np.zeros((len(scans), 2), dtype=bool)
        correct = walking = 0
        errors: list[float] = []
        nees: list[float] = []
        last_topic: dict[int, str] = {}
        swaps = 0
        if mine:
            t = np.array([p[3] for p in mine])
            local = np.array([[p[4], p[5]] for p in mine])
            world = local @ np.array([[c, s_], [-s_, c]]) + [sensor.x, sensor.y]
            pos = walker.positions(t)
            d = np.stack([np.hypot(*(world - pos[side]).T) for side in ("left", "right")], axis=1)
            leg = np.argmin(d, axis=1)
            near = d[np.arange(len(t)), leg] < MATCH
            pact = activity(t)
            for i, p in enumerate(mine):
                topic = 0 if p[2] == "left" else 1
                if near[i]:
                    published[p[0], leg[i]] = True
                    if pact[i] == "walk":
                        walking += 1
                        correct += int(topic == leg[i])
                    prev = last_topic.get(int(leg[i]))
                    swaps += int(prev is not None and prev != p[2])
                    last_topic[int(leg[i])] = p[2]
                side = ("left", "right")[topic]
                if pact[i] == "walk" and any(a <= p[3] <= b for a, b in stance[side]):
                    errors.append(float(d[i, topic]))
                    if near[i] and leg[i] == topic:
                        e_world = world[i] - pos[side][i]
                        e = np.array([c * e_world[0] + s_ * e_world[1], -s_ * e_world[0] + c * e_world[1]])
                        nees.append(float(e @ np.linalg.solve(p[7], e)))
        detected = np.zeros((len(scans), 2), dtype=bool)
        found = [p for p in result["seen"] if p[1] == name]
        if found:
            local = np.array([[p[3], p[4]] for p in found])
            world = local @ np.array([[c, s_], [-s_, c]]) + [sensor.x, sensor.y]
            pos = walker.positions(np.array([p[2] for p in found]))
            d = np.stack([np.hypot(*(world - pos[side]).T) for side in ("left", "right")], axis=1)
            k_of = np.array([p[0] for p in found])
            for j in range(2):
                detected[k_of[d[:, j] < MATCH], j] = True
        rows = np.array([s.frame_id == name for s in scans])
        fig = {"side": 100.0 * correct / walking if walking else float("nan"), "swaps": float(swaps),
               "rmse": 1000.0 * float(np.sqrt(np.mean(np.square(errors)))) if errors else float("nan"),
               "med": 1000.0 * float(np.median(errors)) if errors else float("nan"),
               "nees": float(np.mean(nees)) if nees else float("nan")}
        for label in ("walk", "stand", "turn"):
            sel = rows & (act == label)
            vis = visible[sel]
            fig[label] = 100.0 * float(published[sel][vis].sum()) / vis.sum() if vis.sum() else float("nan")
            fig["det " + label] = 100.0 * float(detected[sel][vis].sum()) / vis.sum() if vis.sum() else float("nan")
        out[name] = fig
    return out


COLUMNS = ("side", "walk", "stand", "turn", "det walk", "det stand", "det turn", "rmse", "med", "nees", "swaps")
HEAD = "side %  pub walk  stand  turn  det walk stand  turn  RMSE mm  med mm   NEES  swaps"


def _fmt(f: dict[str, float]) -> str:
    return (f"{f['side']:6.2f}  {f['walk']:8.1f}  {f['stand']:5.1f}  {f['turn']:4.1f}  {f['det walk']:8.1f}  {f['det stand']:5.1f}  {f['det turn']:4.1f}  {f['rmse']:7.1f}  "
            f"{f['med']:6.1f}  {f['nees']:5.2f}  {f['swaps']:5.0f}")


def main() -> None:
    """Print the matrix: per case and sensor, baseline and current figures; the totals; scan times."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--members", nargs="+", default=list(MEMBERS))
    ap.add_argument("--layouts", nargs="+", default=["triangle", "line"])
    ap.add_argument("--speed", default="normal")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--baseline", default=BASELINE, help="commit of the baseline leg_detector")
    ap.add_argument("--no-baseline", action="store_true")
    ap.add_argument("--effects", default="none", help="sensor effects preset (lidar_driver.sim.effects), e.g. realistic")
    ap.add_argument("--effect", action="append", default=[], help="NAME=VALUE on top of the preset")
    ap.add_argument("--bias", choices=("given", "unknown"), default="given",
                    help="with effects: each detector gets its sensor's true range bias, or none")
    ap.add_argument("--worker", nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        _worker(*args.worker)
        return
    variants = ["current"] if args.no_baseline else ["baseline", "current"]
    totals: dict[str, list[dict[str, float]]] = {v: [] for v in variants}
    times: dict[str, list[float]] = {v: [] for v in variants}
    with tempfile.TemporaryDirectory() as tmp:
        src = None if args.no_baseline else baseline_source(args.baseline, Path(tmp))
        print(f"{'case':34s} {'sensor':7s} {'variant':9s} {HEAD}")
        for layout in args.layouts:
            for member in args.members:
                scans, scen = simulate_case(member, layout, args.speed, args.seed, args.effects, tuple(args.effect))
                visible = visibility(scen, scans)
                biases = range_biases(scen) if args.bias == "given" else None
                for v in variants:
                    result = run_baseline(scans, layout, src) if v == "baseline" else run_detectors(scans, layout, biases)
                    times[v] += result["times"]
                    for name, fig in score(scen, scans, visible, result).items():
                        totals[v].append(fig)
                        print(f"{layout + ' ' + member:34s} {name:7s} {v:9s} {_fmt(fig)}", flush=True)
    print()
    warnings.simplefilter("ignore", RuntimeWarning)      # an all-NaN column (no turn in these cases) stays NaN
    for v in variants:
        worst = {k: (np.nanmin if k in ("side", "walk", "stand", "turn", "det walk", "det stand", "det turn") else np.nanmax)([f[k] for f in totals[v]])
                 for k in COLUMNS}
        mean = {k: float(np.nanmean([f[k] for f in totals[v]])) for k in COLUMNS}
        print(f"{'worst over cases x sensors':34s} {'':7s} {v:9s} {_fmt(worst)}")
        print(f"{'mean over cases x sensors':34s} {'':7s} {v:9s} {_fmt(mean)}")
    for v in variants:
        t = np.array(times[v]) * 1000.0
        print(f"{v}: LegDetector.detect per scan median {np.median(t):.2f} ms, p95 {np.percentile(t, 95):.2f} ms "
              f"({len(t)} scans; for the live budget use bench_leg_detector.py --live)")


if __name__ == "__main__":
    main()
