#!/usr/bin/env python3
"""Accuracy matrix of the gait events on the walker family (issue 13 item 6): every walker
(lidar_driver.sim.gait_family.MEMBERS, and the classic walker as the baseline of the project's own
simulator) x 3 speeds x triangle and line x 3 LiDARs and lidar1 alone, through the offline pipeline
(gait_fusion.offline.pipeline.run, as gait_offline), scored against the walkway truth
(gait_fusion.testing.evaluation.score_events):

* found: true walking stances with an estimated contact / true walking stances;
* false: estimated contacts matching no true stance, inside walking bouts (in) and outside (out);
* step: step length RMSE against the footprints (heel to heel), mm;
* FC, FO: time RMSE of the estimate's foot_contact_t (else its contact time) and foot_off_t, ms, and
  (summary) the share within 25 ms of the truth (an RMSE squares a few outliers);
* dist: walking distance error over the found stances (estimate minus footprints), mm;
* live: live (LiveFusion fed in data order) vs batch contacts, paired / live-only / batch-only and
  the largest FC time (ms), step length (mm), FO time (ms; inf: one has none), pairs whose bout or turn
  label differ, and the largest unseen_time (ms) difference (3 LiDARs, the layouts
  of ``--live-layouts``: triangle by default, the cheap rows);
* used steps: the step RMSE over the found stances whose step enters the walking statistics
  (gait_fusion.core.validity), with their share.

    python bench/bench_gait_events.py [--quick] [--effects realistic [--effect mixed_pixels=0]] [--workers 2] [--outliers 50]

``--quick``: four members at normal speed, triangle, both LiDAR counts.  The walks are the
layouts' single passes (triangle 5 m, line 20 m; turn members walk back; ``passes`` walks 3
passes on the triangle and 2 on the line).
"""
from __future__ import annotations

import argparse
import math
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
THREE = ("lidar1", "lidar2", "lidar3")
REACH_MARGIN = 0.5
"""A stance counts when its footprint lies within range_max - this of a used sensor (m)."""
SPEED_NAMES = ("slow", "normal", "fast")


def shared_config(layout: str, sensors: tuple[str, ...], effects: str, switches: tuple[str, ...] = ()):
    """The layout's shipped configuration (config/<layout>.yaml), restricted to ``sensors``, with
    the effects' noise model (gait_fusion.testing.evaluation.shipped_config)."""
    from gait_fusion.testing.evaluation import shipped_config
    from lidar_driver.sim.effects import parse_effects

    return shipped_config(ROOT / "config" / f"{layout}.yaml", sensors, parse_effects(effects, list(switches)))


def live_steps(scans: list, shared, cfg) -> list:
    """Steps the live core releases when fed the same legs in data order, one update per hop."""
    from gait_fusion.live.sliding_window import LiveFusion, WindowConfig
    from gait_fusion.offline.pipeline import detect_all, detectors_for

    obs, _, _ = detect_all(scans, detectors_for(shared))
    obs.sort(key=lambda o: o.t)
    win = WindowConfig()
    live = LiveFusion(win, cfg.smoother, cfg.association, cfg.steps)
    live.set_poses({s: shared.pose_of(s) for s in shared.sensors})
    steps, next_update = [], (obs[0].t if obs else 0.0) + win.hop
    for o in obs:
        live.add(o)
        if o.t >= next_update:
            next_update += win.hop
            u = live.update()
            if u is not None:
                steps += u.steps
    u = live.update(final=True)
    if u is not None:
        steps += u.steps
    return steps + live.flush()


