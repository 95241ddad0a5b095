"""Leg detector figures: per-scan time (720 samples, two legs), GLS solver vs a
dense n x n transcription of eq. 8-9 (same answer to 1e-9 m), and the accuracy
table GLS vs LS vs centroid on exact still-leg scans (bias along the line of
sight, RMSE, NEES, R_{r_h,e} read as variance vs as std).

    python bench/bench_leg_detector.py [--real]
    python bench/bench_leg_detector.py --split   # offline detection by stage (shipped mcap x 4)
    python bench/bench_leg_detector.py --live    # live per-scan median: defaults vs paper noise + plain GLS"""
from __future__ import annotations

import time

import numpy as np

from leg_detector.detection.circle_fit import fit_circle_gls, initial_centre
from leg_detector.detection.detector import DetectorConfig, LegDetector
from leg_detector.detection.scan_points import scan_points
from leg_detector.shared.noise_model import NoiseModel
from leg_detector.testing.synthetic import still_legs_scan

NOISE = NoiseModel()


def dense_gls(xy, covs, radius, radius_var, gamma=1e-4, iters=30):
    """Eq. 8-9 literally: B E{ww^T} B^T formed and inverted."""
    n = len(xy)
    c = initial_centre(xy, radius)
    for _ in range(iters):
        diff = xy - c
        dist = np.hypot(*diff.T)
        h = -diff / dist[:, None]
        z = radius - dist
        b = np.zeros((n, 2 * n + 1))
        w = np.zeros((2 * n + 1, 2 * n + 1))
        for i in range(n):
            b[i, 2 * i:2 * i + 2] = h[i]
            w[2 * i:2 * i + 2, 2 * i:2 * i + 2] = covs[i]
        b[:, -1] = -1.0
        w[-1, -1] = radius_var
        q = b @ w @ b.T
        across = np.maximum(np.trace(covs, axis1=1, axis2=2) - np.diag(q) + radius_var, 0.0)
        q += np.diag(0.5 * (across / dist) ** 2)  # the same second-order term as fit_circle_gls
        qi = np.linalg.inv(q)
        p = np.linalg.inv(h.T @ qi @ h)
        step = p @ h.T @ qi @ z
        c = c + step
        if np.hypot(*step) < gamma:
            break
    return c


def batched_solver(scans) -> None:
    """All clusters of many scans in one fit_circles_gls call against one call
    per cluster (the same function, batches of one): same centres to 1e-9 m."""
    from leg_detector.detection.circle_fit import fit_circles_gls
    from leg_detector.detection.clustering import segment_clusters
    clusters = [c for s in scans for c in segment_clusters(scan_points(s, NOISE), 0.055, scan_size=s.size)]
    xy = np.concatenate([c.xy for c in clusters])
    cv = np.concatenate([c.points.covariances for c in clusters])
    counts = np.array([c.n_points for c in clusters])
    t0 = time.perf_counter()
    one = [fit_circle_gls(c.xy, c.points.covariances, 0.055, 1e-4).centre for c in clusters]
    t_one = time.perf_counter() - t0
    t0 = time.perf_counter()
    many = fit_circles_gls(xy, cv, counts, 0.055, 1e-4).centres
    t_many = time.perf_counter() - t0
    diff = float(np.max(np.hypot(*(np.array(one) - many).T)))
    print(f"GLS on {len(clusters)} clusters: one call each {t_one * 1e6 / len(clusters):.1f} us/cluster, "
          f"one batched call {t_many * 1e6 / len(clusters):.1f} us/cluster, ratio {t_one / t_many:.1f}x, "
          f"max |diff| {diff:.1e} m")
    assert diff < 1e-9, "batched GLS differs from the per-cluster GLS"


