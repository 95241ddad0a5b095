"""detection.scene_motion against an analytic scene: a round room of radius 4 m seen by a
360-bin sensor with 5 mm range noise, still (a walker's two legs covering a few bins) or
carried at 0.5 m/s at 10 Hz (every wall range changes by up to 5 cm a scan)."""
import numpy as np

from leg_detector.detection.scene_motion import STILL_SHARE, WINDOW, SceneMotion, still_share

BEARINGS = np.radians(np.arange(360.0))
ROOM = 4.0


def room_ranges(position: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Ranges from ``position`` to the room's wall along every bearing, with noise."""
    u = np.column_stack((np.cos(BEARINGS), np.sin(BEARINGS)))
    pu = u @ position
    r = -pu + np.sqrt(pu ** 2 - position @ position + ROOM ** 2)
    return r + rng.normal(0.0, 0.005, r.shape)


def test_a_still_sensor_sees_a_still_scene_with_a_walker_in_it() -> None:
    rng = np.random.default_rng(0)
    scene = SceneMotion()
    for k in range(40):
        r = room_ranges(np.zeros(2), rng)
        legs = (40 + k) % 360
        r[legs:legs + 6] = 1.5 + 0.05 * np.sin(k)      # the walker's legs move across a few bins
        assert not scene.update(r)
    assert still_share(room_ranges(np.zeros(2), rng), room_ranges(np.zeros(2), rng)) > 0.99


def test_a_carried_sensor_sees_the_scene_move_and_stopping_makes_it_still() -> None:
    rng = np.random.default_rng(1)
    scene = SceneMotion()
    position = np.array([-1.0, 0.0])
    moving = []
    for _ in range(WINDOW + 4):
        position = position + [0.05, 0.0]
        moving.append(scene.update(room_ranges(position, rng)))
    assert not moving[0] and all(moving[WINDOW // 2 + 1:]), moving   # the median turns once half the window moved
    share = still_share(room_ranges(position, rng), room_ranges(position + [0.05, 0.0], rng))
    assert share < STILL_SHARE, share           # ~0.41 analytically: |0.05 cos(theta)| < 0.03
    for _ in range(WINDOW):
        scene.update(room_ranges(position, rng))
    assert not scene.moving


def test_returns_outside_the_sensors_range_are_no_evidence() -> None:
    rng = np.random.default_rng(2)
    scene = SceneMotion()
    for k in range(WINDOW + 2):
        r = room_ranges(np.array([0.05 * k, 0.0]), rng)
        r[::2] = 0.0                                   # a driver's "no return": equal, but not still
        scene.update(r, range_min=0.1, range_max=10.0)
    assert scene.moving