def run_case(member: str, speed: str, layout: str, effects: str, seed: int, with_live: bool,
             switches: tuple[str, ...] = ()) -> list[dict]:
    """One simulated recording, scored with three LiDARs and with lidar1 alone."""
    from gait_fusion.offline.pipeline import FusionConfig, run
    from gait_fusion.testing.evaluation import (
        compare_events,
        contact_view,
        score_events,
        sim_setup,
        true_stances,
        within_reach,
    )
    from lidar_driver.sim.effects import parse_effects
    from lidar_driver.sim.raycast import simulate
    from lidar_driver.sim.scene import preset
    from lidar_driver.sim.truth import walker_events

    options: dict[str, object] = {"passes": 3 if layout == "triangle" else 2} if member == "passes" else {}
    if member == "standing":
        options = {"duration": 8.0}
    t_start = time.perf_counter()
    scen = preset(layout, "walk", speed, seed=seed, walker=member, walker_options=options)
    if effects != "none" or switches:
        scen = scen.with_effects(parse_effects(effects, list(switches)))
    scans = list(simulate(scen))
    t_sim = time.perf_counter() - t_start
    _, world_to_ref = sim_setup(scen)
    falls, spans = walker_events(scen.walker)
    stances = true_stances(falls, world_to_ref, "min_speed_t" if member == "classic" else "fc_t")
    spans_ref = spans   # times only
    rows = []
    cfg = FusionConfig()
    for sensors in (THREE, ("lidar1",)):
        shared = shared_config(layout, sensors, effects, switches)
        mine = [s for s in scans if s.frame_id in sensors]
        used = [scen.sensor(n) for n in sensors]
        # stances counted: footprint within reach of a used sensor (range_max less a shin's margin)
        reach = min(s.range_max for s in used) - REACH_MARGIN
        counted = within_reach(stances, world_to_ref.apply(np.array([[s.x, s.y] for s in used])), reach)
        t0 = time.perf_counter()
        result = run(mine, shared, cfg)
        t_run = time.perf_counter() - t0
        sc = score_events(result.steps, counted, spans_ref)
        former = score_events(contact_view(result.steps), counted, spans_ref)
        row = dict(member=member, speed=speed, layout=layout, lidars=len(sensors), score=sc, former=former,
                   data_s=scen.duration, sim_s=t_sim, run_s=t_run, live=None,
                   step_errors=step_errors(result.steps, counted))
        if with_live and len(sensors) == 3:
            row["live"] = compare_events(live_steps(mine, shared, cfg), result.steps)
        rows.append(row)
    return rows


EDGE_STANCES = 2
"""Walking stances at each end of a bout counted as gait initiation / termination (not steady state)."""


def step_errors(steps: list, stances: list) -> list[tuple[float, float, str, bool, float, float, bool]]:
    """(step length error, true step length, side, steady, FC error, FO error, used) of each found
    walking stance (m, s; NaN where undefined), the pairing of score_events
    (gait_fusion.testing.evaluation.match_stances); ``steady``: not one of the first or last
    EDGE_STANCES walking stances of its bout (gait initiation and termination); ``used``: the
    step enters the walking statistics (gait_fusion.report.statistics.walking_steps)."""
    from gait_fusion.core.validity import step_problems
    from gait_fusion.report.statistics import walking_steps
    from gait_fusion.report.steptable import step_table
    from gait_fusion.testing.evaluation import match_stances
    table = step_table(steps)   # time order, as steps
    used = walking_steps(table, step_problems(table.columns))
    bouts: dict[int, list[int]] = {}
    for j, s in enumerate(stances):
        if s.walking:
            bouts.setdefault(s.bout, []).append(j)
    order = {j: (pos, len(same)) for same in bouts.values() for pos, j in enumerate(same)}
    out = []
    for i, j in match_stances(steps, stances, 0.1).items():
        if not stances[j].walking:
            continue
        st, truth = steps[i], stances[j]
        pos, n = order[j]
        out.append((st.step_length - truth.step_length, truth.step_length, st.side,
                    EDGE_STANCES <= pos < n - EDGE_STANCES, st.foot_contact_t - truth.fc_t,
                    st.foot_off_t - truth.fo_t, bool(used[i])))
    return out


