"""The live graph's steps at several replay rates of the shipped recording,
against the first rate's run: does the live result depend on message timing?

    python tools/compare_replay_rates.py [RATE ...] [--fusion NAME=VALUE ...] [--recording DIR]
                                                                            (default: 1 5 10 1)

Each rate runs ``gait_graph --source replay:<recording>`` (default the shipped
walk; e.g. a walker-family recording from ``sim_record --walker``, triangle
layout) over real DDS (a
fresh ROS_DOMAIN_ID, localhost discovery); rates above 1 run on simulated time
(``use_sim_time``, the replay's /clock), as a user replaying faster would.
Prints per run the steps and the fusion's count of legs that arrived after
their window (the detector's backfill, ``after_window_<s>``), then per later
run the differences of the paired contacts (ms) and step lengths (mm) against
the first run.  The same rate twice shows the run-to-run spread of DDS timing.
``--fusion event_lag=0.1`` sets a gait_fusion_node parameter in every run.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "test"), str(ROOT / "tools")]   # test/e2e_support imports tools/ modules
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

from e2e_support import SHIPPED, fresh_domain, pair_steps, run_live, triangle_config  # noqa: E402

PAIRING = 0.15
"""s: contacts of two runs further apart than this are not the same contact"""


def fusion_setting(text: str) -> tuple[str, object]:
    """NAME=VALUE (the value read as YAML: 0.1, true, [1, 2])."""
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    return name, yaml.safe_load(value)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("rates", nargs="*", type=float, default=[1.0, 5.0, 10.0, 1.0])
    p.add_argument("--fusion", action="append", type=fusion_setting, default=[], metavar="NAME=VALUE",
                   help="a gait_fusion_node parameter for every run (repeatable)")
    p.add_argument("--recording", type=Path, default=SHIPPED,
                   help="recording directory to replay (triangle layout; default: the shipped walk)")
    p.add_argument("--timeout", type=float, default=90.0, help="s: the longest one run may take")
    args = p.parse_args(argv)
    if not args.recording.is_dir():
        p.error(f"--recording {args.recording}: not a recording directory")
    os.environ["ROS_DOMAIN_ID"] = str(fresh_domain())
    tmp = Path(tempfile.mkdtemp(prefix="rates_"))
    fusion = dict(args.fusion)
    configs = {sim: triangle_config(tmp / f"sim_time_{sim}.yaml", sim, fusion) for sim in (True, False)}
    runs = []
    for i, rate in enumerate(args.rates):
        run = run_live(configs[rate > 1], f"replay:{args.recording}", ["--rate", f"{rate:g}"],
                       tmp / f"graph_{i}.log", timeout=args.timeout)
        late = [line[line.find("after their"):] for line in run.graph_log.splitlines() if "after their" in line]
        print(f"run {i} at {rate:g}x: {len(run.steps)} steps; {'; '.join(late) or 'no end-of-data line'}", flush=True)
        runs.append(run.steps)
    for i in range(1, len(runs)):
        pairs = pair_steps(runs[0], runs[i], PAIRING)
        dt = [(b["t"] - a["t"]) * 1e3 for a, b in pairs]
        dl = [(b["step_length"] - a["step_length"]) * 1e3 for a, b in pairs
              if a["step_length"] == a["step_length"] and b["step_length"] == b["step_length"]]
        worst_t = max((abs(d) for d in dt), default=float("nan"))
        worst_l = max((abs(d) for d in dl), default=float("nan"))
        print(f"run {i} ({args.rates[i]:g}x) vs run 0 ({args.rates[0]:g}x): {len(pairs)} of "
              f"{len(runs[0])}/{len(runs[i])} contacts paired; max |dt| {worst_t:.3f} ms, "
              f"max |d step length| {worst_l:.3f} mm")
    print(f"logs: {tmp}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
