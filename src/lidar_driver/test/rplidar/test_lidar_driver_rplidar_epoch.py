"""The emulator's scene clock: ``--epoch`` maps scene time 0 (a sim scene's t0)
to a given wall time, so several emulators stream one shared scene; ``--after-scene
empty`` removes the walker at the scene's end.  Truth: the simulator's own ray
cast at the scenario time each sample's wall time maps to."""
from __future__ import annotations

import numpy as np

from lidar_driver.rplidar.emulator.device import EmulatedDevice
from lidar_driver.rplidar.emulator.server import main, make_scene
from lidar_driver.rplidar.models import PROFILES
from lidar_driver.sim.scene import preset, scene_ranges

SPEC = "sim:triangle:walk:normal:0:lidar2"


def sent_samples(epoch: float, start: float, seconds: float, after: str = "hold",
                 spec: str = SPEC) -> tuple[np.ndarray, ...]:
    prof = PROFILES["A1"]
    dev = EmulatedDevice(prof, make_scene(spec, after), epoch=epoch)
    dev._start(prof.mode_named("Express"), start)
    truth = []
    while not truth or truth[-1].time[-1] < start + seconds:
        truth += [p.truth for p in dev.produce_ahead(0.04)]
    return tuple(np.concatenate([getattr(t, k) for t in truth]) for k in ("time", "angle_deg", "range_m"))


def test_two_emulators_with_one_epoch_stream_one_scene() -> None:
    """Emulators started 0.7 s apart with the same epoch: every sample's range is
    the scene at (its wall time - epoch) after t0, whenever its emulator started,
    so both see the walker where it is at that wall time (the same cast: equal
    to float rounding)."""
    sc = preset("triangle", "walk", "normal", 0)
    epoch = 1_000.0
    for start in (epoch + 3.0, epoch + 3.7):
        t, ang, r = sent_samples(epoch, start, 0.3)
        truth = scene_ranges(sc, "lidar2", -np.radians(ang), sc.t0 + (t - epoch))
        fin = np.isfinite(r)
        assert fin.sum() > 0.5 * r.size
        np.testing.assert_allclose(r[fin], truth[fin], rtol=0, atol=1e-9)   # float rounding of the times only
        # a scene clock started at each emulator's own start-up (the old behaviour) would differ
        shifted = scene_ranges(sc, "lidar2", -np.radians(ang), sc.t0 + (t - start))
        assert np.any(np.abs(shifted[fin] - r[fin]) > 0.01)


def test_after_scene_empty_removes_the_walker() -> None:
    sc = preset("triangle", "walk", "normal", 0)
    epoch = 0.0
    start = sc.duration + 0.2
    near = "sim:triangle:walk:normal:0:lidar3"   # 1.3 m from where the walker stops
    t, ang, r = sent_samples(epoch, start, 0.2, "empty", near)
    held = scene_ranges(sc, "lidar3", -np.radians(ang), sc.t0 + t)   # the walker standing at its last place
    assert np.isfinite(held).any()
    walker_rays = np.isfinite(held) & np.isfinite(r) & (np.abs(held - r) > 0.01)
    assert walker_rays.sum() >= 5   # the rays that hit the standing shins now reach the walls
    _, _, r_hold = sent_samples(epoch, start, 0.2, "hold", near)
    np.testing.assert_allclose(r_hold[np.isfinite(r_hold)], held[np.isfinite(r_hold)], rtol=0, atol=1e-9)


def test_bad_epoch_rejected_with_reason(capsys) -> None:
    assert main(["--epoch", "nan"]) == 2
    assert "--epoch" in capsys.readouterr().err
