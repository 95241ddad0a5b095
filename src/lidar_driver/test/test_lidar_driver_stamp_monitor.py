"""StampMonitor on stamp sequences with known clock steps (analytic truth)."""
import numpy as np
import pytest

from lidar_driver.stamp_monitor import StampMonitor

PERIOD = 0.1


def feed(mon: StampMonitor, stamps: np.ndarray, received: np.ndarray) -> list:
    return [(k, e) for k, (s, r) in enumerate(zip(stamps, received)) if (e := mon.check(float(s), float(r)))]


def test_steps_are_found_with_their_size_and_the_ordering_restarts() -> None:
    """10 Hz stamps with +-1 ms jitter; the clock steps +2 s at scan 30 and -3 s at
    scan 60 while the receive clock runs on: two events, sizes within the jitter."""
    rng = np.random.default_rng(1)
    k = np.arange(100)
    received = 100.0 + PERIOD * k + rng.uniform(0, 0.001, k.size)
    stamps = 1000.0 + PERIOD * k + rng.uniform(-0.001, 0.001, k.size)
    stamps[30:] += 2.0
    stamps[60:] -= 3.0
    mon = StampMonitor("lidar2")
    events = feed(mon, stamps, received)
    assert [(i, e.kind) for i, e in events] == [(30, "forward"), (60, "backward")]
    assert events[0][1].step == pytest.approx(2.0, abs=0.004)
    assert events[1][1].step == pytest.approx(-3.0, abs=0.004)
    assert "lidar2: clock step back by 3.0" in events[1][1].describe()
    assert mon.clock_steps == 2 and mon.counts["late"] == 0


def test_swapped_stamps_are_late_and_a_silent_sensor_is_no_clock_step() -> None:
    """Pairs swapped: each second of a pair is late by one period, the ordering
    stays; a 3 s silence (both clocks advance) is not a clock step."""
    k = np.arange(60)
    stamps = 5.0 + PERIOD * k
    stamps[10:20] = stamps[10:20].reshape(-1, 2)[:, ::-1].ravel()
    stamps[40:] += 3.0                      # the sensor was silent for 3 s ...
    received = stamps - 4.0                 # ... and the receiver saw the same pause
    received[10:20] = 1.0 + PERIOD * np.arange(10, 20)
    mon = StampMonitor("lidar1")
    events = feed(mon, stamps, received)
    assert [(i, e.kind) for i, e in events] == [(i, "late") for i in (11, 13, 15, 17, 19)]
    assert all(e.step == pytest.approx(-PERIOD) for _, e in events)
    assert mon.clock_steps == 0


def test_thresholds_must_be_positive() -> None:
    with pytest.raises(ValueError):
        StampMonitor("x", 0.0, 1.0)


def test_a_late_message_then_catching_up_is_no_forward_step() -> None:
    """10 Hz on time, 3 s of silence, then one message delivered 2.0 s late (a
    backfilled leg) and the on-time stream again: its stamp jumps 2.1 s in 0.1 s
    of receive time, back to the stream's usual lead - not a step (the former
    rule, which compared with the previous message's lead, named one).  A real
    +2 s step afterwards is found with its size."""
    stamps = list(10.0 + PERIOD * np.arange(20))            # on time: received = stamp - 5
    received = [s - 5.0 for s in stamps]
    stamps.append(stamps[-1] + 3.0)                          # 3 s of silence, then a message ...
    received.append(stamps[-1] - 5.0 + 2.0)                  # ... delivered 2 s late
    stamps.append(stamps[-1] + 2.1)                          # the current one, on time
    received.append(stamps[-1] - 5.0)
    stamps += [stamps[-1] + PERIOD * (i + 1) for i in range(10)]
    received += [s - 5.0 for s in stamps[-10:]]
    stamps += [stamps[-1] + 2.0 + PERIOD * (i + 1) for i in range(10)]   # the clock steps +2 s
    received += [received[-1] + PERIOD * (i + 1) for i in range(10)]
    events = feed(StampMonitor("lidar3"), np.array(stamps), np.array(received))
    assert [(i, e.kind) for i, e in events] == [(32, "forward")]
    assert events[0][1].step == pytest.approx(2.0, abs=1e-9)
