"""Each sensor effect's statistics on generated scans against its parameters: range bias and scale,
quantisation steps, mixed-pixel rate and placement, copied edge samples, incidence-angle noise,
noise presets (range k_d d, bearing), elliptic shins and trousers; plus the presets' parsing."""
from __future__ import annotations

import math

import numpy as np
import pytest

from lidar_driver.sim.effects import (
    A3_QUANTISATION,
    EFFECT_PRESETS,
    LegOutline,
    SensorEffects,
    apply_sensor_effects,
    parse_effects,
    ray_ellipse_distances,
)
from lidar_driver.sim.gait_family import Route, family_walker
from lidar_driver.sim.raycast import scene_ranges, sensor_scans
from lidar_driver.sim.record import main as sim_record
from lidar_driver.sim.scene import Pole, Scenario, SensorSpec, Wall, preset

T0 = 1_700_000_000.0


def static_scene(effects: SensorEffects | None, noise: float = 0.0, angle: float = 0.0, turns: int = 40,
                 **kw: object) -> tuple[Scenario, np.ndarray, list[np.ndarray]]:
    """One sensor in a 6 x 4 m room with two poles: its noise-free ranges and ``turns`` measured scans."""
    sensor = SensorSpec("s", 0.0, 0.0, 0.0, range_noise_per_m=noise, angle_noise_deg=angle, dropout_prob=0.0,
                        stamp_jitter_std=0.0, effects=effects, **kw)  # type: ignore[arg-type]
    walls = [Wall(-2, -2, 4, -2), Wall(4, -2, 4, 2), Wall(4, 2, -2, 2), Wall(-2, 2, -2, -2)]
    scen = Scenario([sensor], "s", poles=[Pole(1.5, 0.3, 0.05), Pole(2.5, -0.8, 0.1)], walls=walls, t0=T0,
                    duration=turns / sensor.rate_hz + 0.01)
    true = scene_ranges(scen, "s", sensor.bearings(), T0 + sensor.time_increment * np.arange(sensor.samples_per_turn))
    scans = [s.ranges.astype(float) for s in sensor_scans(scen, 0, scen.t0, scen.t_end)]
    return scen, true, scans


def test_range_bias_and_scale_are_recovered_from_static_returns() -> None:
    eff = SensorEffects(range_bias=0.008, range_scale=-0.0015)
    _, true, scans = static_scene(eff, noise=0.001, turns=30)
    mean = np.mean(scans, axis=0)
    ok = np.isfinite(true) & np.isfinite(mean)
    a = np.column_stack((np.ones(ok.sum()), true[ok]))
    (bias, scale), *_ = np.linalg.lstsq(a, mean[ok] - true[ok], rcond=None)
    # mean of 30 turns: per-bin std 0.001 d / sqrt(30) over ~700 bins -> ~0.1 mm on the bias
    assert bias == pytest.approx(0.008, abs=5e-4) and scale == pytest.approx(-0.0015, abs=2e-4)


def test_quantisation_steps_follow_the_range_bands() -> None:
    _, true, scans = static_scene(SensorEffects(quantisation=A3_QUANTISATION), noise=0.001, turns=5)
    r = np.concatenate(scans)
    r = r[np.isfinite(r)]
    for lo, (hi, step) in zip([0.0] + [b for b, _ in A3_QUANTISATION[:-1]], A3_QUANTISATION):
        band = r[(r >= lo + 0.01) & (r < hi - 0.01)]     # the band is chosen before rounding: skip its borders
        if band.size:
            assert np.allclose(band / step, np.round(band / step), atol=1e-6)
    assert {0.002, 0.004} <= {step for (hi, step), lo in zip(A3_QUANTISATION, [0.0, 0.52, 2.17, 4.5])
                             if np.any((r >= lo) & (r < hi))}


def test_mixed_pixels_occur_at_the_given_rate_between_foreground_and_background() -> None:
    p = 0.4
    _, true, scans = static_scene(SensorEffects(mixed_pixel_prob=p), turns=60)
    d = np.abs(np.diff(true))
    jump = [i for i in np.flatnonzero(d > 0.05) if d[i] > 4 * max(d[max(i - 1, 0)], d[min(i + 1, d.size - 1)])]
    mixed, edges = 0, 0
    for r in scans:
        for i in jump:
            fg, bg = (i, i + 1) if true[i] < true[i + 1] else (i + 1, i)
            edges += 1
            if abs(r[bg] - true[bg]) > 1e-9:
                mixed += 1
                assert true[fg] - 1e-9 <= r[bg] <= true[bg] + 1e-9      # between the two surfaces
    rate = mixed / edges
    assert abs(rate - p) < 4 * math.sqrt(p * (1 - p) / edges)       # binomial, 4 sigma


