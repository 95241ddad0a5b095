"""gait_fusion.live.progress: a detector's progress report counts once every leg it
covers has been received, whatever the order the topics are taken in."""
from __future__ import annotations

from gait_fusion.live.progress import ProgressCounter


def test_a_report_taken_before_its_legs_waits_for_them() -> None:
    c = ProgressCounter(resync=2.0)
    assert c.report("lidar1", 1.0, {"left": 2, "right": 1}, now=0.0) == []
    assert c.leg("lidar1", "left", 0.01) == []
    assert c.leg("lidar1", "right", 0.02) == []
    assert c.leg("lidar2", "left", 0.02) == []          # another sensor's leg completes nothing
    assert c.leg("lidar1", "left", 0.03) == [("lidar1", 1.0)]
    # legs ahead of their report: it counts when it comes; of two complete, the newest
    c.leg("lidar1", "left", 0.1)
    assert c.report("lidar1", 1.1, {"left": 3, "right": 1}, now=0.1) == [("lidar1", 1.1)]
    c.report("lidar1", 1.2, {"left": 3, "right": 1}, now=0.2)
    assert c.report("lidar1", 1.3, {"left": 3, "right": 1}, now=0.3) == [("lidar1", 1.3)]


def test_counts_that_never_catch_up_are_rebased() -> None:
    """The fusion joined late (5 legs published before it subscribed): the reports wait up
    to ``resync`` s of the receive clock, then count from the counts as they stand."""
    c = ProgressCounter(resync=2.0)
    assert c.report("lidar1", 1.0, {"left": 5, "right": 5}, now=0.0) == []
    c.leg("lidar1", "left", 0.1)
    assert c.report("lidar1", 1.5, {"left": 6, "right": 5}, now=1.0) == []
    assert c.report("lidar1", 3.0, {"left": 6, "right": 5}, now=2.5) == [("lidar1", 3.0)]
    assert c.rebased == 1
    assert c.report("lidar1", 3.1, {"left": 7, "right": 5}, now=2.6) == []   # offset kept: 7 needs 2 received
    assert c.leg("lidar1", "left", 2.7) == [("lidar1", 3.1)]


def test_legs_announced_but_never_received_are_counted_per_sensor():
    """The reports say how many legs went out per side; what never came is the loss
    (3 of lidar1's 5 left legs, none of lidar2's), in flight until the data end."""
    pc = ProgressCounter(resync=1.0)
    for _ in range(2):
        pc.leg("lidar1", "left", 0.0)
    for _ in range(4):
        pc.leg("lidar2", "right", 0.0)
    pc.report("lidar1", 10.0, {"left": 5, "right": 0}, 0.1)
    pc.report("lidar2", 10.0, {"left": 0, "right": 4}, 0.1)
    assert pc.not_received() == {"lidar1": 3, "lidar2": 0}
    pc.report("lidar1", 9.0, {"left": 4, "right": 0}, 0.2)     # an older report lowers nothing
    assert pc.not_received()["lidar1"] == 3
    for _ in range(3):
        pc.leg("lidar1", "left", 0.3)
    assert pc.not_received() == {"lidar1": 0, "lidar2": 0}
