"""A fit that fails the chi-square gate is labelled where a tracked leg is predicted
(``DetectorConfig.gate_near_person``), nowhere else.

Scans ray-cast analytically: a round room (3 m), a walker's two legs (radius 0.07 m)
passing 0.8-1.0 m from the sensor, a leg-sized post 1.5 m behind their path; range
noise 0.5 mm per m, the detector given that model.  The legs' surface
is rough (1 mm, 2 sigma of the range noise at 1 m) and the gate strict (``chi2_gate``
0.9; the robust fit's down-weighted chi-square of 15-30 returns at about 2 sigma then
fails it in about a fifth of the scans, as the X4's trousered legs at 0.4-1.4 m fail the
0.999 gate under its static noise): the walker's legs that fail it are found all the
same within 2 cm of the truth (with the rule as many as with ``chi2_gate`` 0.999), nothing
is added off them, and the post's failing fits stay out."""
from dataclasses import replace

import numpy as np

from leg_detector.detection.detector import DetectorConfig, LegDetector
from leg_detector.shared.noise_model import NoiseModel
from lidar_driver.scan import Scan

BINS, PERIOD, RADIUS, K, ROUGH = 720, 0.1, 0.07, 0.0005, 0.001
POST = np.array([0.3, 2.3])
GATE = 0.9


def _legs(t: np.ndarray) -> np.ndarray:
    """(n, 2, 2) the two leg centres at times ``t``: body at 0.8 m/s, legs +-0.25 m fore-aft at 0.9 Hz."""
    xb = -1.2 + 0.8 * t
    swing = 0.25 * np.sin(2 * np.pi * 0.9 * t)
    return np.stack((np.stack((xb + swing, np.full_like(t, 1.0)), -1),
                     np.stack((xb - swing, np.full_like(t, 0.8)), -1)), -2)


def _scan(t0: float, rng: np.random.Generator) -> Scan:
    inc = 2 * np.pi / BINS
    angle = -np.pi + inc * np.arange(BINS)
    t = t0 + np.arange(BINS) * PERIOD / BINS
    ray = np.column_stack((np.cos(angle), np.sin(angle)))
    r = np.full(BINS, 3.0)
    legs = _legs(t)
    for centre, rough in ((legs[:, 0], ROUGH), (legs[:, 1], ROUGH), (np.broadcast_to(POST, (BINS, 2)), 0.0)):
        b = (ray * centre).sum(axis=1)
        disc = b * b - (centre * centre).sum(axis=1) + RADIUS * RADIUS
        hit = (disc > 0) & (b > 0)
        near = b - np.sqrt(np.where(hit, disc, 0.0)) + rng.normal(0.0, rough, BINS)
        r = np.where(hit & (near < r), near, r)
    r = r + rng.normal(0.0, K * r)
    return Scan("s", t0, -np.pi, inc, PERIOD / BINS, PERIOD, 0.05, 10.0, r.astype(np.float32))


def _labelled(gate_near_person: bool, seed: int = 7) -> tuple[int, int, int]:
    """(observations within 2 cm of a walker leg, others off the post, observations at the post)."""
    rng = np.random.default_rng(seed)
    scans = [_scan(0.1 * j, rng) for j in range(60)]
    cfg = replace(DetectorConfig(), noise=NoiseModel(K, 0.01), noise_source="given", leg_radius=RADIUS,
                  radius_source="given", chi2_gate=GATE,
                  gate_near_person=gate_near_person)
    on = off = post = 0
    for found in LegDetector(cfg).detect_many(scans):
        for o in found.observations:
            if np.hypot(*(o.centre - POST)) < 0.05:
                post += 1
            else:
                err = float(np.min(np.hypot(*(_legs(np.array([o.t]))[0] - o.centre).T)))
                on += err < 0.02
                off += err >= 0.02
    return on, off, post


def test_gate_failed_fits_are_labelled_only_at_a_tracked_leg() -> None:
    on, off, post = _labelled(True)
    on_without, off_without, post_without = _labelled(False)
    assert on >= 1.15 * on_without, (on, on_without)    # 91 / 72 (seeds 8-10: 1.18-1.23x; 0.999 gate: 91 either way)
    assert off == off_without, (off, off_without)         # merged-leg fits, the same 4 either way
    assert post == post_without, (post, post_without)   # the post's failing fits stay out