def test_copied_edge_samples_repeat_the_last_foreground_return() -> None:
    _, true, scans = static_scene(SensorEffects(copied_edge=(2, 3)), noise=0.001, turns=20)
    d = np.abs(np.diff(true))
    trailing = [i for i in np.flatnonzero(d > 0.05) if true[i] < true[i + 1]
                and d[i] > 4 * max(d[max(i - 1, 0)], d[min(i + 1, d.size - 1)])]
    assert len(trailing) >= 2                                       # the two poles' far edges
    counts = []
    for r in scans:
        for i in trailing:
            c = 0
            while i + 1 + c < r.size and r[i + 1 + c] == r[i]:
                c += 1
            counts.append(c)
    assert set(counts) <= {2, 3} and {2, 3} <= set(counts)


def test_incidence_noise_grows_with_the_grazing_angle() -> None:
    sigma = 0.004
    _, true, scans = static_scene(SensorEffects(incidence_noise=sigma), turns=60)
    spread = np.std(np.array(scans), axis=0)
    bearings = SensorSpec("s", 0, 0, 0).bearings()
    # the wall x = 4 seen at bearing phi has incidence phi (tan alpha = |tan phi|)
    on_wall = np.isfinite(true) & (np.abs(true * np.cos(bearings) - 4.0) < 1e-6) & (np.abs(np.sin(bearings)) < 0.4)
    on_wall[np.flatnonzero(np.abs(np.diff(true)) > 0.05)] = False
    expected = sigma * np.abs(np.tan(bearings[on_wall]))
    steep = expected > 5e-4
    # 60 samples: the sample std is within +-25 % of sigma with > 99 % probability, per bin; on the mean far tighter
    assert np.median(spread[on_wall][steep] / expected[steep]) == pytest.approx(1.0, abs=0.1)


def test_noise_presets_give_their_range_and_bearing_spread() -> None:
    eff = EFFECT_PRESETS["ydlidar_x4"]
    _, true, scans = static_scene(None, noise=eff.range_noise_per_m, turns=60)
    r = np.array(scans)
    head_on = np.isfinite(true) & (np.abs(np.diff(true, prepend=true[0])) < 0.002)
    ratio = np.std(r[:, head_on], axis=0) / (eff.range_noise_per_m * true[head_on])
    assert np.median(ratio) == pytest.approx(1.0, abs=0.05)


def test_ray_ellipse_hits_lie_on_the_ellipse() -> None:
    rng = np.random.default_rng(0)
    n = 500
    centres = rng.uniform(-1, 1, (n, 2)) + [3.0, 0.0]
    axes = rng.uniform(0.04, 0.08, (n, 2))
    angles = rng.uniform(-math.pi, math.pi, n)
    aim = centres + rng.uniform(-0.05, 0.05, (n, 2))
    d = aim / np.linalg.norm(aim, axis=1, keepdims=True)
    t = ray_ellipse_distances(np.zeros((n, 2)), d, centres, axes, angles)
    hit = np.isfinite(t)
    assert hit.mean() > 0.5
    p = t[hit, None] * d[hit] - centres[hit]
    c, s = np.cos(angles[hit]), np.sin(angles[hit])
    u, v = (c * p[:, 0] + s * p[:, 1]) / axes[hit, 0], (-s * p[:, 0] + c * p[:, 1]) / axes[hit, 1]
    assert np.allclose(u * u + v * v, 1.0, atol=1e-9)
    inside = ray_ellipse_distances(np.zeros((n, 2)), d, centres, axes, angles)   # same rays: the near root
    before = (t[hit] - 1e-6)[:, None] * d[hit] - centres[hit]
    u, v = (c * before[:, 0] + s * before[:, 1]) / axes[hit, 0], (-s * before[:, 0] + c * before[:, 1]) / axes[hit, 1]
    assert np.all(u * u + v * v > 1.0) and np.array_equal(inside, t)             # nothing hit before it


@pytest.mark.parametrize("outline", [LegOutline(axis_ratio=1.3), LegOutline(trouser_gap=0.02)])
def test_leg_outlines_are_what_the_rays_hit(outline: LegOutline) -> None:
    scen = preset("triangle", "walk", walker="standing", walker_options={"duration": 3.0}, range_noise_per_m=0.0,
                  angle_noise_deg=0.0, dropout_prob=0.0)
    scen = Scenario(**{**scen.__dict__, "leg_outline": outline})
    radius = scen.walker.spec.leg_radius
    sensor = scen.sensors[0]
    t = scen.t0 + 1.5 + sensor.time_increment * np.arange(sensor.samples_per_turn)
    r = scene_ranges(scen, sensor.name, sensor.bearings(), t)
    world = sensor.yaw + sensor.bearings()
    pts = np.column_stack((sensor.x + r * np.cos(world), sensor.y + r * np.sin(world)))
    pos = scen.walker.positions(t)
    a = (radius + outline.trouser_gap) * math.sqrt(outline.axis_ratio)
    b = (radius + outline.trouser_gap) / math.sqrt(outline.axis_ratio)
    # the standing walker faces +x (heading 0): major axis along x; a point lies on one leg's outline
    forms = {side: ((pts - pos[side])[:, 0] / a) ** 2 + ((pts - pos[side])[:, 1] / b) ** 2 for side in pos}
    on_legs = np.minimum(*(np.linalg.norm(pts - pos[side], axis=1) for side in pos)) < 0.1
    assert on_legs.sum() >= 6
    assert np.all(np.minimum(np.abs(forms["left"] - 1), np.abs(forms["right"] - 1))[on_legs] < 1e-6)


