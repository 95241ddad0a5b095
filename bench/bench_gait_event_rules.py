#!/usr/bin/env python3
"""The gait-event rules (gait_fusion.core.events) on the walker family without the
scan simulator: each member's exact shin centres seen by three unsynchronised 10 Hz
sensors with 2 mm noise (gait_fusion.testing.family_observations), through the batch
chain (combine, associate, spline, contacts, gait parameters), against the family's
truth (FC, FO, heel footprints, walkway step lengths).

Per member and speed, for the steady stances (a walking bout's stances after its
first and before its last three) and for all walking stances:

* found: true stances with an estimated FC within 0.1 s (a standing stance's within 0.5 s);
* FC, FO: time RMSE (ms) of foot_contact_t, foot_off_t;
* step: step length RMSE against the footprints (mm; steady: the steps between two
  steady stances);
* baseline in the same run: the contact record's time ``t`` (the centre of the
  speed valley, the former contact) taken as FC.

With ``--levels`` the FC / FO level sweep behind events.FC_LEVEL / FO_LEVEL
(steady stances' RMSE per member and speed).  With ``--latency`` the live
contact latency (data time from a contact's time ``t`` to the update that
releases its /gait/steps message, to the one that releases it with final events,
and to the one that releases its step's parameters; LiveFusion fed in data order,
an update whenever one is due, as gait_fusion_node does) with the default
WindowConfig against events decided at the path's ``lag`` (event_lag = lag), same
run, same walks.  With ``--split`` (and ``--latency``) the default's latency to the
message per kind of contact (walking, a walk's first, closing, turn: a step in place)
and per component: the contact to its decision in the data (the next swing peak fallen
by ``min_prominence`` on the batch spline; a closing contact: STAND_DECIDED +
PEAK_AFTER_FO after its landing peak, where a window decides it standing), the
decision to the end of the first window that found it (``event_lag`` and the window
grid), that window to the one that placed it (the kernel release, at the latest
``event_lag_max``), and that window's end to the newest observation of the update
that sent it (the watermark).

    python bench/bench_gait_event_rules.py [--levels] [--latency [--split]]
"""
from __future__ import annotations

import argparse
import math
import time

import numpy as np

import gait_fusion.core.events as events
from gait_fusion.core.combination import combine
from gait_fusion.core.steps import detect_contacts
from gait_fusion.offline.pipeline import FusionConfig, fuse, gait_from_trajectories
from gait_fusion.testing.family_observations import family_observations, identity_poses
from lidar_driver.sim.gait_family import Route, family_walker

MEMBERS = ("sharp", "plateau", "double", "shuffle", "asymmetric", "variable", "stop_mid", "stepping_turn",
           "pivot_turn")
SPEEDS = ("slow", "normal", "fast")
ROUTE = Route((0.0, 0.0), 0.0, 8.0)


def rmse(v: list[float]) -> float:
    a = np.asarray([x for x in v if math.isfinite(x)])
    return float(np.sqrt(np.mean(a**2))) * 1e3 if len(a) else math.nan


def walking(walker) -> tuple[list, list]:
    """(all walking stances with an FC, the steady ones) in FC order."""
    by_bout: dict[int, list] = {}
    for f in walker.footfalls():
        if f.bout >= 0 and not f.turn and math.isfinite(f.fc_t):
            by_bout.setdefault(f.bout, []).append(f)
    ordered = [sorted(v, key=lambda f: f.fc_t) for v in by_bout.values()]
    return [f for v in ordered for f in v], [f for v in ordered for f in v[1:-3]]


def match(steps, stances, key) -> dict[int, object]:
    out: dict[int, object] = {}
    used: set[int] = set()
    for f in stances:
        slack = 0.1 if math.isfinite(f.fo_t) else 0.5
        near = [s for s in steps if s.side == f.side and id(s) not in used and abs(key(s) - f.fc_t) <= slack]
        if near:
            best = min(near, key=lambda s: abs(key(s) - f.fc_t))
            used.add(id(best))
            out[id(f)] = best
    return out


