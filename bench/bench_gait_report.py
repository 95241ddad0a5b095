"""Every report parameter against the simulator's walkway truth over the walker
family (lidar_driver.sim.gait_family), as gait validation studies report it:
per parameter bias, RMSE and ICC(2,1) (Shrout & Fleiss 1979) over the matched
stances of all members, and per member the phase-time RMSE; then the report's
render time in headless Chromium for a 10-minute session.

    python bench/bench_gait_report.py [--members sharp,plateau,...] [--speeds slow,normal,fast]
                                      [--layout triangle] [--seed 0] [--no-render]

Each member walks the layout's route, three LiDARs at the paper's noise; the
offline pipeline (gait_fusion.offline.pipeline.run) measures it; measured and
true stances are paired by FC time (report.validation, within 0.15 s).
Baseline in the same run: the same pairs with the phases of a fixed 60 / 40
stance / swing split and 10 % double supports of the measured cycle (what a
report without foot-off events could say).
Targets (issue 15): stance, swing, double-support time RMSE <= 30 ms, their % of
the cycle within 3 points; ICC(2,1) >= 0.95 step length, step time, stance time,
>= 0.9 double support; report render < 2 s for a 10-minute session.
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from gait_fusion.offline.pipeline import FusionConfig, run
from gait_fusion.report.agreement import agreement
from gait_fusion.report.statistics import PARAMETERS, parameter_columns
from gait_fusion.report.tables import session
from gait_fusion.report.validation import footfall_records, match
from gait_fusion.testing.evaluation import sim_setup
from lidar_driver.sim.raycast import simulate
from lidar_driver.sim.scene import preset
from lidar_driver.sim.truth import GroundTruth

MEMBERS = ("sharp", "plateau", "double", "shuffle", "asymmetric", "variable", "stop_mid", "pivot_turn",
           "stepping_turn")
KEYS = ("step_length", "stride_length", "step_width", "step_time", "stride_time", "cycle_time", "stance_time",
        "swing_time", "single_support", "initial_double_support", "terminal_double_support", "double_support",
        "stance_time_pct", "swing_time_pct", "single_support_pct", "double_support_pct")
TARGET_RMSE = {"stance_time": 0.030, "swing_time": 0.030, "initial_double_support": 0.030,
               "terminal_double_support": 0.030, "double_support": 0.030,
               "stance_time_pct": 3.0, "swing_time_pct": 3.0, "double_support_pct": 3.0}
TARGET_ICC = {"step_length": 0.95, "step_time": 0.95, "stance_time": 0.95, "double_support": 0.9}


def measure(member: str, speed: str, layout: str, seed: int) -> tuple[dict, dict, dict]:
    """(measured columns, true columns, counts) over the paired walking stances of one walk."""
    sc = preset(layout, "walk", speed, seed=seed, walker=member)
    shared, _ = sim_setup(sc)
    result = run(simulate(sc), shared, FusionConfig())
    truth = GroundTruth.from_scenario(sc).truth_in_reference()
    speeds = {(c.side, c.t): c.speed for c in result.contacts}
    est = session([{**s.as_dict(), "contact_speed": speeds.get((s.side, s.t), math.nan)} for s in result.steps])
    ref = session(footfall_records(truth.footfalls, truth.steps), est.t0)
    im, ir = match(est, ref)
    keep = ~est.table.turn[im] & ~ref.table.turn[ir] & (ref.table.bout[ir] >= 0)
    im, ir = im[keep], ir[keep]
    cm, cr = parameter_columns(est.table, est.phases), parameter_columns(ref.table, ref.phases)
    for k in ("foot_contact_t", "foot_off_t"):
        cm[k], cr[k] = est.table[k], ref.table[k]
    cycle = cm["cycle_time"]
    cm["baseline_stance_time"] = 0.6 * cycle
    cm["baseline_swing_time"] = 0.4 * cycle
    cm["baseline_double_support"] = 0.2 * cycle
    cm["baseline_stance_time_pct"] = np.full(len(cycle), 60.0)
    cm["baseline_double_support_pct"] = np.full(len(cycle), 20.0)
    walking = (ref.table.bout >= 0) & ~ref.table.turn
    counts = {"true": int(walking.sum()), "measured": len(est.table), "paired": len(im)}
    return ({k: v[im] for k, v in cm.items()}, {k: v[ir] for k, v in cr.items()}, counts)


def fmt(v: float, scale: float = 1.0, spec: str = "8.1f") -> str:
    return f"{v * scale:{spec}}" if math.isfinite(v) else f"{'-':>{spec.split('.')[0]}}"


def render_bench(seconds: float) -> tuple[float, float, int, float]:
    """(write s, Chromium load ms, contacts, a small report's load ms) of the report of an analytic session ``seconds`` long."""
    from gait_fusion.report.build import write_report
    from gait_fusion.testing.browser import view_page
    from gait_fusion.testing.walkway import AnalyticWalk

    walk = AnalyticWalk(strides=40, bouts=max(1, int(seconds // 48)), bout_gap=8.0, t0=1000.0,
                        turn_bouts=(1,))
    recs = walk.records()
    t = np.arange(recs[0]["t"] - 1.0, recs[-1]["t"] + 1.0, 0.01)
    legs = {side: (t, np.column_stack([np.interp(t, [r["t"] for r in recs if r["side"] == side],
                                                 [r["x"] for r in recs if r["side"] == side]),
                                       np.full(len(t), 0.0625 if side == "left" else -0.0625)]))
            for side in ("left", "right")}
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        page = write_report(Path(d), recs, t0=999.0, legs=legs, sensors={"lidar1": (0.0, 0.0, 0.0)})
        write_s = time.perf_counter() - t0
        small = write_report(Path(d) / "small", recs[:24], t0=999.0, sensors={"lidar1": (0.0, 0.0, 0.0)})
        view_page(small)     # warm the browser's caches: the timed load is the page's own cost
        base = view_page(small)
        view = view_page(page)
        if view.errors:
            raise RuntimeError(f"report page errors: {view.errors}")
    return write_s, view.load_ms, len(recs), base.load_ms


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--members", default=",".join(MEMBERS))
    ap.add_argument("--speeds", default="slow,normal,fast")
    ap.add_argument("--layout", default="triangle")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-render", action="store_true")
    args = ap.parse_args(argv)
    members, speeds = args.members.split(","), args.speeds.split(",")
    pooled_m: dict[str, list[np.ndarray]] = {}
    pooled_r: dict[str, list[np.ndarray]] = {}
    wall = time.perf_counter()
    print(f"walker family on {args.layout}, 3 LiDARs, paper noise, seed {args.seed}: {len(members)} members x "
          f"{len(speeds)} speeds")
    print(f"{'member':14s} {'speed':7s} {'true':>5s} {'meas':>5s} {'pair':>5s} {'FC ms':>7s} {'FO ms':>7s} "
          f"{'stance ms':>9s} {'swing ms':>8s} {'DS ms':>7s} {'step mm':>8s}")
    for member in members:
        for speed in speeds:
            try:
                cm, cr, n = measure(member, speed, args.layout, args.seed)
            except ValueError as exc:
                print(f"{member:14s} {speed:7s} skipped: {exc}")
                continue
            for k, v in cm.items():
                pooled_m.setdefault(k, []).append(v)
            for k, v in cr.items():
                pooled_r.setdefault(k, []).append(v)
            a = {k: agreement(cm[k], cr[k]) for k in ("foot_contact_t", "foot_off_t", "stance_time", "swing_time",
                                                      "double_support", "step_length")}
            print(f"{member:14s} {speed:7s} {n['true']:5d} {n['measured']:5d} {n['paired']:5d} "
                  f"{fmt(a['foot_contact_t'].rmse, 1e3, '7.1f')} {fmt(a['foot_off_t'].rmse, 1e3, '7.1f')} "
                  f"{fmt(a['stance_time'].rmse, 1e3, '9.1f')} {fmt(a['swing_time'].rmse, 1e3, '8.1f')} "
                  f"{fmt(a['double_support'].rmse, 1e3, '7.1f')} {fmt(a['step_length'].rmse, 1e3, '8.1f')}",
                  flush=True)
    if not pooled_m:
        print("no walk measured", file=sys.stderr)
        return 1
    m = {k: np.concatenate(v) for k, v in pooled_m.items()}
    r = {k: np.concatenate(v) for k, v in pooled_r.items()}
    print(f"\nall members pooled ({time.perf_counter() - wall:.0f} s): measured - true over the paired walking stances")
    print(f"{'parameter':30s} {'unit':>4s} {'n':>5s} {'bias':>9s} {'RMSE':>9s} {'ICC(2,1)':>9s}  target")
    failed = []
    for k in ("foot_contact_t", "foot_off_t", *KEYS):
        unit = PARAMETERS[k][0] if k in PARAMETERS else "s"
        a = agreement(m[k], r[k])
        scale, u = (1e3, "ms") if unit == "s" else (1e3, "mm") if unit == "m" else (1.0, unit)
        target = []
        if k in TARGET_RMSE:
            ok = a.rmse <= TARGET_RMSE[k]
            target.append(f"RMSE <= {TARGET_RMSE[k] * scale:g} {'ok' if ok else 'MISSED'}")
            failed += [] if ok else [k]
        if k in TARGET_ICC:
            ok = a.icc >= TARGET_ICC[k]
            target.append(f"ICC >= {TARGET_ICC[k]} {'ok' if ok else 'MISSED'}")
            failed += [] if ok else [k]
        icc = math.nan if k in ("foot_contact_t", "foot_off_t") else a.icc   # absolute times: no ICC
        print(f"{k:30s} {u:>4s} {a.n:5d} {fmt(a.bias, scale, '9.2f')} {fmt(a.rmse, scale, '9.2f')} "
              f"{fmt(icc, 1.0, '9.3f')}  {', '.join(target)}")
    print("\nbaseline (same pairs): fixed 60/40 stance/swing, 20 % double support of the measured cycle")
    for k in ("stance_time", "swing_time", "double_support", "stance_time_pct", "double_support_pct"):
        a = agreement(m[f"baseline_{k}"], r[k])
        scale = 1e3 if not k.endswith("pct") else 1.0
        print(f"{k:30s} {'ms' if scale > 1 else '%':>4s} {a.n:5d} {fmt(a.bias, scale, '9.2f')} "
              f"{fmt(a.rmse, scale, '9.2f')} {fmt(a.icc, 1.0, '9.3f')}")
    if not args.no_render:
        write_s, load_ms, steps, base_ms = render_bench(600.0)
        print(f"\nreport of a 10-minute analytic session ({steps} contacts): written in {write_s:.2f} s; "
              f"Chromium load to painted {load_ms:.0f} ms (baseline: a 24-contact report {base_ms:.0f} ms, "
              f"ratio {load_ms / base_ms:.2f}); target < 2000 ms {'ok' if load_ms < 2000 else 'MISSED'}")
    print(f"\ntargets missed: {', '.join(dict.fromkeys(failed)) if failed else 'none'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
