"""The leg detector against hand-labelled real leg scans: a folder of CSV
scans (one file per scan, named by its time ``YYYYMMDD-HH_MM_SS.ffffff.csv``,
rows ``theta (rad), r (m), selected (0/1)``; the format of
github.com/PouceHeure/dataset_lidar2D_legs, YDLidar X4 at 50 cm: that
repository has no licence, so it is not shipped -- clone it and give its
``50cm`` folder).

    python bench/bench_labelled_legs.py DATASET_DIR [--breakdown]   # or GAIT_LABELLED_LEGS=DATASET_DIR

A labelled leg is a run of selected returns (split where the range jumps by
more than 0.1 m or more than 3 bins are empty; the labels do not tell the two
legs apart, so two legs side by side are one run: a run of >= 6 returns whose
one algebraic circle leaves more than ``TWO_LEGS_RMS`` RMS is split in two
where the two halves' circles leave the least squared residual); its
reference centre is the run's algebraic circle fit where that radius is
0.03-0.15 m, else its centroid 0.07 m further along the line of sight.  Printed per detector configuration,
in one run: the labelled legs with a candidate (stateless fit) or an
observation (labelled by the tracker) within 0.1 m, the published legs within
0.15 m of a labelled leg of their scan, the noise model used and the radius
learnt.  Baselines: the paper's noise given (the model before it was
measured) and the ``ydlidar_x4`` simulator preset's noise given.  ``--breakdown``:
what the published legs off a labelled leg are (``OFF_LEG_KINDS``, the first
that fits): 0.15-0.3 m from a labelled leg (the walker's leg placed off), at a
static place (3+ returns within 0.1 m in at least half of the scans: furniture,
leg_detector.testing.real_shares.static_place), in a scan without labels, or
elsewhere (a moving object, a second person)."""
from __future__ import annotations

import argparse
import datetime
import os
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import cast

import numpy as np

from leg_detector.detection.detector import DetectorConfig, LegDetector
from leg_detector.shared.noise_model import NoiseModel
from leg_detector.testing.real_shares import PLACED_OFF, returns_xy, static_place
from lidar_driver.scan import Scan
from lidar_driver.sim.effects import EFFECT_PRESETS

BINS = 720
RUN_JUMP = 0.1
RUN_GAP = 3
OFF_LEG_KINDS = ("0.15-0.3 m from a labelled leg", "static place", "scan without labels", "elsewhere")
TWO_LEGS_RMS = 0.01
"""m: one circle's RMS residual above which a labelled run is two legs.  On the 50cm
folder's 696 runs of >= 6 returns it is <= 8 mm for 628 and > 20 mm for 55 (two arcs as
plotted, chord 0.16-0.33 m); 5 lie at 8-10 mm and 8 at 10-20 mm."""


@dataclass(frozen=True)
class LabelledScan:
    """One scan and the reference centres of its labelled legs."""

    scan: Scan
    legs: np.ndarray


def read_labelled(path: Path) -> LabelledScan:
    """A CSV scan on a 720-bin grid from -pi (missing rows and r = 0: no return)."""
    rows = np.loadtxt(path, delimiter=",", ndmin=2)
    inc = 2.0 * np.pi / BINS
    idx = np.round((rows[:, 0] + np.pi) / inc).astype(int) % BINS
    ranges = np.full(BINS, np.inf, dtype=np.float32)
    hit = rows[:, 1] > 0
    ranges[idx[hit]] = rows[hit, 1]
    selected = np.zeros(BINS, dtype=bool)
    selected[idx[(rows[:, 2] > 0) & hit]] = True
    stamp = datetime.datetime.strptime(path.stem, "%Y%m%d-%H_%M_%S.%f").timestamp()
    scan = Scan(frame_id="labelled", stamp=stamp, angle_min=-np.pi, angle_increment=inc,
                time_increment=0.1 / BINS, scan_time=0.1, range_min=0.05, range_max=12.0, ranges=ranges)
    return LabelledScan(scan, reference_legs(scan, selected))


def reference_legs(scan: Scan, selected: np.ndarray) -> np.ndarray:
    """(m, 2) centres of the runs of selected returns (3 or more returns each)."""
    idx = np.flatnonzero(selected)
    if len(idx) == 0:
        return np.zeros((0, 2))
    r = scan.ranges[idx].astype(np.float64)
    breaks = np.flatnonzero((np.diff(idx) > RUN_GAP) | (np.abs(np.diff(r)) > RUN_JUMP)) + 1
    th = scan.angle_min + idx * scan.angle_increment
    xy = np.column_stack((r * np.cos(th), r * np.sin(th)))
    legs = [leg for p in np.split(xy, breaks) if len(p) >= 3 for leg in one_or_two_legs(p)]
    return np.array([run_centre(p) for p in legs]).reshape(-1, 2)


def algebraic_circle(p: np.ndarray) -> tuple[np.ndarray, float, float]:
    """(centre, radius, sum of squared radial residuals) of the algebraic circle fit of ``p``:
    least squares of 2 c.p + (R^2 - |c|^2) = |p|^2."""
    a = np.column_stack((2.0 * p, np.ones(len(p))))
    sol = np.linalg.lstsq(a, (p * p).sum(axis=1), rcond=None)[0]
    radius = float(np.sqrt(max(sol[2] + sol[:2] @ sol[:2], 0.0)))
    return sol[:2], radius, float(((np.hypot(*(p - sol[:2]).T) - radius) ** 2).sum())