def figures(walker, steps, stances, key, first_step: int = 0) -> dict[str, float]:
    """found, FC/FO RMSE over ``stances``; step RMSE over their steps from ``first_step`` on."""
    pairs = match(steps, stances, key)
    truth = {(s.side, round(s.t, 6)): s for s in walker.steps()}
    fc = [key(pairs[id(f)]) - f.fc_t for f in stances if id(f) in pairs]
    fo = [pairs[id(f)].foot_off_t - f.fo_t for f in stances if id(f) in pairs]
    steps_err = [pairs[id(f)].step_length - truth[(f.side, round(f.fc_t, 6))].step_length
                 for f in stances[first_step:] if id(f) in pairs and (f.side, round(f.fc_t, 6)) in truth]
    return {"found": len(pairs), "n": len(stances), "fc": rmse(fc), "fo": rmse(fo), "step": rmse(steps_err)}


def run(member: str, speed: str):
    walker = family_walker(member, ROUTE, speed, seed=1)
    obs = family_observations(walker, seed=1)
    _, _, trajectories = fuse(combine(obs, identity_poses()), FusionConfig())
    return walker, trajectories


def latency(cases: dict, cfg) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Contact latencies (s of data) of LiveFusion(cfg) over the walks, updates as the node
    makes them: to the contact's /gait/steps message (``LiveUpdate.placed``), to its release
    with final events (``contacts``) and to its step's parameters (``steps``, /gait/parameters)."""
    from gait_fusion.live.sliding_window import LiveFusion

    message: list[float] = []
    final: list[float] = []
    parameters: list[float] = []
    for (m, s), _ in cases.items():
        walker = family_walker(m, ROUTE, s, seed=1)
        live = LiveFusion(cfg)
        live.set_poses(identity_poses())
        for o in family_observations(walker, seed=1):
            live.add(o)
            if live.due():   # as gait_fusion_node: an update once a window's data are all in
                u = live.update()
                if u is not None:
                    message += [u.newest - c.t for c in u.placed]
                    final += [u.newest - c.t for c in u.contacts]
                    parameters += [u.newest - p.t for p in u.steps]
    return np.asarray(message), np.asarray(final), np.asarray(parameters)


class _Traced:
    """Which window end found and which placed each contact of a LiveFusion (bench only)."""

    def __init__(self, live) -> None:
        self.end = math.nan
        self.found: list[tuple[float, str, float]] = []
        self.placed: dict[tuple[str, float], float] = {}
        smooth, new, place = live._smooth_window, live._new_contacts, live._place

        def smooth_window(end, final, out):
            self.end = end
            return smooth(end, final, out)

        def new_contacts(traj, side, *a, **k):
            found = new(traj, side, *a, **k)
            self.found += [(self.end, side, c.t) for c in found]
            return found

        def place_(contacts, out):
            for c in contacts:
                self.placed[(c.side, c.t)] = self.end
            return place(contacts, out)
        live._smooth_window, live._new_contacts, live._place = smooth_window, new_contacts, place_

    def first_found(self, side: str, t: float, gap: float) -> float:
        return min((e for e, s, u in self.found if s == side and abs(u - t) < gap), default=math.nan)


def kind(c) -> str:
    """walking, first (a walk's first stance, landed from standing), closing, turn (in place)."""
    if not math.isfinite(c.fo_t):
        return "closing"
    return "turn" if c.in_place else "first" if c.from_rest else "walking"


