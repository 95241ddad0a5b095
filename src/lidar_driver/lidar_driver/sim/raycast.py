"""Ray-cast several spinning 2-D LiDARs over a scenario and yield LaserScans in
the project convention (lidar_driver.scan): samples in acquisition order,
stamp = time of the first sample (+ jitter), sample i taken at
stamp + i*time_increment, angle_increment < 0 for a clockwise (upright) sensor.

Each sample is cast at its own time, so a moving leg is seen where it is when
the ray passes.  Noise per the paper §IV-A (eq. 1-3): the ray leaves at the
nominal bearing + dphi, dphi ~ N(0, R_phi), and the range reads d + dd,
dd ~ N(0, (k_d d)^2); dropouts and returns outside [range_min, range_max]
read inf.
"""
from __future__ import annotations

import heapq
from collections.abc import Iterator

import numpy as np

from lidar_driver.geometry import ray_circle_distances, ray_segment_distances
from lidar_driver.scan import Scan
from lidar_driver.sim.effects import apply_sensor_effects, ray_ellipse_distances
from lidar_driver.sim.scene import Scenario, SensorSpec

_TURNS_PER_BATCH = 10


def cast_rays(origins: np.ndarray, directions: np.ndarray,
              circles: tuple[np.ndarray, np.ndarray] | None = None,
              segments: np.ndarray | None = None) -> np.ndarray:
    """Nearest hit along each ray: origins (n, 2), unit directions (n, 2),
    circles = (centres (m, 2) or (n, m, 2), radii (m,)), segments (k, 4).
    Returns (n,) ranges, inf where nothing is hit."""
    origins = np.atleast_2d(np.asarray(origins, dtype=float))
    directions = np.atleast_2d(np.asarray(directions, dtype=float))
    if origins.shape[0] == 1 and directions.shape[0] > 1:
        origins = np.broadcast_to(origins, directions.shape)
    best = np.full(directions.shape[0], np.inf)
    if circles is not None and len(circles[1]):
        best = np.minimum(best, ray_circle_distances(origins, directions, np.asarray(circles[0], float),
                                                     np.asarray(circles[1], float)).min(axis=1))
    if segments is not None and len(segments):
        best = np.minimum(best, ray_segment_distances(origins, directions,
                                                      np.asarray(segments, float).reshape(-1, 4)).min(axis=1))
    return best