def live_before_after() -> None:
    """Per-scan median of the defaults (noise measured, robust GLS) against the
    paper's given noise and plain GLS, interleaved in one run."""
    rng = np.random.default_rng(0)
    # two legs in front of four large round "walls" 4 m away (static background the noise is measured on)
    centres = np.array([[1.5, 0.4], [1.6, 0.1], [10.0, 0.0], [-10.0, 0.0], [0.0, 10.0], [0.0, -10.0]])
    radii = np.array([0.055, 0.055, 6.0, 6.0, 6.0, 6.0])
    scans = [still_legs_scan(centres, radii, NoiseModel(0.003, 0.03), rng) for _ in range(120)]
    given = NoiseModel(0.003, 0.03)
    dets = {"given noise, plain GLS": LegDetector(DetectorConfig(noise=given, noise_source="given", huber=0.0,
                                                                 tukey=0.0)),
            "defaults (measured, robust)": LegDetector(DetectorConfig())}
    times: dict[str, list[float]] = {k: [] for k in dets}
    for _ in range(3):
        for s in scans:
            for name, det in dets.items():
                t0 = time.perf_counter()
                det.process(s)
                times[name].append(time.perf_counter() - t0)
    base = np.median(times["given noise, plain GLS"]) * 1e3
    for name, ts in times.items():
        ms = np.array(ts) * 1e3
        print(f"live scan -> legs, {name:30s}: median {np.median(ms):.2f} ms, p99 {np.percentile(ms, 99):.2f} ms, "
              f"{np.median(ms) / base:.2f}x the first")


def timing() -> None:
    rng = np.random.default_rng(0)
    scans = [still_legs_scan(np.array([[1.5, 0.4], [1.6, 0.1]]), 0.055, NOISE, rng) for _ in range(50)]
    det = LegDetector(DetectorConfig())
    times = []
    for _ in range(4):
        for s in scans:
            t0 = time.perf_counter()
            det.process(s)
            times.append(time.perf_counter() - t0)
    ms = np.array(times) * 1e3
    print(f"per-scan (720 samples, 2 legs): median {np.median(ms):.2f} ms, p99 {np.percentile(ms, 99):.2f} ms")
    batched = []
    for _ in range(4):
        t0 = time.perf_counter()
        LegDetector(DetectorConfig()).detect_many(scans)
        batched.append((time.perf_counter() - t0) / len(scans))
    print(f"batched (detect_many of {len(scans)} scans): {min(batched) * 1e3:.3f} ms per scan, "
          f"{np.median(ms) / (min(batched) * 1e3):.1f}x the per-scan median")
    batched_solver(scans)
    # solver vs dense on the same clusters, at near range (many points)
    fits, dense, diffs = [], [], []
    for d in (0.5, 0.8, 1.5):
        s = still_legs_scan(np.array([[d, 0.0]]), 0.055, NOISE, rng, n_samples=2880)
        p = scan_points(s, NOISE)
        sel = np.hypot(*(p.xy - [d, 0.0]).T) < 0.1
        xy, cv = p.xy[sel], p.covariances[sel]
        t0 = time.perf_counter()
        for _ in range(20):
            a = fit_circle_gls(xy, cv, 0.055, 1e-4).centre
        fits.append((time.perf_counter() - t0) / 20)
        t0 = time.perf_counter()
        for _ in range(3):
            b = dense_gls(xy, cv, 0.055, 1e-4)
        dense.append((time.perf_counter() - t0) / 3)
        diffs.append(np.hypot(*(a - b)))
        print(f"  n={len(xy):4d}: Sherman-Morrison {fits[-1]*1e6:8.1f} us, dense {dense[-1]*1e6:10.1f} us, "
              f"ratio {dense[-1]/fits[-1]:7.1f}x, |diff| {diffs[-1]:.1e} m")
    assert max(diffs) < 1e-9, "GLS differs from the dense transcription"


