"""Timeline on synthetic observation streams with known clock steps (analytic truth):
which observations are used, when the window restarts, what is named."""
import numpy as np

from gait_fusion.live.timeline import Timeline
from leg_detector.shared.observation import LegObservation

SENSORS = ("lidar1", "lidar2", "lidar3")
PERIOD = 0.1


def obs(sensor: str, t: float, side: str = "left") -> LegObservation:
    return LegObservation(sensor, side, 0.9, t, np.zeros(2), np.eye(2) * 1e-6, 20, "gls", side)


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


def test_a_new_tracks_backfill_on_one_topic_interleaved_with_the_other_is_not_a_clock_step() -> None:
    """Each sensor's right leg on time; at k = 40 every sensor's left leg starts a new
    track whose held legs (1.5 s) reach the fusion interleaved with the right leg's
    current ones and 2.6 s behind them (8 sensors draining backfill under load:
    2.0-2.6 s measured), more than the backward threshold (2.0 s).  Each stream
    is in order: nothing is named, held or restarted.  Then every sensor's clock
    steps back 3 s on both topics: one warning per sensor, counted once."""
    tl, used, sent, warnings = Timeline(), 0, 0, []
    backlog: dict[str, list[float]] = {s: [] for s in SENSORS}
    for k in range(90):
        step = -3.0 if k >= 75 else 0.0
        for j, s in enumerate(SENSORS):
            t = 100.0 + PERIOD * k + 0.03 * j
            if k == 40:
                backlog[s] = [t - 2.6 + 0.1 * i for i in range(60)]   # 1.5 s held + 1.1 s of draining
            todo = [(t + step, "right")]
            if k >= 40 and backlog[s]:
                todo.append((backlog[s].pop(0) + (step if k >= 75 else 0.0), "left"))   # one per cycle, lagging
            for stamp, side in todo:
                a = tl.admit(obs(s, stamp, side), received=100.0 + PERIOD * k)
                used, sent = used + len(a.use), sent + 1
                warnings += a.warnings
    before = [w for w in warnings if "back by 3" not in w]
    assert not before, before[:3]
    c = tl.counters()
    assert all(c[f"clock_steps_{s}"] == 1 for s in SENSORS), c
    assert sum("clock step back by 3.0" in w for w in warnings) == len(SENSORS)


def test_a_stream_catching_up_with_the_line_is_not_a_forward_step() -> None:
    """lidar2's left leg: a backfilled leg 3.5 s old is delivered late (at k = 40,
    with the line at 104 s), then 0.3 s later its current leg: the stamp jumps
    3.5 s ahead in 0.3 s of receive time, onto the line - the stream caught up,
    its clock did not step.  Nothing is named or held.  A real forward step off
    the line (lidar3 +3 s from k = 60) is still named."""
    tl, warnings, used = Timeline(), [], 0
    for k in range(80):
        for j, s in enumerate(SENSORS):
            t = 100.0 + PERIOD * k + 0.03 * j
            stamps = [(t + (3.0 if s == "lidar3" and k >= 60 else 0.0), "right")]
            if s == "lidar2" and k == 40:
                stamps.append((t - 3.5, "left"))
            if s == "lidar2" and k == 43:
                stamps.append((t, "left"))
            for stamp, side in stamps:
                a = tl.admit(obs(s, stamp, side), received=100.0 + PERIOD * k)
                warnings += a.warnings
                used += len(a.use)
    assert [w[:28] for w in warnings] == ["lidar3: clock step forward b"], warnings
    assert tl.counters()["off_timeline_lidar2"] == 0