def outliers(rows: list[dict], limit: float) -> list[str]:
    """Per layout and LiDAR count (family only): steps whose length is off by more than ``limit``
    (m), each with its row, and the RMSE without them."""
    out = []
    for layout in ("triangle", "line"):
        for n in (3, 1):
            sel = [r for r in rows if r["layout"] == layout and r["lidars"] == n and r["member"] != "classic"]
            errs = [(e, r) for r in sel for e in r["step_errors"] if math.isfinite(e[0])]
            if not errs:
                continue
            big = [(e, r) for e, r in errs if abs(e[0]) > limit]
            rest = np.array([e[0] for e, _ in errs if abs(e[0]) <= limit])
            out.append(f"{layout} {n}: {len(big)} of {len(errs)} steps off by more than {limit * 1e3:.0f} mm; "
                       f"RMSE without them {np.sqrt(np.mean(rest ** 2)) * 1e3:.1f} mm")
            out += [f"    {r['member']} {r['speed']} {e[2]}: {e[0] * 1e3:+.0f} mm (true {e[1] * 1e3:.0f} mm)"
                    for e, r in big]
    return out


def fmt(v: float, scale: float = 1.0, digits: int = 0) -> str:
    return "-" if not math.isfinite(v) else f"{v * scale:.{digits}f}"


def table(rows: list[dict]) -> list[str]:
    """The matrix as Markdown lines."""
    head = ("| walker | speed | layout | LiDARs | found | false in / out | step RMSE mm | FC RMSE ms | "
            "FO RMSE ms | dist err mm | contact t, x, y only: found, FC ms, dist mm | live vs batch |")
    out = [head, "|" + "---|" * 12]
    for r in rows:
        s = r["score"]
        live = r["live"]
        live_txt = "-" if live is None else (f"{live.paired} ({live.only_first}/{live.only_second}) "
                                             f"{fmt(live.max_dt, 1e3)} ms {fmt(live.max_step_length, 1e3)} mm, "
                                             f"FO {'inf' if live.max_fo_dt == math.inf else fmt(live.max_fo_dt, 1e3)} ms, labels {live.labels_differ}, "
                                             f"unseen {fmt(live.max_unseen_time, 1e3)} ms")
        found = f"{s.found}/{s.true_stances}" if s.true_stances else "0/0"
        out.append(f"| {r['member']} | {r['speed']} | {r['layout']} | {r['lidars']} | {found} | "
                   f"{s.false_in_bouts} / {s.false_outside} | {fmt(s.step_length_rmse, 1e3, 1)} | "
                   f"{fmt(s.fc_rmse, 1e3)} | {fmt(s.fo_rmse, 1e3)} | {fmt(s.distance_error, 1e3)} | "
                   f"{r['former'].found}, {fmt(r['former'].fc_rmse, 1e3)}, {fmt(r['former'].distance_error, 1e3)} | "
                   f"{live_txt} |")
    return out


def pooled_of(scores: list, attr: str, count: str | None = None) -> str:
    """RMSE pooled over rows (each row's RMSE weighted by its count: found stances by default), mm or ms."""
    num = sum((getattr(s, attr) ** 2) * (getattr(s, count) if count else s.found) for s in scores
              if math.isfinite(getattr(s, attr)))
    den = sum((getattr(s, count) if count else s.found) for s in scores if math.isfinite(getattr(s, attr)))
    return fmt(math.sqrt(num / den), 1e3, 1) if den else "-"


def share(scores: list, attr: str, count: str) -> str:
    """A share pooled over rows (each row's weighted by its count), percent."""
    num = sum(getattr(s, attr) * getattr(s, count) for s in scores if math.isfinite(getattr(s, attr)))
    den = sum(getattr(s, count) for s in scores if math.isfinite(getattr(s, attr)))
    return f"{100.0 * num / den:.0f} %" if den else "-"


