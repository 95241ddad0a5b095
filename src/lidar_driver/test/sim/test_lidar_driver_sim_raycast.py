"""Ray casting and the scan convention against analytic geometry."""
from __future__ import annotations

import math

import numpy as np
import pytest

from lidar_driver.sim.raycast import cast_rays, scene_ranges, simulate
from lidar_driver.sim.scene import MovingCircle, Pole, Scenario, SensorSpec, Wall

T0 = 100.0


def quiet(name: str = "s", **kw: object) -> SensorSpec:
    base = dict(range_noise_per_m=0.0, angle_noise_deg=0.0, dropout_prob=0.0, stamp_jitter_std=0.0)
    base.update(kw)
    return SensorSpec(name, base.pop("x", 0.0), base.pop("y", 0.0), base.pop("yaw", 0.0), **base)  # type: ignore[arg-type]


def test_ray_hits_circle_at_known_distance() -> None:
    centre, r, b = np.array([3.0, 0.02]), 0.1, 0.02
    got = cast_rays([[0.0, 0.0]], [[1.0, 0.0]], (centre[None, :], np.array([r])), None)
    assert got[0] == pytest.approx(3.0 - math.sqrt(r * r - b * b), abs=1e-12)
    # tangent-missing ray and a ray pointing away
    miss = cast_rays([[0.0, 0.0]], [[0.0, 1.0], [-1.0, 0.0]], (centre[None, :], np.array([r])), None)
    assert np.all(np.isinf(miss))


def test_ray_hits_wall_and_nearest_object_wins() -> None:
    wall = np.array([[4.0, -5.0, 4.0, 5.0]])
    theta = np.deg2rad([0.0, 20.0, 45.0, 60.0, 120.0])
    dirs = np.column_stack((np.cos(theta), np.sin(theta)))
    got = cast_rays([[0.0, 0.0]], dirs, None, wall)
    assert got[:3] == pytest.approx(4.0 / np.cos(theta[:3]), rel=1e-12)
    assert np.all(np.isinf(got[3:]))     # 60°: passes x = 4 at y = 6.9, beyond the end; 120°: away
    both = cast_rays([[0.0, 0.0]], [[1.0, 0.0]], (np.array([[2.0, 0.0]]), np.array([0.05])), wall)
    assert both[0] == pytest.approx(1.95, abs=1e-12)


def test_far_leg_is_occluded_by_the_near_leg() -> None:
    r = 0.055
    near, far = np.array([2.0, 0.0]), np.array([2.3, 0.06])
    sensor = quiet(samples_per_turn=7200)
    scen = Scenario([sensor], "s", poles=[Pole(*near, r), Pole(*far, r)], t0=T0, duration=1.0)
    bearings = sensor.bearings()
    ranges = scene_ranges(scen, "s", bearings, np.full(bearings.shape, T0))
    # the ray aimed at the far centre passes the near centre at perpendicular distance p < r
    d = far / np.linalg.norm(far)
    p = abs(d[0] * near[1] - d[1] * near[0])
    assert p < r
    aim = scene_ranges(scen, "s", np.array([math.atan2(far[1], far[0])]), np.array([T0]))
    assert aim[0] == pytest.approx(d @ near - math.sqrt(r * r - p * p), abs=1e-9)
    # visible far-leg rays: inside the far leg's angular disc but outside the near leg's
    a = (bearings + math.pi) % (2 * math.pi) - math.pi

    def inside(c: np.ndarray) -> np.ndarray:
        half = math.asin(r / np.linalg.norm(c))
        return np.abs((a - math.atan2(c[1], c[0]) + math.pi) % (2 * math.pi) - math.pi) < half

    expect_far = inside(far) & ~inside(near)
    hit_far = np.isfinite(ranges) & (ranges > np.linalg.norm(near) + r)
    assert expect_far.sum() > 5                     # partly visible, partly hidden: a real test
    assert inside(far).sum() > expect_far.sum() + 5
    assert np.array_equal(hit_far, expect_far)


@pytest.mark.parametrize("clockwise", [True, False])
def test_each_sample_sees_the_target_where_it_is_at_its_own_time(clockwise: bool) -> None:
    # a circle crossing in front of the sensor at 3 m/s; over one 0.1 s turn it moves 0.3 m
    r, speed = 0.06, 3.0
    sensor = quiet(clockwise=clockwise, samples_per_turn=3600, phase=0.013)
    mover = MovingCircle(2.0, -0.6, 0.0, speed, r, t_ref=T0)
    scen = Scenario([sensor], "s", movers=[mover], t0=T0, duration=1.0)
    seen = 0
    for scan in simulate(scen, T0, T0 + 0.5):
        assert scan.stamp == pytest.approx(T0 + 0.013 + round((scan.stamp - T0 - 0.013) / 0.1) * 0.1, abs=1e-9)
        ok = np.isfinite(scan.ranges)
        if not ok.any():
            continue
        pts, times = scan.points()[ok], scan.sample_times()[ok]
        at_own_time = np.linalg.norm(pts - mover.centre(times), axis=1)
        at_stamp = np.linalg.norm(pts - mover.centre(np.full(times.shape, scan.stamp)), axis=1)
        assert at_own_time == pytest.approx(r, abs=1e-9)       # noise-free: exact geometry
        seen += 1
        assert np.abs(at_stamp - r).max() > 0.01               # a scan-start model would be off
    assert seen >= 2


def test_scan_convention_and_time_order() -> None:
    sensors = [quiet("a", yaw=0.7, phase=0.0), quiet("b", x=1.0, yaw=-2.0, phase=0.031, clockwise=False)]
    walls = [Wall(-3, -3, 3, -3), Wall(3, -3, 3, 3), Wall(3, 3, -3, 3), Wall(-3, 3, -3, -3)]
    scen = Scenario(sensors, "a", walls=walls, t0=T0, duration=0.55)
    scans = list(simulate(scen))
    assert [s.frame_id for s in scans] == ["a", "b"] * 5
    assert np.all(np.diff([s.stamp for s in scans]) > 0)
    for s in scans:
        spec = scen.sensor(s.frame_id)
        assert s.size == 720 and s.time_increment == pytest.approx(0.1 / 720) and s.scan_time == 0.1
        assert s.angle_increment == pytest.approx((-1 if spec.clockwise else 1) * 2 * math.pi / 720)
        # every return, placed in the world with the sensor pose, lies on the square room's walls
        c, sn = math.cos(spec.yaw), math.sin(spec.yaw)
        world = s.points() @ np.array([[c, sn], [-sn, c]]) + [spec.x, spec.y]
        assert np.all(np.isfinite(s.ranges))
        assert np.max(np.abs(world), axis=1) == pytest.approx(3.0, abs=1e-9)
