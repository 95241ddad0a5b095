"""A far cylinder under harsh noise (angle 0.1 deg, range 0.002 d) is kept: the
radius gate follows the free-radius fit's own uncertainty (noise model and point
count), against the simulator's truth; a pole of another radius at the same range
is still refused."""
from __future__ import annotations

import math

import numpy as np

from lidar_driver.sim.raycast import simulate
from lidar_driver.sim.scene import Cylinder, Pole, Scenario, SensorSpec
from multi_calib.cylinder_detection import (
    Candidate,
    DetectionParams,
    detect_cylinder,
    fit_circle_free,
    judge_track,
    link_tracks,
)
from multi_calib.position_capture import BlobTimeline
from multi_calib.testing.sim_capture import HARSH_NOISE

T0 = 1_700_000_000.0
RADIUS = 0.10
# two sensors 8.4 m apart facing each other; every position 3.9-4.5 m from both (the line
# procedure's limit), where 0.1 deg of angle noise is 7 mm across the beam and the cylinder
# gets ~5 points per turn
POSITIONS = ((4.2, 0.3), (4.0, -0.4), (4.4, 0.9), (4.2, -1.1), (3.9, 0.5), (4.5, -0.1))


def _scenario(seed: int, cylinder: Cylinder | None = None, poles: list[Pole] | None = None) -> Scenario:
    kw = dict(range_noise_per_m=HARSH_NOISE.range_noise_per_m, angle_noise_deg=HARSH_NOISE.angle_noise_deg,
              range_max=8.0)
    sensors = [SensorSpec("lidar1", 0.0, 0.0, 0.1, **kw), SensorSpec("lidar2", 8.4, 0.0, math.pi - 0.1,
                                                                      phase=0.05, **kw)]
    end = cylinder.t_end if cylinder else T0 + 1.5
    return Scenario(sensors, "lidar1", cylinder=cylinder, poles=poles or [], t0=T0, duration=end - T0 + 0.5,
                    seed=seed)


def test_far_cylinder_kept_and_radius_sd_honest():
    """Every (position, sensor) at 3.9-4.5 m is kept in 2 recordings (24 fits), and the
    gate's sd is honest: the RMS of (fit radius - true radius) / sd is near 1 (within
    0.5-2 for 24 fits; the model is ~20 % optimistic at range: 1.21 over 192 fits).
    Losses are rare at this range with either gate (none of 192 fits with the old fixed
    8-16 mm gate either; 2 of 360 at 4.4-5.0 m, |r - r0| = 24 and 21 mm): this checks that
    the sd-based gate keeps the positions the line procedure asks for."""
    params = DetectionParams()
    z, lost = [], []
    for seed in (1, 10):
        cyl = Cylinder(RADIUS, POSITIONS, t_start=T0 + 0.5)
        scen = _scenario(seed, cyl)
        tl = BlobTimeline(["lidar1", "lidar2"], RADIUS, HARSH_NOISE)
        for scan in simulate(scen):
            tl.add(scan.frame_id, scan)
        for k, (t0, t1) in enumerate(cyl.windows()):
            for sensor in ("lidar1", "lidar2"):
                tracks = [tr for tr in link_tracks(tl.in_window(sensor, t0, t1), params.link_gate, params.max_gap)
                          if len(tr) >= params.min_scans]
                verdicts = [judge_track(tr, RADIUS, params) for tr in tracks]
                kept = [v for v in verdicts if isinstance(v, Candidate)]
                if len(kept) != 1:
                    lost.append((seed, k, sensor, verdicts))
                    continue
                cand = kept[0]
                _, r, sd = fit_circle_free(cand.points, cand.centre, RADIUS, covariances=cand.covariances)
                z.append((r - RADIUS) / sd)
    assert not lost, lost
    rms = float(np.sqrt(np.mean(np.square(z))))
    assert 0.5 < rms < 2.0, (rms, z)


def test_pole_of_other_radius_refused_at_the_far_range():
    """A 6 cm pole 4.7 m away (40 mm off the cylinder radius: about 5 sd of its fit there,
    refused by the radius gate, not by the scan count)."""
    for seed in (1, 2):
        scen = _scenario(seed, poles=[Pole(4.7, 0.3, 0.06)])
        scans = [s for s in simulate(scen, T0, T0 + 1.0) if s.frame_id == "lidar1"]
        det = detect_cylinder(scans, RADIUS, HARSH_NOISE)
        assert not det.candidates, det.candidates
        assert any("has radius 0.0" in r for r in det.rejections), det.rejections


def test_small_far_pole_not_taken_for_the_cylinder():
    """The triangle room's 5 cm pole, 4.4 m from lidar1 under harsh noise, fits as a 7.2 cm
    circle (few points, grazing rays): 28 mm off, within 6 sd of its fit, so only the widest
    gate (max_radius_tolerance) keeps it out.  Every sensor must then find exactly the
    cylinder at position 2, at its true place (within 5 cm; the cylinder and the pole are
    4.6 m apart)."""
    from lidar_driver.sim.scene import preset
    from multi_calib.position_capture import capture_position

    scen = preset("triangle", "calib", seed=5, range_noise_per_m=HARSH_NOISE.range_noise_per_m,
                  angle_noise_deg=HARSH_NOISE.angle_noise_deg)
    t0, t1 = scen.cylinder.windows()[2]
    scans: dict[str, list] = {s.name: [] for s in scen.sensors}
    for scan in simulate(scen, t0, t1):
        scans[scan.frame_id].append(scan)
    pos = capture_position(2, scans, RADIUS, HARSH_NOISE)
    assert sorted(pos.sensors) == ["lidar1", "lidar2", "lidar3"], pos.notes
    truth = np.array(scen.cylinder.positions[2])
    for obs in pos.observations:
        spec = scen.sensor(obs.sensor)
        rot = np.array([[math.cos(spec.yaw), -math.sin(spec.yaw)], [math.sin(spec.yaw), math.cos(spec.yaw)]])
        world = obs.points @ rot.T + (spec.x, spec.y)
        assert np.hypot(*(np.median(world, axis=0) - truth)) < RADIUS + 0.05, obs.sensor
