"""The presets reproduce the paper's layouts: who sees what, by ray casting."""
from __future__ import annotations

import numpy as np
import pytest

from lidar_driver.sim.raycast import simulate
from lidar_driver.sim.scene import SPEEDS, preset


def returns_near(scan, spec, centres: np.ndarray, radius: float) -> int:
    c, s = np.cos(spec.yaw), np.sin(spec.yaw)
    pts = scan.points()[scan.valid_mask()] @ np.array([[c, s], [-s, c]]) + [spec.x, spec.y]
    if centres.size == 0 or np.isnan(centres).all():
        return 0
    d = np.linalg.norm(pts[:, None, :] - centres[None, :, :], axis=2)
    return int((np.nanmin(d, axis=1) < radius + 0.02).sum())


def leg_hits(scen) -> dict[str, list[tuple[float, int]]]:
    out: dict[str, list[tuple[float, int]]] = {s.name: [] for s in scen.sensors}
    for scan in simulate(scen):
        spec = scen.sensor(scan.frame_id)
        t = scan.stamp + 0.05
        pos = scen.walker.positions(np.array([t]))
        legs = np.array([pos["left"][0], pos["right"][0]])
        out[scan.frame_id].append((t, returns_near(scan, spec, legs, 0.055 + 0.35)))  # legs move <= 0.35 m/turn
    return out


def test_triangle_every_sensor_sees_the_whole_walk() -> None:
    scen = preset("triangle", "walk", "normal")
    for name, hits in leg_hits(scen).items():
        counts = np.array([h for _, h in hits])
        assert (counts >= 2).mean() > 0.95, name


def test_line_sensors_each_cover_a_stretch_and_together_the_whole_walk() -> None:
    scen = preset("line", "walk", "normal")
    hits = leg_hits(scen)
    seen_x = {}
    for name, rows in hits.items():
        t = np.array([r[0] for r in rows])
        ok = np.array([r[1] >= 2 for r in rows])
        pos = scen.walker.positions(t)
        x = (pos["left"][:, 0] + pos["right"][:, 0]) / 2
        seen_x[name] = (x[ok].min(), x[ok].max())
        assert 0.2 < ok.mean() < 0.8, name                     # a stretch, not all of it
    lo = min(v[0] for v in seen_x.values())
    hi = max(v[1] for v in seen_x.values())
    assert lo < 0.5 and hi > 19.5
    assert seen_x["lidar2"][0] < seen_x["lidar1"][0] < seen_x["lidar3"][0]


@pytest.mark.parametrize("layout, min_sensors", [("triangle", 3), ("line", 2)])
def test_calibration_positions_are_each_seen_by_enough_sensors(layout: str, min_sensors: int) -> None:
    scen = preset(layout, "calib")
    cyl = scen.cylinder
    windows = cyl.windows()
    assert len(windows) >= 5
    seen = np.zeros((len(windows), len(scen.sensors)), dtype=int)
    in_gap = 0
    for scan in simulate(scen):
        i = scen.sensors.index(scen.sensor(scan.frame_id))
        t_a, t_b = scan.stamp, scan.stamp + scan.scan_time
        for k, ((w0, w1), p) in enumerate(zip(windows, cyl.positions)):
            if w0 <= t_a and t_b <= w1 and returns_near(scan, scen.sensors[i], np.array([p]),
                                                        cyl.radius) >= 3:
                seen[k, i] += 1
        if all(t_b < w0 or t_a > w1 for w0, w1 in windows):
            in_gap += sum(returns_near(scan, scen.sensors[i], np.array([p]), cyl.radius) for p in cyl.positions)
    per_position = (seen >= 5).sum(axis=1)            # >= 5 of the ~9 whole turns inside the 1 s hold
    assert np.all(per_position >= min_sensors), seen
    if layout == "line":
        assert np.all(per_position == 2)              # between neighbours only
    assert in_gap == 0                                # nothing there while it is carried


@pytest.mark.parametrize("speed", list(SPEEDS))
def test_preset_speeds(speed: str) -> None:
    w = preset("triangle", "walk", speed).walker
    steps = w.steps()[1:-2]
    v = np.mean([s.stride_length / s.stride_time for s in steps[1:]])
    # stride velocity: commanded speed within the 2 % CV over ~5 strides (5 standard errors ~ 5 %)
    assert v == pytest.approx(SPEEDS[speed]["speed"], rel=0.05)


def test_preset_rejects_unknown_names() -> None:
    with pytest.raises(ValueError, match="unknown layout"):
        preset("circle", "walk")
    with pytest.raises(ValueError, match="unknown preset override"):
        preset("triangle", "walk", wheels=4)
    assert preset("triangle", "walk", range_noise_per_m=0.0).sensors[1].range_noise_per_m == 0.0
    assert preset("triangle", "walk", n_strides=2).walker.spec.n_walking_steps == 4


def test_numeric_speed_and_scene_ranges_alias() -> None:
    from lidar_driver.sim import raycast as simulator
    from lidar_driver.sim import scene as sim_scene
    scen = preset("triangle", "walk", 1.2)
    assert scen.walker.spec.speed == 1.2 and scen.walker.spec.step_length == pytest.approx(0.65)
    assert preset("line", "walk", 1.0).walker.spec.step_length == pytest.approx(0.60)   # midway slow-normal
    with pytest.raises(ValueError, match="walking speed"):
        preset("triangle", "walk", 5.0)
    a = np.linspace(-np.pi, np.pi, 50)
    t = np.full(a.shape, scen.t0 + 3.0)
    assert np.array_equal(sim_scene.scene_ranges(scen, "lidar2", a, t), simulator.scene_ranges(scen, "lidar2", a, t))
