#!/usr/bin/env python3
"""Live = batch at the event level, across the walker family and replay rates.

    python bench/bench_live_rates.py [--members sharp plateau ...] [--speeds normal]
        [--rates 1 5 10] [--layout triangle] [--effects paper]

For each member and speed: ``sim_record`` writes the recording (seed 0),
``gait_offline`` gives the batch steps, and ``gait_graph --source
replay:<recording> --rate R`` runs the live graph over real DDS (a fresh
ROS_DOMAIN_ID, localhost discovery; rates above 1 on the replay's /clock with
``use_sim_time``, as a user replaying faster would), its /gait/parameters taken
by an outside subscriber.  Per run: the contacts paired with the batch's (same
side, foot contact within PAIRING), those only live and only batch, and over the
pairs the largest difference of foot contact, foot off and contact time (ms),
step length and footprint (mm).  The issue's target: the same events, within
2 ms and 1 mm.  The first row of each recording is its 1x run, the baseline of
the faster ones in the same invocation.
"""
from __future__ import annotations

import argparse
import contextlib
import io
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "test"), str(ROOT / "tools")]   # test/e2e_support imports tools/ modules
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

from e2e_support import fresh_domain, layout_config, run_live  # noqa: E402

PAIRING = 0.15
"""s: contacts further apart than this are not the same contact"""
SIM_RECORD = ROOT / "install" / "lidar_driver" / "lib" / "lidar_driver" / "sim_record"
MEMBERS = ("sharp", "plateau", "double", "asymmetric", "stop_mid", "stepping_turn")


def event_time(step: dict) -> float:
    """A step's foot contact time, its contact time where it has none."""
    fc = float(step.get("foot_contact_t", math.nan))
    return fc if math.isfinite(fc) else float(step["t"])


def pair(batch: list[dict], live: list[dict]) -> list[tuple[dict, dict]]:
    """One-to-one pairs (same side, foot contacts within PAIRING), nearest first."""
    cands = sorted((abs(event_time(b) - event_time(v)), i, j) for i, b in enumerate(batch)
                   for j, v in enumerate(live) if b["side"] == v["side"])
    used_b: set[int] = set()
    used_l: set[int] = set()
    out = []
    for d, i, j in cands:
        if d <= PAIRING and i not in used_b and j not in used_l:
            used_b.add(i)
            used_l.add(j)
            out.append((batch[i], live[j]))
    return out


def largest(pairs: list[tuple[dict, dict]], key: str, scale: float) -> float:
    """Largest |live - batch| of ``key`` over the pairs where both are defined (scaled)."""
    diffs = [abs(float(v[key]) - float(b[key])) for b, v in pairs
             if math.isfinite(float(b.get(key, math.nan))) and math.isfinite(float(v.get(key, math.nan)))]
    return scale * max(diffs) if diffs else math.nan


def footprint_gap(pairs: list[tuple[dict, dict]]) -> float:
    """Largest footprint distance live - batch (mm)."""
    gaps = [math.hypot(float(v["foot_x"]) - float(b["foot_x"]), float(v["foot_y"]) - float(b["foot_y"]))
            for b, v in pairs]
    gaps = [g for g in gaps if math.isfinite(g)]
    return 1e3 * max(gaps) if gaps else math.nan


def batch_steps(recording: Path, config: Path, out: Path) -> list[dict]:
    """gait_offline's steps of the recording (steps.csv rows)."""
    from gait_fusion.offline.gait_offline import main as gait_offline
    from gait_fusion.report.tables import step_records
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()) as err:
        code = gait_offline([str(recording), "--params", str(config), "-o", str(out), "--quiet"])
    if code != 0:
        raise RuntimeError(f"gait_offline failed on {recording}: {err.getvalue()}")
    return step_records(out / "steps.csv")


def fmt(v: float) -> str:
    return "-" if math.isnan(v) else f"{v:.3f}"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--members", nargs="+", default=list(MEMBERS))
    p.add_argument("--speeds", nargs="+", default=["normal"], choices=("slow", "normal", "fast"))
    p.add_argument("--rates", nargs="+", type=float, default=[1.0, 5.0, 10.0])
    p.add_argument("--layout", default="triangle", choices=("triangle", "line"))
    p.add_argument("--effects", default="paper")
    p.add_argument("--timeout", type=float, default=240.0, help="s: the longest one live run may take")
    args = p.parse_args(argv)
    os.environ["ROS_DOMAIN_ID"] = str(fresh_domain())
    tmp = Path(tempfile.mkdtemp(prefix="live_rates_"))
    configs = {sim: layout_config(args.layout, tmp / f"{args.layout}_sim_time_{sim}.yaml", sim) for sim in (True, False)}
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    print(f"bench_live_rates: {args.layout}, effects {args.effects}, seed 0, HEAD {head.stdout.strip()}, "
          f"load {os.getloadavg()[0]:.1f}\n")
    print("| walker | speed | rate | batch | paired | only live / only batch | max dFC ms | max dFO ms "
          "| max dt ms | max d step length mm | max d footprint mm | wall s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    worst = {"pairs": 0, "unpaired": 0, "fc": 0.0, "fo": 0.0, "len": 0.0, "foot": 0.0}
    for member in args.members:
        for speed in args.speeds:
            rec = tmp / f"{member}_{speed}"
            subprocess.run([str(SIM_RECORD), "--layout", args.layout, "--speed", speed, "--walker", member,
                            "--effects", args.effects, "--no-plot", "-o", str(rec)], check=True,
                           capture_output=True)
            batch = batch_steps(rec, configs[False], tmp / f"{member}_{speed}_offline")
            for rate in args.rates:
                t0 = time.monotonic()
                run = run_live(configs[rate > 1], f"replay:{rec}", ["--rate", f"{rate:g}"],
                               tmp / f"{member}_{speed}_{rate:g}.log", timeout=args.timeout)
                live = run.steps
                pairs = pair(batch, live)
                row = {"fc": largest(pairs, "foot_contact_t", 1e3), "fo": largest(pairs, "foot_off_t", 1e3),
                       "t": largest(pairs, "t", 1e3), "len": largest(pairs, "step_length", 1e3),
                       "foot": footprint_gap(pairs)}
                only_live, only_batch = len(live) - len(pairs), len(batch) - len(pairs)
                print(f"| {member} | {speed} | {rate:g}x | {len(batch)} | {len(pairs)} | {only_live} / {only_batch} "
                      f"| {fmt(row['fc'])} | {fmt(row['fo'])} | {fmt(row['t'])} | {fmt(row['len'])} "
                      f"| {fmt(row['foot'])} | {time.monotonic() - t0:.0f} |", flush=True)
                worst["pairs"] += len(pairs)
                worst["unpaired"] += only_live + only_batch
                for k in ("fc", "fo", "len", "foot"):
                    if math.isfinite(row[k]):
                        worst[k] = max(worst[k], row[k])
    print(f"\nall runs: {worst['pairs']} pairs, {worst['unpaired']} unpaired; largest dFC {worst['fc']:.3f} ms, "
          f"dFO {worst['fo']:.3f} ms, d step length {worst['len']:.3f} mm, d footprint {worst['foot']:.3f} mm "
          f"(target: 2 ms, 1 mm); logs in {tmp}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
