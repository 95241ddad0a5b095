"""Calibration captures from the lidar_driver simulator through the full path
(scans -> cylinder detection -> position capture), with the simulator's truth.
For tests and benchmarks; the calibration cores never import it."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from leg_detector.shared.frames import Pose2D
from leg_detector.shared.noise_model import NoiseModel
from lidar_driver.sim.raycast import measure, simulate
from lidar_driver.sim.scene import Scenario, preset
from lidar_driver.sim.truth import GroundTruth
from multi_calib.observation import CylinderObservation
from multi_calib.position_capture import BlobTimeline, CapturedPosition

PAPER_NOISE = NoiseModel(0.001, 0.001)
HARSH_NOISE = NoiseModel(0.002, 0.1)


@dataclass(frozen=True)
class SimCapture:
    """A simulated calibration session: the scenario, its captured positions and the true poses."""
    scenario: Scenario
    positions: list[CapturedPosition]
    truth: dict[str, Pose2D]
    """Every sensor's true pose in the reference frame."""

    @property
    def sensors(self) -> list[str]:
        """Names of the scenario's sensors."""
        return [s.name for s in self.scenario.sensors]

    @property
    def radius(self) -> float:
        """The configured (given) cylinder radius."""
        assert self.scenario.cylinder is not None
        return self.scenario.cylinder.radius


def capture_scenario(scenario: Scenario, noise: NoiseModel) -> SimCapture:
    """Simulate every hold window of the scenario's cylinder and capture each as one position."""
    cyl = scenario.cylinder
    if cyl is None:
        raise ValueError(f"scenario {scenario.name} has no calibration cylinder")
    timeline = BlobTimeline([s.name for s in scenario.sensors], cyl.radius, noise)
    windows = cyl.windows()
    for t0, t1 in windows:
        for scan in simulate(scenario, t0, t1):
            timeline.add(scan.frame_id, scan)
    truth = {s: Pose2D.from_sequence(p) for s, p in GroundTruth.from_scenario(scenario).extrinsics.items()}
    return SimCapture(scenario, timeline.windows(windows), truth)


def capture_preset(layout: str, noise: NoiseModel, seed: int, tape_error: float = 0.0,
                   **overrides: Any) -> SimCapture:
    """The layout's calibration preset with ``noise`` in the sensors; the real
    cylinder is ``tape_error`` larger than the configured radius."""
    true_radius = None
    if tape_error:
        true_radius = preset(layout, "calib").cylinder.radius + tape_error  # type: ignore[union-attr]
    scen = preset(layout, "calib", seed=seed, range_noise_per_m=noise.range_noise_per_m,
                  angle_noise_deg=noise.angle_noise_deg, true_radius=true_radius, **overrides)
    return capture_scenario(scen, noise)


def exact_capture(layout: str, noise: NoiseModel) -> SimCapture:
    """The layout's calibration preset captured without any noise, dropout or
    stamp jitter (every point exactly on the cylinder), with covariances from
    ``noise``; its scenario carries ``noise`` for :func:`redraw_noise`."""
    scen = preset(layout, "calib", range_noise_per_m=0.0, angle_noise_deg=0.0, dropout_prob=0.0,
                  stamp_jitter_std=0.0)
    quiet = capture_scenario(scen, noise)
    noisy = [dataclasses.replace(s, range_noise_per_m=noise.range_noise_per_m,
                                 angle_noise_deg=noise.angle_noise_deg, dropout_prob=0.0)
             for s in quiet.scenario.sensors]
    return dataclasses.replace(quiet, scenario=dataclasses.replace(quiet.scenario, sensors=noisy))


def redraw_noise(cap: SimCapture, noise: NoiseModel, rng: np.random.Generator) -> list[CapturedPosition]:
    """The same rays as ``cap`` (an :func:`exact_capture`) with fresh noise drawn
    by the simulator's own measurement model (``simulator.measure``: the ray
    leaves at bearing + dphi, the range reads d + dd), covariances from
    ``noise``; no detection, so a repetition isolates the solver.  A ray that
    the angle noise tilts off the cylinder reads the background (or nothing)
    and is dropped, as the clustering would split it off."""
    positions = []
    for pos in cap.positions:
        obs = []
        for o in pos.observations:
            bearing = np.arctan2(o.points[:, 1], o.points[:, 0])
            ranges = measure(cap.scenario, o.sensor, bearing, np.full(bearing.shape, np.mean(o.time_window)), rng)
            exact = np.hypot(o.points[:, 0], o.points[:, 1])
            hit = np.abs(ranges - exact) < cap.radius      # inf and background hits fail
            pts = ranges[hit, None] * np.column_stack((np.cos(bearing[hit]), np.sin(bearing[hit])))
            obs.append(CylinderObservation.from_points(o.sensor, o.position, pts, noise,
                                                       time_window=o.time_window, n_scans=o.n_scans))
        positions.append(CapturedPosition(pos.index, pos.window, obs))
    return positions