def by_phase(rows: list[dict], column: int = 0, digits: int = 1) -> str:
    """RMSE (mm or ms) of one step_errors column over the steady-state stances and over the
    initiation / termination ones, with their counts."""
    cells = []
    for steady in (True, False):
        e = np.array([x[column] for r in rows for x in r["step_errors"] if x[3] == steady and math.isfinite(x[column])])
        cells.append(f"{np.sqrt(np.mean(e ** 2)) * 1e3:.{digits}f} ({len(e)})" if len(e) else "- (0)")
    return " / ".join(cells)


def used_steps(rows: list[dict]) -> str:
    """Step length RMSE (mm) over the found stances whose step the software uses in its walking
    statistics, and their share of the found stances with a step length."""
    e = [x for r in rows for x in r["step_errors"] if math.isfinite(x[0])]
    kept = np.array([x[0] for x in e if x[6]])
    if not len(kept):
        return "- (0 %)"
    return f"{np.sqrt(np.mean(kept ** 2)) * 1e3:.1f} ({100.0 * len(kept) / len(e):.0f} %)"


def summary(rows: list[dict]) -> list[str]:
    """Per layout and LiDAR count: the family (without the classic baseline) pooled, and the baseline."""
    out = ["| set | layout | LiDARs | found | false in / out (total) | step RMSE mm (worst row) | "
           "step RMSE mm of the used steps (share used) | "
           "step RMSE mm: steady / initiation + termination (steps) | FC, FO RMSE ms: steady / ends | "
           "FC RMSE ms (worst) | FO RMSE ms (worst) | FC / FO within 25 ms | dist err mm, worst abs | "
           "contact t only: FC RMSE ms, dist err mm, worst abs |", "|" + "---|" * 14]
    for baseline in (True, False):
        for layout in ("triangle", "line"):
            for n in (3, 1):
                sel = [r for r in rows if r["layout"] == layout and r["lidars"] == n
                       and (r["member"] == "classic") == baseline]
                if not sel:
                    continue
                sc = [r["score"] for r in sel]
                found, true = sum(s.found for s in sc), sum(s.true_stances for s in sc)

                def worst(values: list[float], scale: float = 1e3) -> str:
                    vals = [abs(v) for v in values if math.isfinite(v)]
                    return fmt(max(vals), scale) if vals else "-"

                def pooled(attr: str, count: str | None = None) -> str:
                    return pooled_of(sc, attr, count)
                out.append(f"| {'classic (baseline)' if baseline else 'family'} | {layout} | {n} | "
                           f"{100.0 * found / true if true else float('nan'):.1f} % ({found}/{true}) | "
                           f"{sum(s.false_in_bouts for s in sc)} / {sum(s.false_outside for s in sc)} | "
                           f"{pooled('step_length_rmse', 'step_count')} ({worst([s.step_length_rmse for s in sc])}) | "
                           f"{used_steps(sel)} | {by_phase(sel)} | {by_phase(sel, 4, 0)}, {by_phase(sel, 5, 0)} | "
                           f"{pooled('fc_rmse')} ({worst([s.fc_rmse for s in sc])}) | "
                           f"{pooled('fo_rmse', 'fo_count')} ({worst([s.fo_rmse for s in sc])}) | "
                           f"{share(sc, 'fc_within', 'found')} / {share(sc, 'fo_within', 'fo_count')} | "
                           f"{worst([s.distance_error for s in sc])} | "
                           f"{pooled_of([r['former'] for r in sel], 'fc_rmse')}, "
                           f"{worst([r['former'].distance_error for r in sel])} |")
    return out


