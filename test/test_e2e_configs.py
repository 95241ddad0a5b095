"""The shipped configs describe the simulator's layouts: extrinsics = the preset's
sensor poses in the reference sensor's frame; every simulated walk's shin
centres (all speeds, several seeds) lie inside the walkway with a margin; the shared
values are the simulator's.

Tolerances: the configs store yaw to 6 decimals (1e-6 rad) and positions to
the millimetre the presets are given in; the walkway margin is one leg radius
(a shin centre closer than that to the edge would put the shin across it).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from leg_detector.detection.walkway import inside_polygon, polygon_from_flat
from lidar_driver.sim.scene import CYLINDER_RADIUS, SPEEDS, preset
from lidar_driver.sim.truth import GroundTruth

ROOT = Path(__file__).resolve().parents[1]


def shared(layout: str) -> dict:
    return yaml.safe_load((ROOT / "config" / f"{layout}.yaml").read_text())["/**"]["ros__parameters"]


@pytest.mark.parametrize("layout", ["triangle", "line"])
def test_extrinsics_are_the_presets_sensor_poses(layout: str) -> None:
    params = shared(layout)
    truth = GroundTruth.from_scenario(preset(layout, "calib"))
    assert params["sensors"] == sorted(truth.extrinsics) and params["reference_sensor"] == truth.reference_sensor
    for name, (x, y, yaw) in truth.extrinsics.items():
        cx, cy, cyaw = params["extrinsics"][name]
        assert math.hypot(cx - x, cy - y) < 1e-6, (name, (cx, cy), (x, y))
        assert abs(math.remainder(cyaw - yaw, 2 * math.pi)) < 2e-6, (name, cyaw, yaw)


@pytest.mark.parametrize("layout", ["triangle", "line"])
def test_walkway_holds_every_simulated_walk(layout: str) -> None:
    params = shared(layout)
    polygon = polygon_from_flat(params["walkway"])
    margin = params["leg_radius"]
    for speed in SPEEDS:
        for seed in (0, 1, 2):
            truth = GroundTruth.from_scenario(preset(layout, "walk", speed, seed=seed)).truth_in_reference()
            assert len(truth.contacts) >= 8
            xy = np.vstack([truth.left, truth.right])  # the whole walk: the detector gates every observation
            for dx, dy in ((margin, 0), (-margin, 0), (0, margin), (0, -margin)):
                assert inside_polygon(xy + [dx, dy], polygon).all(), (layout, speed, seed)


@pytest.mark.parametrize("layout", ["triangle", "line"])
def test_shared_values_are_the_simulators(layout: str) -> None:
    params = shared(layout)
    scenario = preset(layout, "walk")
    sensor = scenario.sensors[0]
    assert params["cylinder_radius"] == CYLINDER_RADIUS
    assert params["leg_radius"] == scenario.walker.spec.leg_radius
    assert params["range_noise_per_m"] == sensor.range_noise_per_m
    assert params["angle_noise_deg"] == sensor.angle_noise_deg
