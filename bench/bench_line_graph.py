"""The line layout end to end: a simulated 20 m walk past three LiDARs on one
side (sim_record --layout line), replayed into the live graph
(gait_graph config/line.yaml --source replay:<rec>: three detectors, the
fusion, an outside subscriber), beside gait_offline on the same recording.
``--source sim``: the live graph runs the simulator node instead (the walk of
the config's sim_lidar section; the recording, of the same walk, serves
gait_offline only).

    python bench/bench_line_graph.py [--source replay|sim] [--speed normal] [--seed 0] [--rate 1]
                                     [--recording DIR]

Prints every true contact with the live and offline one paired to it (same
side, within a quarter step time; by position for the simulator node, whose
clock offset is unknown), the step-length errors, the walking
distance (first to last contact, live / offline / truth over the same
contacts) and the live run's wall time against the recording's duration (the
baseline of the same run: 1.0 = real time plus start-up).
"""
from __future__ import annotations

import argparse
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "test"), str(ROOT / "tools")]   # test/e2e_support imports tools/ modules

from e2e_support import finite, pair_by_position, pair_steps, run_live  # noqa: E402
from live_graph import ensure_domain, lib_exe  # noqa: E402

from gait_fusion.report.tables import step_records  # noqa: E402
from lidar_driver.sim.truth import GroundTruth  # noqa: E402

CONFIG = ROOT / "config" / "line.yaml"
MATCH_DT = 0.15


def record(out: Path, speed: str, seed: int) -> Path:
    subprocess.run([str(lib_exe("lidar_driver", "sim_record")), "--layout", "line", "--kind", "walk",
                    "--speed", speed, "--seed", str(seed), "-o", str(out), "--no-plot"], check=True)
    return out


def offline(rec: Path, out: Path) -> tuple[list[dict], float]:
    t0 = time.monotonic()
    subprocess.run([str(lib_exe("gait_fusion", "gait_offline")), str(rec), "--params", str(CONFIG),
                    "-o", str(out), "--quiet"], check=True)
    wall = time.monotonic() - t0
    return step_records(out / "steps.csv"), wall


def true_steps(truth: GroundTruth) -> list[dict]:
    by_t = {round(s["t"], 9): s for s in truth.steps}
    return [{**c, **by_t.get(round(c["t"], 9), {"step_length": math.nan})} for c in truth.contacts]


def distance(steps: list[dict]) -> float:
    """First to last contact along the line of progression: the sum of the step lengths after the first."""
    ordered = sorted(steps, key=lambda s: float(s["t"]))
    return float(sum(float(s["step_length"]) for s in ordered[1:] if finite(float(s["step_length"]))))


def paired(true: list[dict], found: list[dict], by_position: bool = False) -> dict[int, dict]:
    pairs = pair_by_position(true, found) if by_position else pair_steps(true, found, MATCH_DT)
    return {id(t): s for t, s in pairs}


def fmt(v: float, scale: float = 1.0, spec: str = "8.1f") -> str:
    return format(v * scale, spec) if finite(v) else " " * (int(spec.split(".")[0]) - 1) + "-"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--source", default="replay", choices=("replay", "sim"), help="the live graph's source")
    ap.add_argument("--speed", default="normal", choices=("slow", "normal", "fast"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rate", type=float, default=1.0, help="replay speed factor")
    ap.add_argument("--recording", type=Path, help="an existing line walk recording (truth.json beside it)")
    args = ap.parse_args(argv)
    ensure_domain()
    if args.source == "sim":
        sim = yaml.safe_load(CONFIG.read_text())["sim_lidar"]["ros__parameters"]
        args.speed, args.seed, args.recording = sim["speed"], int(sim["seed"]), None
    with tempfile.TemporaryDirectory(prefix="bench_line_") as tmp_name:
        tmp = Path(tmp_name)
        rec = args.recording or record(tmp / "line_walk", args.speed, args.seed)
        truth = GroundTruth.load(rec)
        duration = float(truth.scenario["duration"])
        source = f"replay:{rec}" if args.source == "replay" else "sim"
        live = run_live(CONFIG, source, ["--rate", str(args.rate)], tmp / "graph.log",
                        timeout=60.0 + 2 * duration / args.rate, source_ends=args.source == "replay")
        batch, batch_wall = offline(rec, tmp / "offline")
    true = true_steps(truth.truth_in_reference())
    live_of, batch_of = paired(true, live.steps, args.source == "sim"), paired(true, batch)
    print(f"line walk ({args.speed}, seed {args.seed}), live source {args.source}: {len(true)} true contacts, "
          f"ROS_DOMAIN_ID {os.environ['ROS_DOMAIN_ID']}")
    print(f"{'side':5} {'t true':>8} {'live dt ms':>10} {'off dt ms':>9} {'true step':>9} "
          f"{'live err mm':>11} {'off err mm':>10}")
    t_first = true[0]["t"]
    # the simulator node stamps on its own clock: its contact times are compared after one offset
    offset = statistics.median(float(live_of[id(t)]["t"]) - t["t"] for t in true if id(t) in live_of) \
        if args.source == "sim" and live_of else 0.0
    for t in true:
        lv, of = live_of.get(id(t)), batch_of.get(id(t))
        dt = [float(x["t"]) - t["t"] - off if x else math.nan for x, off in ((lv, offset), (of, 0.0))]
        err = [float(x["step_length"]) - t["step_length"] if x else math.nan for x in (lv, of)]
        print(f"{t['side']:5} {t['t'] - t_first:8.3f} {fmt(dt[0], 1e3, '10.1f')} {fmt(dt[1], 1e3, '9.1f')} "
              f"{fmt(t['step_length'], 1.0, '9.3f')} {fmt(err[0], 1e3, '11.1f')} {fmt(err[1], 1e3, '10.1f')}")
    for name, found, of in (("live", live.steps, live_of), ("offline", batch, batch_of)):
        errs = [float(of[id(t)]["step_length"]) - t["step_length"] for t in true
                if id(t) in of and finite(t["step_length"]) and finite(float(of[id(t)]["step_length"]))]
        rmse = math.sqrt(sum(e * e for e in errs) / len(errs)) if errs else math.nan
        seen = [t for t in true if id(t) in of]
        d_true = distance(seen)
        d_found = distance([of[id(t)] for t in seen])
        print(f"{name:8}: detected {len(of)} of {len(true)} true contacts, {len(found) - len(of)} false; "
              f"step-length RMSE {fmt(rmse, 1e3, '5.1f')} mm over {len(errs)}; walking distance "
              f"{d_found:.3f} m vs true {d_true:.3f} m over the same contacts: error {(d_found - d_true) * 1e3:+.1f} mm")
    print(f"true walking distance, first to last contact: {distance(true):.3f} m "
          f"(standing positions {truth.walking_distance:.3f} m apart)")
    print(f"live wall time {live.wall_s:.1f} s for {duration:.1f} s of recording at rate {args.rate}: "
          f"ratio {live.wall_s * args.rate / duration:.2f}; gait_offline {batch_wall:.1f} s "
          f"(ratio {batch_wall / duration:.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
