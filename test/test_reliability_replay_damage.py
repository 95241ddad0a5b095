"""A replay of a damaged (truncated, corrupted) recording in the live graph
(real processes, real DDS): the replay publishes every intact scan and exits 1;
gait_graph keeps the consumers up for the fusion's final flush, then stops and
exits non-zero naming the source and the damage.  Every step before the damage
is delivered, checked against the simulator truth."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from e2e_support import SHIPPED, pair_steps  # noqa: E402
from reliability_replay import corrupted, run_graph, truncated  # noqa: E402

from lidar_driver.sim.truth import GroundTruth  # noqa: E402

pytestmark = pytest.mark.slow

MATCH_DT = 0.15     # a quarter of a step time (0.54 s): pairs contacts unambiguously (as test_e2e_replay)
SETTLE = 0.7        # s: a contact is a speed minimum; it is certain once the stance after it (~0.65 s
                    # of a 1.08 s stride at 60 % stance) is in the data, so contacts this long before
                    # the damage must all be found


def delivered_before(t_last: float, steps: list[dict]) -> None:
    """Every true contact SETTLE before the last intact scan has its step (the gait-initiation
    contact excepted, which live runs find only sometimes: test_e2e_replay); none invented after."""
    truth = [c for c in GroundTruth.load(SHIPPED).contacts if c["t"] <= t_last - SETTLE]
    assert len(truth) >= 3
    got = pair_steps(truth, steps, MATCH_DT)
    missing = [c for c in truth if all(c is not a for a, _ in got)]
    assert len(missing) <= 1 and all(m is truth[0] for m in missing), (missing, steps)
    assert all(s["t"] <= t_last + MATCH_DT for s in steps), steps


# live graph: early contacts are found in most runs only (docs/end_to_end.md, "Open")
@pytest.mark.flaky(reruns=2)
@pytest.mark.parametrize("damage", ["truncated", "corrupted"])
def test_damaged_replay_lets_the_fusion_flush_and_reports_the_damage(damage: str, tmp_path: Path,
                                                                     ros_context: Any) -> None:
    path, t_last = truncated(tmp_path, 0.6) if damage == "truncated" else corrupted(tmp_path, 0.6)
    run = run_graph(path, ros_context, f"{damage}_listener")
    assert run.code not in (None, 0), run.log[-3000:]
    # the graph names the source and the reason, and waited for the flush before stopping
    assert "source replay died with exit code 1" in run.log and "damaged" in run.log, run.log[-3000:]
    assert "stopping the graph after the flush" in run.log, run.log[-3000:]
    print(f"\n{damage}: last intact scan at +{t_last - 1.7e9:.2f} s; {len(run.steps)} steps; "
          f"failure to exit {run.failure_to_exit_s:.2f} s")
    delivered_before(t_last, run.steps)