def main() -> None:
    from lidar_driver.sim.effects import EFFECT_PRESETS, parse_effects
    from lidar_driver.sim.gait_family import MEMBERS

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="sharp, plateau, double, pivot_turn at normal speed, triangle")
    ap.add_argument("--effects", choices=sorted(EFFECT_PRESETS), default="none", help="sensor effects preset")
    ap.add_argument("--effect", action="append", default=[], metavar="NAME=VALUE",
                    help="one sensor effect on top of the preset (lidar_driver.sim.effects.SWITCHES), "
                         "e.g. mixed_pixels=0; repeatable")
    ap.add_argument("--workers", type=int, default=2, choices=(1, 2), help="process pool size (at most 2)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--members", nargs="*", default=None, help="walkers to run (default: classic and the family)")
    ap.add_argument("--layouts", nargs="*", default=["triangle", "line"], choices=("triangle", "line"))
    ap.add_argument("--speeds", nargs="*", default=list(SPEED_NAMES), choices=SPEED_NAMES)
    ap.add_argument("--no-live", action="store_true", help="skip the live vs batch comparison")
    ap.add_argument("--live-layouts", nargs="*", default=["triangle"], choices=("triangle", "line"),
                    help="layouts whose 3-LiDAR recordings get the live vs batch comparison (default: triangle; "
                         "the line's adds ~1 min with 2 workers)")
    ap.add_argument("--outliers", type=float, default=None, metavar="MM",
                    help="also list the family's steps off by more than MM, and the RMSE without them")
    args = ap.parse_args()
    try:
        parse_effects(args.effects, args.effect)
    except ValueError as exc:
        sys.exit(f"bench_gait_events: {exc}")
    members = args.members or ["classic", *MEMBERS]
    layouts, speeds = args.layouts, args.speeds
    if args.quick:
        members, layouts, speeds = ["classic", "sharp", "plateau", "double", "pivot_turn"], ["triangle"], ["normal"]
    unknown = [m for m in members if m != "classic" and m not in MEMBERS]
    if unknown:
        sys.exit(f"bench_gait_events: unknown walker(s) {unknown}; choose from classic {sorted(MEMBERS)}")
    cases = [(m, sp, lay) for lay in layouts for m in members for sp in speeds]
    t0 = time.perf_counter()
    rows: list[dict] = []
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        futures = [pool.submit(run_case, m, sp, lay, args.effects, args.seed,
                               not args.no_live and lay in args.live_layouts, tuple(args.effect)) for m, sp, lay in cases]
        for fut in futures:
            rows += fut.result()
    wall = time.perf_counter() - t0
    order = {m: i for i, m in enumerate(members)}
    rows.sort(key=lambda r: (r["layout"] != "triangle", order[r["member"]], SPEED_NAMES.index(r["speed"]),
                             -r["lidars"]))
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                          text=True).stdout.strip()
    print(f"bench_gait_events: {len(cases)} recordings, {sum(r['data_s'] for r in rows if r['lidars'] == 3):.0f} s "
          f"of data, effects {' '.join([args.effects, *args.effect])}, seed {args.seed}, HEAD {head}, {wall:.0f} s wall with "
          f"{args.workers} workers (simulation {sum(r['sim_s'] for r in rows if r['lidars'] == 3):.0f} s, "
          f"pipeline {sum(r['run_s'] for r in rows):.0f} s)")
    print()
    print("\n".join(summary(rows)))
    print()
    print("\n".join(table(rows)))
    if args.outliers is not None:
        print("\nstep length outliers:\n" + "\n".join(outliers(rows, args.outliers / 1e3)))
    slow = sorted(rows, key=lambda r: -(r["sim_s"] / 2 + r["run_s"]))[:5]
    print("\nslowest rows (simulation share + pipeline, s): " + ", ".join(
        f"{r['member']} {r['speed']} {r['layout']} {r['lidars']}: {r['sim_s'] / 2 + r['run_s']:.1f}" for r in slow))
    speeds_note = "classic: slow 0.8, normal 1.2, fast 1.6 m/s; family: slow 0.6, normal 1.2, fast 1.7 m/s"
    print(f"\nspeeds: {speeds_note}; shuffle walks at 0.45 x; 'found' counts the stances of walking bouts "
          f"whose footprint lies within range_max - {REACH_MARGIN} m of a used sensor; a contact matched to a "
          "turn step is neither found nor false (EventScore.other)")


if __name__ == "__main__":
    main()
