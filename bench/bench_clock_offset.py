"""Clock offset between hosts, measured by injection: a constant offset added to
every stamp of one sensor of the simulated triangle walk, through the offline
pipeline cores (gait_fusion.offline.pipeline: detection, combination, association,
smoothing, contacts, parameters), scored against the simulator truth
(gait_fusion.testing.evaluation).

    python bench/bench_clock_offset.py [--sensor lidar2] [--seeds 0 1 2] [--speed normal]
                                       [--offsets-ms 0 1 2 5 10 20 50 -10 -50]

Per offset: contact-time RMSE, step-length RMSE (both legs), trajectory RMSE,
observations dropped / relabelled by the association gate, and the ratio of
each to the 0-offset baseline measured in the same run.  A sensor whose stamps
are late by delta places each leg where it was delta earlier: error v*delta
(v up to ~3.5 m/s in swing, ~0 in stance).  The tolerable offset printed is
the largest measured offset whose step-length RMSE is within 1 mm of the
baseline (and every smaller offset too).
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from collections.abc import Sequence

import numpy as np

from gait_fusion.offline.pipeline import run
from gait_fusion.testing.evaluation import score, sim_setup
from lidar_driver.scan import Scan
from lidar_driver.sim.raycast import simulate
from lidar_driver.sim.scene import preset

TOLERANCE_M = 0.001
"""step-length RMSE growth taken as tolerable"""


def shift_sensor(scans: Sequence[Scan], sensor: str, offset: float) -> list[Scan]:
    """The scans with ``offset`` s added to every stamp of ``sensor`` (its host clock ahead)."""
    return [dataclasses.replace(s, stamp=s.stamp + offset) if s.frame_id == sensor else s for s in scans]


def measure(scans: list[Scan], sc, sensor: str, offset: float) -> dict[str, float]:
    shared, to_ref = sim_setup(sc)
    result = run(shift_sensor(scans, sensor, offset), shared)
    sc_ = score(result.steps, result.trajectories, sc.walker, to_ref)
    lengths = [v for v in sc_.step_length_rmse.values() if np.isfinite(v)]
    return {"contact_ms": 1e3 * sc_.contact_time_rmse,
            "step_mm": 1e3 * float(np.sqrt(np.mean(np.square(lengths)))) if lengths else np.nan,
            "traj_mm": 1e3 * float(np.mean(list(sc_.trajectory_rmse.values()))),
            "detected": sc_.detected, "true": sc_.true_contacts, "false": sc_.false_steps,
            "dropped": result.association.dropped, "relabelled": result.association.relabelled,
            "observations": len(result.observations)}


def mean_over(rows: list[dict[str, float]]) -> dict[str, float]:
    keys = rows[0].keys()
    return {k: float(np.nanmean([r[k] for r in rows])) if k.endswith(("_ms", "_mm")) else float(sum(r[k] for r in rows))
            for k in keys}


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sensor", default="lidar2")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--speed", default="normal")
    ap.add_argument("--offsets-ms", type=float, nargs="+", default=[0, 1, 2, 5, 10, 20, 50])
    a = ap.parse_args(argv)
    offsets = sorted(set([0.0] + list(a.offsets_ms)), key=lambda v: (abs(v), v))
    start = time.perf_counter()
    table: dict[float, list[dict[str, float]]] = {o: [] for o in offsets}
    for seed in a.seeds:
        sc = preset("triangle", "walk", a.speed, seed=seed)
        scans = list(simulate(sc))
        for o in offsets:
            table[o].append(measure(scans, sc, a.sensor, o * 1e-3))
    rows = {o: mean_over(v) for o, v in table.items()}
    base = rows[0.0]
    print(f"triangle walk ({a.speed}), {len(a.seeds)} seeds {a.seeds}, offset on every stamp of {a.sensor}; "
          f"RMSEs are means over seeds, counts are sums ({time.perf_counter() - start:.0f} s)")
    print(f"{'offset ms':>9} | {'contact RMSE ms':>15} | {'step length RMSE mm':>19} | {'trajectory RMSE mm':>18} | "
          f"{'gate dropped':>12} | {'relabelled':>10} | {'contacts found':>14} | {'false':>5}")
    for o, r in rows.items():
        print(f"{o:9g} | {r['contact_ms']:7.1f} ({r['contact_ms'] / base['contact_ms']:4.2f}x) | "
              f"{r['step_mm']:9.2f} ({r['step_mm'] - base['step_mm']:+6.2f}) | "
              f"{r['traj_mm']:8.2f} ({r['traj_mm'] / base['traj_mm']:5.2f}x) | "
              f"{r['dropped']:5.0f} ({r['dropped'] / max(r['observations'], 1) * 100:4.1f} %) | {r['relabelled']:10.0f} | "
              f"{r['detected']:6.0f} of {r['true']:4.0f} | {r['false']:5.0f}")
    ok = 0.0
    for o in sorted(o for o in rows if o >= 0):
        if rows[o]["step_mm"] - base["step_mm"] > TOLERANCE_M * 1e3:
            break
        ok = o
    print(f"tolerable offset (step-length RMSE within {TOLERANCE_M * 1e3:g} mm of the 0-offset baseline "
          f"{base['step_mm']:.2f} mm, at every smaller measured offset): {ok:g} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
