"""rplidar_timing (pure) against synthetic packet streams with known truth.

Packets p carry running index g_p of their last sample, acquired at
t0 + T g_p, received at t0 + T g_p + D + L_p with latency L_p >= 0 drawn here,
so the truth of every quantity the estimator returns is known exactly.
"""
from __future__ import annotations

import numpy as np
import pytest

from lidar_driver.rplidar.timing import MIN_SPAN, PERIOD_TOLERANCE, SampleClock, lower_envelope_fit

T0, D = 1000.0, 0.0021


def stream(period: float, seconds: float, per: int, latency: np.ndarray | None = None,
           seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    g = np.arange(per - 1, int(seconds / period), per, dtype=np.int64)
    lat = np.random.default_rng(seed).exponential(300e-6, g.size) if latency is None else latency(g.size)
    return g, T0 + period * g + D + lat, lat


def test_short_window_uses_nominal_period_and_the_least_latency() -> None:
    """Under MIN_SPAN the period is the nominal one, and the envelope's offset is
    exactly the smallest latency of the window (the line touches that packet)."""
    t = 31.25e-6
    g, rx, lat = stream(t, 0.5 * MIN_SPAN, 40)
    clock = SampleClock(t, D)
    clock.add_packets(g, rx)
    assert clock.fit.period == t
    assert clock.times(np.array([0]))[0] - T0 == pytest.approx(lat.min(), abs=1e-9)


def test_period_refined_exactly_through_zero_latency_packets() -> None:
    """A crystal 0.5 % slow; every 50th packet arrives with no latency, the others
    up to 2 ms late.  The lower hull passes through the zero-latency packets (all on
    the true line, everything else above it), so period and offset are exact."""
    true_t = 63e-6 * 1.005
    def lat(n: int) -> np.ndarray:
        out = np.random.default_rng(1).uniform(0.0, 2e-3, n)
        out[::50] = 0.0
        return out
    g, rx, _ = stream(true_t, 3 * MIN_SPAN, 96, lat)
    clock = SampleClock(63e-6, D, window=g.size)
    clock.add_packets(g, rx)
    assert clock.fit.period == pytest.approx(true_t, rel=1e-9)
    idx = np.array([0, g[-1]])
    np.testing.assert_allclose(clock.times(idx), T0 + true_t * idx, atol=1e-9)


def test_constant_latency_gives_that_offset() -> None:
    """No jitter: every packet L = 0.4 ms late; the fit is the true line shifted by 0.4 ms."""
    true_t = 254e-6 * 0.997
    g, rx, _ = stream(true_t, 3 * MIN_SPAN, 32, lambda n: np.full(n, 4e-4))
    fit = lower_envelope_fit(g, rx, 254e-6)
    assert fit.period == pytest.approx(true_t, rel=1e-9)
    assert fit.t0 - D - T0 == pytest.approx(4e-4, abs=1e-9)


def test_slope_beyond_crystal_tolerance_is_rejected() -> None:
    """A stream whose period is 3 % off the device's (beyond PERIOD_TOLERANCE) is not
    believed: the nominal period stays."""
    assert 0.03 > PERIOD_TOLERANCE
    g, rx, _ = stream(508e-6 * 1.03, 3 * MIN_SPAN, 1, lambda n: np.zeros(n))
    assert lower_envelope_fit(g, rx, 508e-6).period == 508e-6


def test_bad_input_is_rejected_with_reason() -> None:
    with pytest.raises(ValueError, match="sample period must be > 0"):
        SampleClock(0.0, D)
    with pytest.raises(ValueError, match="no packets"):
        lower_envelope_fit(np.zeros(0, np.int64), np.zeros(0), 1e-4)


@pytest.mark.parametrize("model,mode", [("A1", "Standard"), ("A1", "Express"), ("S2", "DenseBoost"),
                                        ("C1", "DenseBoost")])
def test_zero_latency_pipeline_times_within_half_a_sample(model: str, mode: str) -> None:
    """Device bytes fed to parser and assembler at exactly their due time (no
    transport latency): every bin's time is within T/2 of the acquisition time of the
    sample nearest its angle (the grid is coarser than the samples) plus the
    decoders' angle truncation (q6 + q14 + capsule increment floor) over omega, which
    biases the stamp's median; every bin of the closed room has a return."""
    from lidar_driver.rplidar.emulator.device import EmulatedDevice
    from lidar_driver.rplidar.models import PROFILES
    from lidar_driver.rplidar.scan_assembly import AssemblerConfig, ScanAssembler
    from lidar_driver.rplidar.stream import ScanStreamParser
    prof = PROFILES[model]
    m = prof.mode_named(mode)
    dev = EmulatedDevice(prof)
    parser = ScanStreamParser(sample_duration_us=max(1, round(m.us_per_sample)))
    asm = ScanAssembler(AssemblerConfig("f", range_max=m.max_distance_m), m.answer_type, m.us_per_sample * 1e-6,
                        prof.baudrate)
    parser.feed(dev._start(m, 100.0), 100.0)
    scans, truth = [], []
    while len(scans) < 6:
        for p in dev.produce_ahead(0.02):
            truth.append(p.truth)
            scans += asm.add(parser.feed(p.data, p.due))
    t = np.concatenate([x.time for x in truth])
    a = np.concatenate([x.angle_deg for x in truth])
    assert len({s.size for s in scans}) == 1
    for s in scans[1:]:
        assert np.isfinite(s.ranges).all()
        tb, th = s.sample_times(), np.mod(-np.degrees(s.angles()), 360.0)
        cand = np.clip(np.searchsorted(t, tb)[:, None] + np.arange(-64, 65)[None, :], 0, t.size - 1)
        d = np.abs((a[cand] - th[:, None] + 180.0) % 360.0 - 180.0)
        d[np.abs(t[cand] - tb[:, None]) > s.scan_time / 2] = np.inf
        err = tb - t[cand[np.arange(s.size), np.argmin(d, axis=1)]]
        truncation_deg = 1 / 64 + 96 / 65536 + 90 / 16384
        bound = m.us_per_sample * 1e-6 / 2 + truncation_deg * s.scan_time / 360.0
        assert np.max(np.abs(err)) <= bound, f"{np.max(np.abs(err)) * 1e6:.1f} us > {bound * 1e6:.1f} us"
