"""Spline smoother figures: banded O(N) solve vs the dense solve of the same
normal equations (eq. 39), for a three-LiDAR walk of 60 s (~1800 observations
per leg at 3 x 10 Hz), knots on the 40 ms grid (default) and at the
observations (the paper's).

The dense solve of the full 60 s system (24 000 unknowns, 4.6 GB, ~1e13 flop)
does not fit this shared machine; by default the dense baseline is measured on
shorter walks of the same run and extrapolated with its measured N^3 slope;
``--full`` measures it at 60 s too (paper knots: 14 400 unknowns, 1.7 GB).

    python bench/bench_spline.py [--full]
"""
from __future__ import annotations

import sys
import time

import numpy as np

from gait_fusion.core.combination import LEFT
from gait_fusion.core.spline import SplineSmoother
from gait_fusion.testing.synthetic import AnalyticWalk, SensorModel, fused_observations, triangle_sensors


def leg_data(duration: float):
    walk = AnalyticWalk(duration=duration)
    sensors = {n: SensorModel(m.pose, m.rate_hz, m.offset, 0.002, 0.001) for n, m in triangle_sensors().items()}
    leg = fused_observations(walk, sensors, np.random.default_rng(1)).of_side(LEFT)
    return walk, leg


def best_of(fn, repeat: int) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    full = "--full" in sys.argv
    print(f"{'knots':6s} {'walk s':>6s} {'obs':>5s} {'unknowns':>8s} {'banded ms':>10s} {'dense ms':>10s} {'ratio':>9s}  max |banded-dense| m")
    for mode in ("grid", "data"):
        sm = SplineSmoother(knots=mode)
        sizes, dense_times = [], []
        for duration in (5.0, 10.0, 20.0) + ((60.0,) if full else ()):
            _, leg = leg_data(duration)
            args = (leg.t, leg.centre, leg.covariance)
            tb = best_of(lambda: sm.fit(*args), 5)
            td = best_of(lambda: sm.fit_dense(*args), 1)
            a, b = sm.fit(*args), sm.fit_dense(*args)
            n = a.states.size
            sizes.append(n)
            dense_times.append(td)
            print(f"{mode:6s} {duration:6.0f} {len(leg.t):5d} {n:8d} {tb * 1e3:10.2f} {td * 1e3:10.1f} {td / tb:9.0f}  "
                  f"{np.max(np.abs(a.states[:, 0] - b.states[:, 0])):.1e}")
        _, leg = leg_data(60.0)
        args = (leg.t, leg.centre, leg.covariance)
        tb = best_of(lambda: sm.fit(*args), 5)
        traj = sm.fit(*args)
        n = traj.states.size
        slope = np.polyfit(np.log(sizes), np.log(dense_times), 1)[0]
        td60 = dense_times[-1] * (n / sizes[-1]) ** slope if not full else dense_times[-1]
        tag = "measured" if full else f"extrapolated (N^{slope:.2f})"
        print(f"{mode:6s} {60:6.0f} {len(leg.t):5d} {n:8d} {tb * 1e3:10.2f} {td60 * 1e3:10.0f} {td60 / tb:9.0f}  "
              f"dense {tag}")
    print("goal: ratio >= 1000x at 60 s")


if __name__ == "__main__":
    main()