def decided(c, traj, cfg) -> float:
    """When the data decide ``c`` (bench --split): its next swing peak fallen by min_prominence
    on the batch spline ``traj``; a closing contact STAND_DECIDED + PEAK_AFTER_FO after its
    landing peak."""
    from gait_fusion.core.steps import PEAK_AFTER_FO, STAND_DECIDED

    if kind(c) == "closing" or not math.isfinite(c.next_swing_t):
        return c.swing_peak_t + STAND_DECIDED + PEAK_AFTER_FO
    t = np.arange(c.next_swing_t, min(c.next_swing_t + 1.0, traj.t_end), 1.0 / cfg.rate_hz)
    speed = np.linalg.norm(traj.velocity(t), axis=1)
    fallen = np.flatnonzero(speed <= speed[0] - cfg.min_prominence)
    return float(t[fallen[0]]) if len(fallen) else math.nan


def latency_split(cases: dict, cfg) -> None:
    """Print the default's latency to the message per kind of contact and component (--split)."""
    from gait_fusion.live.sliding_window import LiveFusion
    from gait_fusion.offline.pipeline import FusionConfig

    step_cfg = FusionConfig().steps
    rows: dict[str, list[tuple[float, float, float, float, float]]] = {}
    against: list[tuple[float, float]] = []
    for (m, s), (_, trajectories) in cases.items():
        batch = {side: detect_contacts(tr, side, step_cfg, other=trajectories.get("left" if side == "right" else "right"))
                 for side, tr in trajectories.items()}
        walker = family_walker(m, ROUTE, s, seed=1)
        live = LiveFusion(cfg)
        live.set_poses(identity_poses())
        trace = _Traced(live)
        for o in family_observations(walker, seed=1):
            live.add(o)
            if live.due():
                u = live.update()
                for c in [] if u is None else u.placed:
                    # the batch's contact of the stance: its next swing peak (a message placed in
                    # that swing's rise carries the window's cut as its next_swing_t)
                    near = min(batch[c.side], key=lambda b: abs(b.t - c.t), default=None)
                    if near is not None and abs(near.t - c.t) < step_cfg.min_stride_time / 2:
                        against.append((abs(near.t - c.t), math.hypot(near.x - c.x, near.y - c.y)))
                    else:
                        near = c
                    at = decided(near, trajectories[c.side], step_cfg)
                    found = trace.first_found(c.side, c.t, step_cfg.min_stride_time / 2)
                    placed = trace.placed[(c.side, c.t)]
                    rows.setdefault(kind(near), []).append((u.newest - c.t, at - c.t, found - at, placed - found,
                                                            u.newest - placed))
    print("\n| contacts (default) | n | to the message, mean / max s | contact to decision | decision to "
          "first finding window | finding to placing window | placing window to newest (watermark) |")
    print("|---|---|---|---|---|---|---|")
    for name in ("walking", "first", "closing", "turn", "all"):
        r = np.asarray([x for v in rows.values() for x in v] if name == "all" else rows.get(name, []))
        if not len(r):
            continue
        mean = np.nanmean(r, axis=0)
        print(f"| {name} | {len(r)} | {mean[0]:.3f} / {r[:, 0].max():.2f} | " + " | ".join(f"{x:.3f}" for x in mean[1:])
              + " |")
    d = np.asarray(against)
    n = sum(len(v) for v in rows.values())
    print(f"messages against the batch's contacts (the offline chain's spline): {len(d)} of {n} within half "
          f"min_stride_time, t within {d[:, 0].max() * 1e3:.2f} ms (mean {d[:, 0].mean() * 1e3:.3f}), place within "
          f"{d[:, 1].max() * 1e3:.2f} mm (mean {d[:, 1].mean() * 1e3:.3f})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--levels", action="store_true", help="also sweep FC_LEVEL / FO_LEVEL")
    ap.add_argument("--latency", action="store_true", help="also the live contact latency against event_lag = lag")
    ap.add_argument("--split", action="store_true", help="with --latency: the default's latency per kind and component")
    args = ap.parse_args()
    start = time.perf_counter()
    cases = {(m, s): run(m, s) for m in MEMBERS for s in SPEEDS}
    print("| walker | speed | steady: found | FC ms | FO ms | step mm | all walking: found | FC ms | FO ms "
          "| step mm | baseline (t as FC): found, FC ms |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    totals: dict[str, list[float]] = {"steady_fc": [], "steady_fo": [], "steady_step": [], "all_fc": []}
    for (m, s), (walker, trajectories) in cases.items():
        _, steps, _ = gait_from_trajectories(trajectories, FusionConfig().steps)
        everything, steady = walking(walker)
        a = figures(walker, steps, steady, lambda x: x.foot_contact_t, first_step=1)
        b = figures(walker, steps, everything, lambda x: x.foot_contact_t)
        c = figures(walker, steps, everything, lambda x: x.t)
        totals["steady_fc"].append(a["fc"])
        totals["steady_fo"].append(a["fo"])
        totals["steady_step"].append(a["step"])
        totals["all_fc"].append(b["fc"])
        print(f"| {m} | {s} | {a['found']}/{a['n']} | {a['fc']:.0f} | {a['fo']:.0f} | {a['step']:.1f} "
              f"| {b['found']}/{b['n']} | {b['fc']:.0f} | {b['fo']:.0f} | {b['step']:.1f} | {c['found']}, {c['fc']:.0f} |")
    print(f"\nsteady stances, worst row: FC {np.nanmax(totals['steady_fc']):.0f} ms, FO "
          f"{np.nanmax(totals['steady_fo']):.0f} ms, step {np.nanmax(totals['steady_step']):.1f} mm; rows with "
          f"FC <= 25 ms: {sum(v <= 25 for v in totals['steady_fc'])}/{len(cases)}, FO <= 25 ms: "
          f"{sum(v <= 25 for v in totals['steady_fo'])}/{len(cases)}, step <= 8 mm: "
          f"{sum(v <= 8 for v in totals['steady_step'])}/{len(cases)}")
    if args.levels:
        chosen = (events.FC_LEVEL, events.FO_LEVEL)
        print("\nFC level / FO level: steady FC / FO RMSE ms per row (" + ", ".join(f"{m[:4]}-{s[0]}" for m, s in cases)
              + ")")
        for fc_level, fo_level in ((0.05, 0.1), (0.1, 0.05), (0.1, 0.1), (0.15, 0.1), (0.1, 0.15), (0.2, 0.2)):
            events.FC_LEVEL, events.FO_LEVEL = fc_level, fo_level
            row = []
            for (m, s), (walker, trajectories) in cases.items():
                _, steps, _ = gait_from_trajectories(trajectories, FusionConfig().steps)
                a = figures(walker, steps, walking(walker)[1], lambda x: x.foot_contact_t)
                row.append(f"{a['fc']:.0f}/{a['fo']:.0f}" + ("" if a["found"] == a["n"] else f" ({a['n'] - a['found']} missed)"))
            print(f"  {fc_level:.2f} / {fo_level:.2f}: " + ", ".join(row))
        events.FC_LEVEL, events.FO_LEVEL = chosen
    if args.latency:
        from gait_fusion.live.sliding_window import WindowConfig

        default = WindowConfig()
        for name, cfg in (("events at lag (baseline)", WindowConfig(event_lag=default.lag)),
                          (f"event_lag {default.event_lag} s (default)", default)):
            message, final, parameters = latency(cases, cfg)
            print(f"live contact latency, {name}: to its /gait/steps message {message.mean():.2f} s mean, "
                  f"{message.max():.2f} s max ({len(message)} contacts); to its final events "
                  f"{final.mean():.2f} s mean ({len(final)}); to its step's parameters {parameters.mean():.2f} s "
                  f"mean, {parameters.max():.2f} s max ({len(parameters)} steps before the end of the data)")
        if args.split:
            latency_split(cases, default)
    print(f"\n{len(cases)} walks, {time.perf_counter() - start:.1f} s")


if __name__ == "__main__":
    main()