def one_or_two_legs(p: np.ndarray) -> list[np.ndarray]:
    """A labelled run as one leg, or as two (side by side, no gap in the labels) when one
    circle leaves more than ``TWO_LEGS_RMS`` RMS: split at the k (>= 3 returns each side)
    minimising the two halves' squared residuals."""
    if len(p) < 6 or algebraic_circle(p)[2] <= len(p) * TWO_LEGS_RMS ** 2:
        return [p]
    k = min(range(3, len(p) - 2), key=lambda j: algebraic_circle(p[:j])[2] + algebraic_circle(p[j:])[2])
    return [p[:k], p[k:]]


def run_centre(p: np.ndarray) -> np.ndarray:
    """Algebraic circle fit of a run's points, or its centroid pushed back along the line of sight."""
    centre, radius, _ = algebraic_circle(p)
    if 0.03 <= radius <= 0.15:
        return centre
    c = p.mean(axis=0)
    return c + 0.07 * c / np.linalg.norm(c)


def nearest(points: np.ndarray, p: np.ndarray) -> float:
    """Distance from p to the nearest of ``points`` (inf when none)."""
    return float(np.min(np.hypot(*(points - p).T))) if len(points) else np.inf


def off_leg_kind(data: list[LabelledScan], j: int, centre: np.ndarray, x: np.ndarray, y: np.ndarray) -> str:
    """What a published leg at ``centre`` seen in scan j, off every labelled leg, is (``OFF_LEG_KINDS``)."""
    if nearest(data[j].legs, centre) <= PLACED_OFF:
        return OFF_LEG_KINDS[0]
    if static_place(x, y, centre):
        return OFF_LEG_KINDS[1]
    return OFF_LEG_KINDS[2] if not len(data[j].legs) else OFF_LEG_KINDS[3]


def evaluate(data: list[LabelledScan], config: DetectorConfig) -> dict[str, object]:
    """Found, published and noise figures of one detector configuration; ``off_leg``: the
    published legs off a labelled leg by kind."""
    scans = [d.scan for d in data]
    det = LegDetector(config)
    t0 = time.process_time()
    found = det.detect_many(scans)
    elapsed = time.process_time() - t0
    cands = det.candidates_many(scans)
    legs = by_cand = by_obs = published = on_leg = 0
    seen_in = {o.t: i for i, d in enumerate(found) for o in d.observations}
    x, y = returns_xy(scans)
    off_leg = dict.fromkeys(OFF_LEG_KINDS, 0)
    for i, (d, c, lab) in enumerate(zip(found, cands, data)):
        obs = np.array([o.centre for o in d.observations]).reshape(-1, 2)
        cc = np.array([o.centre for o in c]).reshape(-1, 2)
        for p in lab.legs:
            legs += 1
            by_cand += nearest(cc, p) <= 0.1
            by_obs += nearest(obs, p) <= 0.1
        for _, o in d.publications():
            j = seen_in.get(o.t, i)
            published += 1
            on = nearest(data[j].legs, o.centre) <= 0.15
            on_leg += on
            if not on:
                off_leg[off_leg_kind(data, j, np.asarray(o.centre), x, y)] += 1
    n = det.config.noise
    radius = det.leg_radii().get("walker")
    return {"legs": legs, "by_candidate": by_cand / max(legs, 1), "by_observation": by_obs / max(legs, 1),
            "published": published, "on_leg": on_leg / max(published, 1),
            "noise": f"floor {1000 * n.range_noise_floor:.1f} mm, k {n.range_noise_per_m:.4f}, "
                     f"R_phi {n.angle_noise_deg:.3f} deg ({'measured' if det.noise_estimate else 'given'})",
            "radius": f"{1000 * radius[0]:.1f} mm" if radius else "-", "gate": det.gate_report() or "",
            "us_per_scan": 1e6 * elapsed / max(len(scans), 1), "off_leg": off_leg}


def main(argv: list[str] | None = None) -> int:
    """Print the figures of the defaults and the two given-noise baselines."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dataset", type=Path, nargs="?", default=os.environ.get("GAIT_LABELLED_LEGS"),
                    help="folder of labelled CSV scans (default: $GAIT_LABELLED_LEGS)")
    ap.add_argument("--breakdown", action="store_true", help="kinds of the published legs off a labelled leg")
    args = ap.parse_args(argv)
    if args.dataset is None:
        print("bench_labelled_legs: no dataset given (argument or GAIT_LABELLED_LEGS): nothing measured")
        return 0
    files = sorted(Path(args.dataset).glob("*.csv"))
    if not files:
        print(f"bench_labelled_legs: {args.dataset}: no *.csv scans (expected the 50cm folder of "
              "dataset_lidar2D_legs)", file=sys.stderr)
        return 2
    data = [read_labelled(f) for f in files]
    x4 = EFFECT_PRESETS["ydlidar_x4"]
    configs = {
        "defaults (noise measured)": DetectorConfig(),
        "paper noise given": replace(DetectorConfig(), noise=NoiseModel(), noise_source="given"),
        "ydlidar_x4 preset given": replace(DetectorConfig(), noise=NoiseModel(x4.range_noise_per_m, x4.angle_noise_deg),
                                           noise_source="given"),
    }
    print(f"{args.dataset}: {len(data)} scans, {sum(len(d.legs) for d in data)} labelled legs")
    for name, cfg in configs.items():
        r = evaluate(data, cfg)
        print(f"  {name:27s} found {r['by_candidate']:.3f} (candidates) {r['by_observation']:.3f} (tracked) | "
              f"published {r['published']}, {r['on_leg']:.3f} on a labelled leg | {r['noise']} | "
              f"walker radius {r['radius']} | {r['us_per_scan']:.0f} us/scan")
        if r["gate"]:
            print(f"    {r['gate']}")
        if args.breakdown:
            off = cast(dict[str, int], r["off_leg"])
            print("    off a labelled leg: " + ", ".join(f"{k} {v}" for k, v in off.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