def scene_ranges(scenario: Scenario, sensor_name: str, angles_rad: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Noise-free ranges seen by ``sensor_name`` along sensor-frame REP-103
    bearings ``angles_rad``, each ray cast at its own time (inf = no hit; no
    range limits applied)."""
    sensor = scenario.sensor(sensor_name)
    angles = np.asarray(angles_rad, dtype=float)
    times = np.broadcast_to(np.asarray(times, dtype=float), angles.shape)
    world = sensor.yaw + angles
    directions = np.column_stack((np.cos(world), np.sin(world)))
    origin = np.array([[sensor.x, sensor.y]])
    outline = scenario.leg_outline
    if outline is None or scenario.walker is None:
        return cast_rays(origin, directions, scenario.circles_at(times), scenario.segments())
    best = cast_rays(origin, directions, scenario.circles_at(times, legs=False), scenario.segments())
    pos, headings = scenario.walker.positions(times), scenario.leg_headings(times)
    origins = np.broadcast_to(origin, directions.shape)
    for leg, side in enumerate(("left", "right")):
        centre, axes, angle = outline.ellipses(pos[side], headings[side], scenario.walker.spec.leg_radius, times, leg)
        best = np.minimum(best, ray_ellipse_distances(origins, directions, centre, axes, angle))
    return best


def apply_range_model(true_ranges: np.ndarray, sensor: SensorSpec, rng: np.random.Generator) -> np.ndarray:
    """Range noise R_d = k_d * d (paper §IV-A), dropouts, and inf outside [range_min, range_max]."""
    r = np.asarray(true_ranges, dtype=float)
    finite = np.isfinite(r)
    noisy = np.where(finite, r + sensor.range_noise_per_m * np.where(finite, r, 0.0) * rng.standard_normal(r.shape),
                     np.inf)
    dropped = rng.random(r.shape) < sensor.dropout_prob
    with np.errstate(invalid="ignore"):
        bad = dropped | ~(noisy >= sensor.range_min) | ~(noisy <= sensor.range_max)
    return np.where(bad, np.inf, noisy)


def measure(scenario: Scenario, sensor_name: str, angles_rad: np.ndarray, times: np.ndarray,
            rng: np.random.Generator) -> np.ndarray:
    """What the sensor reports along nominal bearings ``angles_rad`` at ``times``:
    the ray leaves at bearing + dphi (R_phi), then the range model applies."""
    sensor = scenario.sensor(sensor_name)
    angles = np.asarray(angles_rad, dtype=float)
    dphi = np.deg2rad(sensor.angle_noise_deg) * rng.standard_normal(angles.shape)
    return apply_range_model(scene_ranges(scenario, sensor_name, angles + dphi, times), sensor, rng)


def turn_rng(scenario: Scenario, sensor_index: int, turn: int) -> np.random.Generator:
    """Noise generator of one sensor turn: the same scan whatever the time window asked for."""
    return np.random.default_rng([scenario.seed, sensor_index, turn])


def turn_start(scenario: Scenario, sensor: SensorSpec, turn: int) -> float:
    """True time of the first sample of ``turn`` (before stamp jitter)."""
    return scenario.t0 + sensor.phase + turn * sensor.scan_time


def _turn_range(scenario: Scenario, sensor: SensorSpec, t_start: float, t_end: float) -> range:
    period = sensor.scan_time
    first = int(np.ceil((t_start - scenario.t0 - sensor.phase) / period - 1e-9))
    last = int(np.floor((t_end - scenario.t0 - sensor.phase - period) / period + 1e-9))
    return range(max(first, 0), last + 1)


def sensor_scans(scenario: Scenario, sensor_index: int, t_start: float, t_end: float) -> Iterator[Scan]:
    """Scans of one sensor whose whole turn lies in [t_start, t_end], in order."""
    sensor = scenario.sensors[sensor_index]
    n = sensor.samples_per_turn
    bearings = sensor.bearings()
    offsets = sensor.time_increment * np.arange(n)
    turns = _turn_range(scenario, sensor, t_start, t_end)
    for b0 in range(0, len(turns), _TURNS_PER_BATCH):
        batch = turns[b0:b0 + _TURNS_PER_BATCH]
        rngs = [turn_rng(scenario, sensor_index, j) for j in batch]
        starts = np.array([turn_start(scenario, sensor, j) for j in batch])
        jitter = np.array([sensor.stamp_jitter_std * g.standard_normal() for g in rngs])
        dphi = np.deg2rad(sensor.angle_noise_deg) * np.stack([g.standard_normal(n) for g in rngs])
        times = starts[:, None] + offsets[None, :]
        true = scene_ranges(scenario, sensor.name, (bearings[None, :] + dphi).ravel(), times.ravel())
        true = true.reshape(len(batch), n)
        for row, g, t_first, jit, j in zip(true, rngs, starts, jitter, batch):
            ranges = apply_range_model(row, sensor, g)
            if sensor.effects is not None:
                ranges = apply_sensor_effects(row, ranges, sensor.effects, sensor.angle_increment, sensor.range_min,
                                              sensor.range_max, np.random.default_rng([scenario.seed, sensor_index,
                                                                                       j, 14]))
            yield Scan(frame_id=sensor.name, stamp=float(t_first + jit), angle_min=float(bearings[0]),
                       angle_increment=sensor.angle_increment, time_increment=sensor.time_increment,
                       scan_time=sensor.scan_time, range_min=sensor.range_min, range_max=sensor.range_max,
                       ranges=ranges, intensities=np.where(np.isfinite(ranges), 47.0, 0.0).astype(np.float32))


def simulate(scenario: Scenario, t_start: float | None = None, t_end: float | None = None) -> Iterator[Scan]:
    """All sensors' scans over [t_start, t_end] (default: the whole scenario),
    merged in stamp order."""
    lo = scenario.t0 if t_start is None else float(t_start)
    hi = scenario.t_end if t_end is None else float(t_end)
    if hi < lo:
        raise ValueError(f"simulate: t_end {hi} is before t_start {lo}")
    streams = [sensor_scans(scenario, i, lo, hi) for i in range(len(scenario.sensors))]
    return heapq.merge(*streams, key=lambda s: s.stamp)