def accuracy() -> None:
    print("\nstill legs, 720 samples, tape error N(0, 0.01) m on the given radius (leg 0.055 m), "
          "400 trials per range; 'gls*' draws the leg's true radius instead (population experiment)")
    print(f"{'method':>10} {'R_r':>7} {'range':>5} {'bias_los mm':>11} {'RMSE mm':>8} {'sqrt trP mm':>11} {'NEES':>6}")
    for method, rv in (("gls", 1e-4), ("gls*", 1e-4), ("gls", 1e-2), ("ls", 1e-4), ("centroid", 1e-4)):
        rng = np.random.default_rng(11)
        for d in (0.8, 1.6, 2.4, 3.2):
            rows = []
            for _ in range(400):
                b = rng.uniform(-np.pi, np.pi)
                truth = d * np.array([np.cos(b), np.sin(b)])
                err = rng.normal(0, 0.01)
                given, leg = (0.055, 0.055 + err) if method == "gls*" else (0.055 - err, 0.055)
                det = LegDetector(DetectorConfig(centre_method=method.rstrip("*"), radius_error_var=rv,
                                                 leg_radius=given))
                obs = det.candidates(still_legs_scan(truth, leg, NOISE, rng))
                if len(obs) != 1:
                    continue
                e = obs[0].centre - truth
                rows.append((e @ truth / d, e @ e, np.trace(obs[0].covariance),
                             e @ np.linalg.solve(obs[0].covariance, e)))
            r = np.array(rows)
            print(f"{method:>10} {rv:7.0e} {d:5.1f} {r[:, 0].mean()*1e3:11.2f} {np.sqrt(r[:, 1].mean())*1e3:8.2f} "
                  f"{np.sqrt(r[:, 2].mean())*1e3:11.2f} {r[:, 3].mean():6.2f}")


def simulated() -> None:
    from leg_detector.testing.sim_evaluation import evaluate
    from lidar_driver.sim.raycast import simulate
    from lidar_driver.sim.scene import preset
    from lidar_driver.sim.truth import GroundTruth
    print("\nsimulator walks (full presets, 3 sensors, seed 0), R_r = 0 (exact simulated radius)")
    print(f"{'layout':>8} {'speed':>6} {'legs':>5} {'labelled':>8} {'wrong':>5} {'bias_los mm':>11} "
          f"{'RMSE mm':>8} {'sqrt(trP+jit) mm':>16} {'clutter pub':>11}")
    for layout in ("triangle", "line"):
        for speed in ("slow", "normal", "fast"):
            scen = preset(layout, "walk", speed, seed=0)
            jit = scen.sensors[0].stamp_jitter_std
            rows = evaluate(simulate(scen), GroundTruth.from_scenario(scen), DetectorConfig(radius_error_var=0.0))
            legs = [r for r in rows if r.true_side >= 0]
            lab = [r for r in legs if r.side != "unknown"]
            wrong = sum(r.side != ("left", "right")[r.true_side] for r in lab)
            e2 = np.mean([r.error @ r.error for r in legs])
            exp = np.mean([np.trace(r.covariance) + (r.speed * jit) ** 2 for r in legs])
            los = np.mean([r.error @ r.line_of_sight for r in legs])
            clutter = sum(r.true_side < 0 and r.guess is not None for r in rows)
            print(f"{layout:>8} {speed:>6} {len(legs):5d} {len(lab):8d} {wrong:5d} {los*1e3:11.2f} "
                  f"{np.sqrt(e2)*1e3:8.2f} {np.sqrt(exp)*1e3:16.2f} {clutter:11d}")


def real() -> None:
    from pathlib import Path

    from leg_detector.detection.real_scans import count_pairs
    data = Path(__file__).resolve().parents[2] / "shared" / "data" / "real-scans" / "leg_tracker"
    print(f"\nreal scans ({data}), whole bags, leg_radius 0.06, noise 0.01/m, 0.05 deg")
    print(f"{'bag':>40} {'topic':>12} {'scans':>6} {'cands':>6} {'pair scans':>10} {'confident':>9}")
    for bag in sorted(data.glob("*.bag")):
        for topic, c in count_pairs(bag).items():
            print(f"{bag.name:>40} {topic:>12} {c.scans:6d} {c.candidates:6d} {c.pair_scans:10d} {c.confident:9d}")


def _best_cpu(fn, repeat: int = 7) -> float:
    """Fastest of ``repeat`` runs of ``fn()()`` (``fn`` prepares, untimed), CPU seconds."""
    best = np.inf
    for _ in range(repeat):
        run = fn()
        t0 = time.process_time()
        run()
        best = min(best, time.process_time() - t0)
    return best


