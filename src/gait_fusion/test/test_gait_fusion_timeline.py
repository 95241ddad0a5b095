"""Timeline on synthetic observation streams with known clock steps (analytic truth):
which observations are used, when the window restarts, what is named."""
import numpy as np

from gait_fusion.timeline import Timeline
from leg_detector.observation import LegObservation

SENSORS = ("lidar1", "lidar2", "lidar3")
PERIOD = 0.1


def obs(sensor: str, t: float) -> LegObservation:
    return LegObservation(sensor, "left", 0.9, t, np.zeros(2), np.eye(2) * 1e-6, 20, "gls", "left")


def run(step_of: dict[str, float], at: int, n: int = 80) -> tuple[Timeline, list[tuple[str, int]], list[int], list[str]]:
    """Sensors interleaved at 10 Hz (received = true time); sensor s's stamps step by
    step_of[s] from scan ``at`` on.  Returns the timeline, the (sensor, scan) used,
    the positions of the switches in the use order and the warnings."""
    tl, used, switches, warnings = Timeline(), [], [], []
    for k in range(n):
        for j, s in enumerate(SENSORS):
            t_true = 100.0 + PERIOD * k + 0.03 * j
            a = tl.admit(obs(s, t_true + (step_of.get(s, 0.0) if k >= at else 0.0)), received=t_true)
            warnings += a.warnings
            if a.switch:
                switches.append(len(used))
            used += [(o.sensor, int(round((o.t - 100.0 - 0.03 * SENSORS.index(o.sensor)) / PERIOD)) % 1000)
                     for o in a.use]
    return tl, used, switches, warnings


def test_every_clock_steps_alike_one_switch_and_nothing_of_the_new_clock_lost() -> None:
    tl, used, switches, warnings = run({s: 3.0 for s in SENSORS}, at=40)
    assert tl.switches == 1 and len(switches) == 1
    # before the switch: every observation up to the step; after it: every stepped one but
    # lidar3's single observation still on the old clock (held, then counted off the line)
    assert set(used[:switches[0]]) == {(s, k) for s in SENSORS for k in range(40)}
    after = {(s, (k - 30) % 1000) for s, k in used[switches[0]:]}
    assert after == {(s, k) for s in SENSORS for k in range(40, 80)}
    assert tl.counters()["off_timeline"] == 0
    assert sum("clock step forward by 3.0" in w for w in warnings) >= 2


def test_one_host_stepping_is_held_off_and_the_others_go_on() -> None:
    tl, used, switches, warnings = run({"lidar2": -3.0}, at=40)
    assert not switches
    assert set(used) == {(s, k) for s in SENSORS for k in range(80) if not (s == "lidar2" and k >= 40)}
    c = tl.counters()
    assert c["clock_steps_lidar2"] == 1 and c["off_timeline_lidar2"] == 40 and c["clock_steps_lidar1"] == 0
    assert abs(c["last_clock_step_s_lidar2"] + 3.0) < 1e-6
    assert len(warnings) == 1 and warnings[0].startswith("lidar2: clock step back by 3.000 s")


def test_all_sensors_silent_then_back_is_not_a_clock_step() -> None:
    """Nobody seen for 3 s (received time advances alike): no warning, nothing held."""
    tl, used, warnings = Timeline(), 0, []
    for k in list(range(30)) + list(range(60, 90)):
        for j, s in enumerate(SENSORS):
            t = 100.0 + PERIOD * k + 0.03 * j
            a = tl.admit(obs(s, t), received=t)
            used += len(a.use)
            warnings += a.warnings
    assert used == 180 and not warnings and tl.switches == 0


def test_backfill_of_a_lagging_sensor_is_used() -> None:
    """lidar2's detector is 0.8 s behind the others (a batch in a fast replay).  At
    k = 40 it publishes, after its newest leg, a backfill of legs up to 1.5 s older
    (late in its own stream); it then loses the person (k 45-59) and a new track's
    backfill comes first, in order in its own stream but 2.3 s behind the line's
    newest, more than the backward threshold.  Its own stream never stepped: every
    observation is used and nothing is named."""
    tl, used, sent, warnings = Timeline(), 0, 0, []
    for k in range(70):
        for j, s in enumerate(SENSORS):
            t = 100.0 + PERIOD * k + 0.03 * j - (0.8 if s == "lidar2" else 0.0)
            stamps = [t]
            if s == "lidar2" and k == 40:
                stamps = [t] + [t - 1.5 + 0.1 * i for i in range(15)]
            elif s == "lidar2" and 45 <= k < 60:
                stamps = []
            elif s == "lidar2" and k == 60:
                stamps = [t - 1.5 + 0.1 * i for i in range(15)] + [t]
            for stamp in stamps:
                a = tl.admit(obs(s, stamp), received=100.0 + PERIOD * k)
                used, sent = used + len(a.use), sent + 1
                warnings += a.warnings
    assert used == sent == 210 - 15 + 30 and not warnings and tl.counters()["off_timeline"] == 0
    # a sensor whose own newest is off the line (3 s behind) is still held: its clock, not a lag
    late = Timeline()
    for k in range(30):
        for j, s in enumerate(SENSORS):
            t = 100.0 + PERIOD * k + 0.03 * j - (3.0 if s == "lidar2" and k >= 20 else 0.0)
            late.admit(obs(s, t), received=100.0 + PERIOD * k)
    assert late.counters()["off_timeline_lidar2"] == 10
