"""Which leg observations the fusion uses when sensor clocks step (pure).

The fusion combines observations of all sensors by stamp, so they must share
one time line.  ``Timeline.admit`` puts each observation on it or holds it:

* on the line: ``-backward_threshold <= t - newest <= forward_threshold``,
  ``newest`` being the newest stamp used so far (the detector's backfill of
  earlier legs lags by up to its 1.5 s window: the backward threshold exceeds it);
  also ahead of it by more when the sensor's clock did not step (no sensor saw
  the person for a while: the data go on, as before);
* also behind it by more when the sensor's own stream did not step (a detector
  behind the others, working off a backlog; its backfill of earlier legs): the
  per-sensor monitor names a step, a lag is not one;
* otherwise - a sensor whose clock stepped - the observation is held (bounded,
  per sensor), not used.

When more than half of the sensors active in the last ``active_s`` seconds
stepped off the line (every sensor's clock stepped: a jump in a recording, the
lab PC's clock stepped), the line switches: the fusion releases everything of
the old segment (final update) and starts a new window, and the held
observations of the sensors that moved are used.  When a minority stepped (one
host's clock stepped), the fusion goes on with the others and the stepped
sensor's observations are held, then dropped, and counted until its clock
agrees again.  Held observations of a sensor that comes back on the line are
dropped and counted (``off_timeline``).

Clock steps themselves are detected by lidar_driver.stamp_monitor per stream,
a sensor's left and right leg topics apart (receive clock: the caller's
monotonic clock, or on simulated time the ROS clock that /clock drives, so a
pause of the legs in a fast replay is a pause: gait_fusion_node._data_clock): the two arrive interleaved, and a new track's backfill on one
lags the other by up to the detector's backfill window plus however long the
fusion takes to drain it (2.0-2.6 s measured with 8 sensors under load), which
one monitor over both took for clock steps back and forth (7128 warnings and
32 window restarts in a 12-minute soak).  A step both streams of a sensor see
is named and counted once.  A forward jump while the other sensors' data
advanced alike is a silent stream, not a clock step; nor is a stream catching
up after a late message: the monitor compares its lead over the receive clock
with the stream's usual lead (175 false forward steps in an hour's soak before),
and a jump onto the line of a sensor whose clock never stepped is taken as
catching up too (a new stream whose first leg came late has no usual lead).
A stepped sensor coming back to the line is still named.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

from leg_detector.shared.observation import LegObservation
from leg_detector.sides.classifier import SideParams
from lidar_driver.stamp_monitor import StampEvent, StampMonitor

BACKWARD_THRESHOLD = SideParams().backfill_window + 0.5
"""s: older than the newest by more than the detector's backfill window plus a margin"""
FORWARD_THRESHOLD = 1.0
"""s: ten scan periods at 10 Hz ahead of the newest"""


@dataclass
class Admission:
    """What ``Timeline.admit`` decided for one observation: what to use now, whether the time line switched, warnings, notes."""
    use: list[LegObservation] = field(default_factory=list)
    """observations to add now (after a switch: first the held ones of the new line)"""
    switch: bool = False
    """the time line switched: finish the old segment before adding ``use``"""
    warnings: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