def offline_split() -> None:
    """Detection of the shipped recording x 4 (three LiDARs, 36.4 s; what
    bench_gait_offline's "x 4" block detects) split by stage, CPU time, best of 7;
    baseline in the same run: the live path (a batch of one scan) on the same scans."""
    from dataclasses import replace
    from pathlib import Path

    from gait_fusion.live.published import received
    from gait_fusion.offline.pipeline import detect_all, detectors_for
    from leg_detector.detection.detector import PointBatch, detect_sensors, fitted_candidates
    from leg_detector.shared.config import SharedConfig, load_yaml_params
    from lidar_driver.recording import read_scans
    root = Path(__file__).resolve().parents[1]
    bag = root / "data" / "sim" / "triangle_normal" / "triangle_normal.mcap"
    if not bag.exists():
        return
    one = [s for _, s in read_scans(bag)]
    span = max(s.stamp for s in one) - min(s.stamp for s in one) + one[0].scan_time
    scans = [replace(s, stamp=s.stamp + k * span) for k in range(4) for s in one]
    shared = SharedConfig.from_params(load_yaml_params([root / "config" / "triangle.yaml"], "gait_fusion"))
    by: dict[str, list] = {}
    for s in scans:
        by.setdefault(s.frame_id, []).append(s)
    dets = detectors_for(shared)
    prep = {k: (dets[k], *dets[k]._usable(ss)) for k, ss in by.items()}      # detector, reasons, usable, meta
    points = {k: d._points(us, meta) for k, (d, _, us, meta) in prep.items()}
    batch = PointBatch.concatenate(list(points.values()))
    meta_all = np.concatenate([meta for *_, meta in prep.values()])
    cands = {k: d._candidates(us, meta) for k, (d, _, us, meta) in prep.items()}
    times = {k: [s.stamp + 0.5 * s.size * s.time_increment for s in us] for k, (_, _, us, _) in prep.items()}

    def labelling():
        fresh = detectors_for(shared)
        return lambda: [fresh[k]._labelled(by[k], r, cands[k], meta) for k, (_, r, _, meta) in prep.items()]

    def classify():
        fresh = detectors_for(shared)
        xys = {k: [[c[4] for c in cs] for cs in cands[k]] for k in by}
        return lambda: [[fresh[k].sides.classify(c, t) for c, t in zip(xys[k], times[k])] for k in by]

    found = labelling()()
    rows = [("usable scans, metadata", lambda: lambda: [d._usable(by[k]) for k, (d, *_) in prep.items()]),
            ("points (walkway mask)", lambda: lambda: [d._points(us, meta) for d, _, us, meta in prep.values()]),
            ("clusters, fits, gates", lambda: lambda: fitted_candidates(batch, meta_all, dets["lidar1"].config)),
            ("labelling", labelling), ("  of which classify", classify),
            ("received (gait_fusion)", lambda: lambda: [received(f) for fs in found for f in fs]),
            ("detect_sensors", lambda: (lambda fresh: lambda: detect_sensors([(fresh[k], ss) for k, ss in by.items()]))(
                detectors_for(shared))),
            ("detect_all (batched)", lambda: (lambda fresh: lambda: detect_all(scans, fresh))(detectors_for(shared)))]
    print(f"\ndetection split, shipped mcap x 4 ({len(scans)} scans, {4 * span:.1f} s), "
          f"CPU time, best of 7")
    measured = {name: _best_cpu(fn) for name, fn in rows}
    live = _best_cpu(lambda: (lambda fresh: lambda: detect_all(scans, fresh, batch=1))(detectors_for(shared)), 2)
    for name, dt in measured.items():
        print(f"  {name:26s} {dt * 1e3:7.1f} ms  {dt / len(scans) * 1e6:6.1f} us/scan")
    print(f"  {'baseline: batch of one':26s} {live * 1e3:7.1f} ms  {live / len(scans) * 1e6:6.1f} us/scan  "
          f"(batched {live / measured['detect_all (batched)']:.1f}x faster)")


if __name__ == "__main__":
    import sys
    if "--split" in sys.argv:
        offline_split()
        sys.exit()
    if "--live" in sys.argv:
        live_before_after()
        sys.exit()
    timing()
    accuracy()
    simulated()
    if "--real" in sys.argv:
        real()