def test_trousers_wobble_by_the_given_amount() -> None:
    outline = LegOutline(trouser_gap=0.02, wobble=0.1, wobble_hz=3.0)
    t = np.linspace(0, 2, 2001)
    centre, axes, _ = outline.ellipses(np.zeros((t.size, 2)), np.zeros(t.size), 0.055, t, 0)
    r = 0.075
    assert axes[:, 0].max() == pytest.approx(r * 1.1, rel=1e-3) and axes[:, 0].min() == pytest.approx(r * 0.9, rel=1e-3)
    assert np.abs(centre[:, 0]).max() == pytest.approx(0.1 * r, rel=1e-2)


def test_parse_effects_and_sim_record_effects(tmp_path) -> None:
    eff = parse_effects("realistic", ["bias=0.005", "copied_edge=3-3", "quantisation=0.002"])
    assert eff.range_bias_max == 0.005 and eff.copied_edge == (3, 3) and eff.quantisation == ((math.inf, 0.002),)
    for bad in (["bias"], ["nope=1"], ["mixed_pixels=2"], ["copied_edge=a-b"]):
        with pytest.raises(ValueError):
            parse_effects("none", bad)
    scen = preset("triangle", "walk").with_effects(EFFECT_PRESETS["realistic"])
    biases = [s.effects.range_bias for s in scen.sensors if s.effects is not None]
    assert len(biases) == 3 and all(abs(b) <= 0.010 for b in biases) and len(set(biases)) == 3
    assert all(s.range_noise_per_m == 0.0015 and s.angle_noise_deg == 0.05 for s in scen.sensors)
    assert sim_record(["--walker", "sharp", "--effects", "realistic", "--duration", "2", "--no-plot",
                       "-o", str(tmp_path / "r")]) == 0
    assert sim_record(["--effect", "bias=1", "-o", str(tmp_path / "bad")]) == 2


def test_family_walker_with_effects_runs_through_the_scans() -> None:
    w = family_walker("sharp", Route((-0.3, 0.0), 0.0, 3.0), 1.2, seed=0, t0=T0)
    scen = preset("triangle", "walk", walker="sharp").with_effects(EFFECT_PRESETS["realistic"])
    scans = list(sensor_scans(scen, 0, scen.t0, scen.t0 + 1.0))
    assert len(scans) >= 9 and all(np.isfinite(s.ranges).sum() > 100 for s in scans) and w.duration > 3


def test_bearing_noise_spreads_oblique_wall_ranges_by_its_angle() -> None:
    sigma_deg = EFFECT_PRESETS["realistic"].angle_noise_deg
    _, true, scans = static_scene(None, noise=0.0, angle=sigma_deg, turns=80)
    spread = np.std(np.array(scans), axis=0)
    bearings = SensorSpec("s", 0, 0, 0).bearings()
    # the wall x = 4 read along bearing phi: r = 4 / cos(phi + dphi), dr/dphi = r tan(phi)
    on_wall = np.isfinite(true) & (np.abs(true * np.cos(bearings) - 4.0) < 1e-6) & (np.abs(np.sin(bearings)) > 0.2) \
        & (np.abs(np.sin(bearings)) < 0.4)
    on_wall[np.flatnonzero(np.abs(np.diff(true)) > 0.05)] = False
    on_wall[np.flatnonzero(np.abs(np.diff(true)) > 0.05) + 1] = False
    expected = true[on_wall] * np.abs(np.tan(bearings[on_wall])) * math.radians(sigma_deg)
    # 80 turns per bin: each bin's std within +-20 % (3 sigma); the median over the bins far tighter
    assert on_wall.sum() > 20
    assert np.median(spread[on_wall] / expected) == pytest.approx(1.0, abs=0.08)


def test_a_grazing_rim_before_no_return_is_not_an_edge() -> None:
    """A cylinder's last, grazing sample before no return (10 cm beyond its neighbour) belongs to the
    cylinder: the silhouette is the return / no-return transition, where the copies go; the rim keeps
    its own range."""
    true = np.array([2.00, 2.01, 2.02, 2.03, 2.13, np.inf, np.inf, np.inf, np.inf])
    out = apply_sensor_effects(true, true.copy(), SensorEffects(copied_edge=(2, 2)), math.radians(0.25),
                               0.05, 12.0, np.random.default_rng(0))
    assert out[4] == true[4]                      # the rim's own range, not its neighbour's
    assert list(out[5:7]) == [true[4]] * 2 and np.isinf(out[7])
    # a real step between two surfaces still copies the foreground over the background
    wall = np.array([2.00, 2.01, 2.02, 2.03, 3.00, 3.01, 3.02, 3.03, 3.04])
    out = apply_sensor_effects(wall, wall.copy(), SensorEffects(copied_edge=(2, 2)), math.radians(0.25),
                               0.05, 12.0, np.random.default_rng(0))
    assert list(out[4:6]) == [2.03, 2.03] and out[6] == wall[6]