class Timeline:
    """Keeps the fusion's observations on one time line when sensor clocks step (the rules above)."""
    def __init__(self, backward_threshold: float = BACKWARD_THRESHOLD, forward_threshold: float = FORWARD_THRESHOLD,
                 active_s: float = 2.0, max_held: int = 2000) -> None:
        self.backward_threshold, self.forward_threshold = backward_threshold, forward_threshold
        self.active_s, self.max_held = active_s, max_held
        self.newest = math.nan
        self.monitors: dict[tuple[str, str], StampMonitor] = {}
        """per stream: (sensor, side)"""
        self.held: dict[str, deque[LegObservation]] = {}
        self.last_seen: dict[str, float] = {}
        self._line_at: dict[tuple[str, str], float] = {}
        self._step_seen: dict[str, tuple[float, float]] = {}
        """per sensor: (receive time, size) of the last clock step one of its streams named"""
        self.off_line: dict[str, int] = {}
        """observations held and not used (dropped, or left behind by a switch), per sensor"""
        self.steps: dict[str, int] = {}
        self.last_step: dict[str, float] = {}
        self.stepped: set[str] = set()
        """sensors whose clock stepped and that are not back on the line"""
        self.pending: set[str] = set()
        """sensors left on the old clock by a switch: held until their clock steps too"""
        self.switches = 0

    def admit(self, obs: LegObservation, received: float) -> Admission:
        """Put ``obs`` (received at ``received``) on the time line, hold it, or switch the line to it."""
        out = Admission()
        s, t = obs.sensor, float(obs.t)
        stepped_now = self._clock_step(obs, received, out)
        self.last_seen[s] = received
        self._line_at[(s, obs.side)] = self.newest
        if s in self.pending and stepped_now is not None:
            self.pending.discard(s)   # it stepped too, or jumped to the new line
        if s in self.pending:
            self._hold(obs)
            return out
        gap = math.isfinite(self.newest) and t > self.newest and s not in self.stepped
        if not math.isfinite(self.newest) or self._on_line(t) or gap or self._late_on_line(s, t):
            self.stepped.discard(s)
            if self.held.get(s):
                self.off_line[s] = self.off_line.get(s, 0) + len(self.held[s])
                self.held[s].clear()
            self.newest = t if not math.isfinite(self.newest) else max(self.newest, t)
            out.use.append(obs)
            return out
        self._hold(obs)
        self._maybe_switch(received, out)
        return out

    def _hold(self, obs: LegObservation) -> None:
        held = self.held.setdefault(obs.sensor, deque())
        held.append(obs)
        if len(held) > self.max_held:
            held.popleft()
            self.off_line[obs.sensor] = self.off_line.get(obs.sensor, 0) + 1

    def _late_on_line(self, sensor: str, t: float) -> bool:
        """Behind the line by more than the backward threshold, but its own stream
        did not step (the monitor saw it in order, or late within the threshold:
        the detector's backfill): a sensor that lags the others, e.g. a detector
        working off a backlog (rate x wall lag in a fast replay: at 5x a batch of
        6 scans plus a 1.5 s old backfill is 2.1 s of data behind).  Used: a
        clock step of its own would have put it in ``stepped``."""
        return any(k[0] == sensor for k in self.monitors) and sensor not in self.stepped

    def _on_line(self, t: float) -> bool:
        return -self.backward_threshold <= t - self.newest <= self.forward_threshold

    def _clock_step(self, obs: LegObservation, received: float, out: Admission) -> str | None:
        """'step' (a clock step, warned), 'joined' (a jump as far as the line moved meanwhile) or None."""
        stream = (obs.sensor, obs.side)
        mon = self.monitors.get(stream)
        if mon is None:
            mon = self.monitors[stream] = StampMonitor(obs.sensor, self.backward_threshold, self.forward_threshold)
        event = mon.check(float(obs.t), received)
        if event is None or event.kind == "late":
            return None
        line_moved = self.newest - self._line_at.get(stream, self.newest)
        caught_up = obs.sensor not in self.stepped and math.isfinite(self.newest) and self._on_line(event.stamp)
        if event.kind == "forward" and (line_moved >= (event.stamp - event.newest) / 2 or caught_up):
            # the other sensors' data advanced alike (silent, or following a switch), or a stream
            # whose clock never stepped caught up with them (its previous stamp came late: a new
            # stream's first, backfilled leg, which the monitor has no usual lead to compare with)
            return "joined"
        self.stepped.add(obs.sensor)
        seen = self._step_seen.get(obs.sensor)
        if seen and received - seen[0] <= self.active_s and abs(event.step - seen[1]) <= self.forward_threshold:
            return "step"    # the sensor's other stream named this step already
        self._step_seen[obs.sensor] = (received, event.step)
        self.steps[obs.sensor] = self.steps.get(obs.sensor, 0) + 1
        self.last_step[obs.sensor] = event.step
        out.warnings.append(self._describe(event))
        return "step"

    def _describe(self, event: StampEvent) -> str:
        on = self._on_line(event.stamp) if math.isfinite(self.newest) else True
        what = ("its observations are used (they agree with the time line)" if on else
                "its observations are held off the fusion's time line until the other sensors step alike "
                "(the window then restarts on the new clock) or its clock agrees again")
        return f"{event.describe()}: {what}"

    def _maybe_switch(self, received: float, out: Admission) -> None:
        active = [s for s, seen in self.last_seen.items() if received - seen <= self.active_s]
        moved = [s for s in active if self.held.get(s) and s in self.stepped]
        if 2 * len(moved) <= len(active):
            return
        heads = [self.held[s][-1].t for s in moved]
        if max(heads) - min(heads) > self.backward_threshold + self.forward_threshold:
            return   # the off-line sensors disagree among themselves: no common new clock
        self.switches += 1
        use = sorted((o for s in moved for o in self.held[s]), key=lambda o: o.t)
        for s in moved:
            self.held[s].clear()
            self.stepped.discard(s)
        self.pending = {s for s in active if s not in moved}
        self.newest = max(o.t for o in use)
        out.switch, out.use = True, use
        out.notes.append(f"time line switched to the clock of {', '.join(sorted(moved))} (stamps now near "
                            f"{self.newest:.3f} s): the old segment is released in full, the window restarts")

    def counters(self) -> dict[str, float | int]:
        """/diagnostics values."""
        out: dict[str, float | int] = {"clock_steps": sum(self.steps.values()), "timeline_switches": self.switches,
                                       "off_timeline": sum(self.off_line.values()) + sum(map(len, self.held.values()))}
        for s in sorted({k[0] for k in self.monitors}):
            out[f"clock_steps_{s}"] = self.steps.get(s, 0)
            out[f"off_timeline_{s}"] = self.off_line.get(s, 0) + len(self.held.get(s, ()))
            if s in self.last_step:
                out[f"last_clock_step_s_{s}"] = self.last_step[s]
        return out
