"""Shared by the sliding-window tests: the synthetic triangle walk they feed and
the accumulation of a LiveFusion's updates into trajectories, contacts and steps."""
from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from gait_fusion.core.combination import LEFT
from gait_fusion.testing.synthetic import AnalyticWalk, SensorModel, observe, triangle_sensors
from leg_detector.shared.observation import LegObservation

WALK = AnalyticWalk(duration=10.0)
SENSORS = {n: SensorModel(m.pose, m.rate_hz, m.offset, 0.002, 0.001) for n, m in triangle_sensors().items()}
POSES = {n: m.pose for n, m in SENSORS.items()}


def observations(seed: int = 3, walk: AnalyticWalk = WALK) -> list[LegObservation]:
    """Every sensor's noisy leg observations of ``walk``, in time order."""
    per = observe(walk, SENSORS, np.random.default_rng(seed))
    obs = [LegObservation(n, "left" if s == LEFT else "right", 1.0, float(t), c, p, 8, "gls")
           for n, (ts, ss, cs, ps) in per.items() for t, s, c, p in zip(ts, ss, cs, ps)]
    return sorted(obs, key=lambda o: o.t)


class LiveOutput:
    """What a LiveFusion released, update by update."""

    def __init__(self) -> None:
        self.legs: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {"left": [], "right": []}
        self.contacts: list[Any] = []
        self.steps: list[Any] = []
        self.placed: list[Any] = []
        """contacts as their /gait/steps messages go out (LiveUpdate.placed)"""
        self.updates = 0
        self.placed_at: list[int] = []
        self.released_at: list[int] = []
        """the update (counted from 0) of each placed / released contact"""

    def take(self, u: Any) -> None:
        for side, leg in u.legs.items():
            self.legs[side].append((leg.t, leg.position))
        self.contacts += u.contacts
        self.steps += u.steps
        self.placed += u.placed
        self.placed_at += [self.updates] * len(u.placed)
        self.released_at += [self.updates] * len(u.contacts)
        self.updates += 1

    def finish(self, live: Any) -> None:
        """The final update at the end of data, then the walk's last steps."""
        self.take(live.update(final=True))
        self.steps += live.flush()

    def joined(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Per side: all released sample times and positions, concatenated."""
        return {s: (np.concatenate([a for a, _ in v]), np.concatenate([b for _, b in v]))
                for s, v in self.legs.items()}


def assert_placed_as_released(out: LiveOutput, batch_contacts: Any) -> None:
    """Every /gait/steps message (``out.placed``) is one of the batch's contacts, the same
    side, time within 2 ms and place within 1 mm (the stated tolerance), each once, and
    goes out no later than that contact's release with final events."""
    assert len(out.placed) == len(batch_contacts) == len(out.contacts)
    for p, at in zip(out.placed, out.placed_at):
        b = min(batch_contacts, key=lambda c: abs(c.t - p.t) + (c.side != p.side))
        assert b.side == p.side and abs(b.t - p.t) < 2e-3 and np.hypot(b.x - p.x, b.y - p.y) < 1e-3, (p, b)
        k = min(range(len(out.contacts)), key=lambda i: abs(out.contacts[i].t - p.t) + (out.contacts[i].side != p.side))
        assert at <= out.released_at[k]
    assert len({(p.side, round(p.t, 3)) for p in out.placed}) == len(out.placed)


def assert_same_events(contacts: Any, batch_contacts: Any, steps: Any, batch_steps: Any) -> None:
    """Live = batch at the event level: the same stances, FC and FO within 2 ms, the
    anchor and footprint within 1 mm, the same bouts and turn flags (the stated
    tolerance: the window's spline is within 0.5 mm and 1 ms of the batch's where
    the events are decided)."""
    assert len(contacts) == len(batch_contacts)
    assert sum(np.isfinite(c.fo_t) for c in batch_contacts) >= len(batch_contacts) // 2  # events were found
    for a, b in zip(sorted(contacts, key=lambda c: c.t), batch_contacts):
        assert a.side == b.side
        assert a.fc_t == pytest.approx(b.fc_t, abs=2e-3, nan_ok=True)
        assert a.fo_t == pytest.approx(b.fo_t, abs=2e-3, nan_ok=True)
        assert np.hypot(a.x - b.x, a.y - b.y) < 1e-3
    assert len(steps) == len(batch_steps)
    for a, b in zip(steps, batch_steps):
        assert a.foot_contact_t == pytest.approx(b.foot_contact_t, abs=2e-3, nan_ok=True)
        assert a.foot_off_t == pytest.approx(b.foot_off_t, abs=2e-3, nan_ok=True)
        assert np.hypot(a.foot_x - b.foot_x, a.foot_y - b.foot_y) < 1e-3
        assert (a.bout, a.turn) == (b.bout, b.turn)
