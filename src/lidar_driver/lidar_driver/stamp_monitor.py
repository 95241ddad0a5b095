"""Clock steps and out-of-order stamps in one sensor's stream of stamps (pure).

A sensor's stamps (scan stamps at the detector, leg observation times at the
fusion) advance with the data.  Three things break that:

* ``late``: a stamp older than the newest one seen, by less than
  ``backward_threshold`` (swapped messages; the detector's backfill of
  earlier legs).  Ordering is kept; the caller decides what a late stamp means.
* ``backward`` clock step: a stamp more than ``backward_threshold`` older than
  the newest (a clock stepped back: NTP on the sensor's host, a jump in a
  recording).  The ordering restarts from the new stamp.
* ``forward`` clock step: a stamp more than ``forward_threshold`` ahead of the
  newest and ahead of the receive clock by more than half of that beyond the
  stream's usual lead (a sensor that was silent for a while advances both
  clocks alike and is not a clock step).  The usual lead is the largest
  stamp - receive time since the last step: the on-time messages', so a stream
  whose previous message came late (a backfill, a backlog) and that then
  catches up is not taken for a step (175 false forward steps in an hour's
  8-sensor soak when the lead was the previous message's).  The ordering
  restarts from the new stamp.

``step`` is the size of the clock step: the stamp's advance minus the receive
clock's advance since the newest stamp (negative backwards); forward, beyond
the usual lead.  Receive times are
any monotonic clock of the receiver (seconds); only differences are used.  So
the step is exact to the difference of the two messages' receive latencies: a
scan stamp at the detector within the transport jitter, a leg observation at
the fusion within the detector's hold of a new track (its backfill, at most
``backfill_window`` s) since a clock step restarts the detector's tracks.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

Kind = Literal["late", "backward", "forward"]


@dataclass(frozen=True)
class StampEvent:
    """One stamp anomaly of a sensor: a clock step backward or forward, or a late (out-of-order) scan."""
    sensor: str
    kind: Kind
    step: float
    """clock step (s): stamp advance minus receive-time advance; for ``late``, stamp - newest"""
    stamp: float
    newest: float
    """the newest stamp before this one"""
    waited: float = 0.0
    """receive-clock time since the newest stamp arrived (s)"""

    def describe(self) -> str:
        """The event as one line for the log and /diagnostics."""
        if self.kind == "late":
            return (f"{self.sensor}: stamp {self.stamp:.3f} s is {-self.step:.3f} s older than the newest "
                    f"({self.newest:.3f} s): out of order")
        return (f"{self.sensor}: clock step {'back' if self.kind == 'backward' else 'forward'} by "
                f"{abs(self.step):.3f} s (stamp {self.stamp:.3f} s after {self.newest:.3f} s, "
                f"received {self.waited:.3f} s later)")


class StampMonitor:
    """Classifies each stamp of one stream (see the module text); counts each kind."""

    def __init__(self, sensor: str, backward_threshold: float = 0.5, forward_threshold: float = 0.5) -> None:
        if not (backward_threshold > 0 and forward_threshold > 0):
            raise ValueError("stamp monitor thresholds must be > 0 s")
        self.sensor = sensor
        self.backward_threshold, self.forward_threshold = backward_threshold, forward_threshold
        self.newest = math.nan
        self._received = math.nan
        self._lead = -math.inf
        """largest stamp - receive time since the last step"""
        self.counts: dict[str, int] = {"late": 0, "backward": 0, "forward": 0}

    def check(self, stamp: float, received: float) -> StampEvent | None:
        """The event ``stamp`` (received at ``received``) makes, or None when in order."""
        if not math.isfinite(self.newest):
            self.newest, self._received, self._lead = stamp, received, stamp - received
            return None
        ahead, waited = stamp - self.newest, max(0.0, received - self._received)
        beyond = (stamp - received) - self._lead
        event = None
        if ahead < -self.backward_threshold:
            event = StampEvent(self.sensor, "backward", ahead - waited, stamp, self.newest, waited)
        elif ahead < 0:
            event = StampEvent(self.sensor, "late", ahead, stamp, self.newest)
        elif ahead > self.forward_threshold and beyond > ahead / 2:
            event = StampEvent(self.sensor, "forward", beyond, stamp, self.newest, waited)
        if event is not None:
            self.counts[event.kind] += 1
        if event is not None and event.kind != "late":
            self._lead = -math.inf   # a new clock: its lead is learnt anew
        if event is None or event.kind != "late":
            self.newest, self._received = stamp, received
            self._lead = max(self._lead, stamp - received)
        return event

    @property
    def clock_steps(self) -> int:
        """Clock steps (backward and forward) seen so far."""
        return self.counts["backward"] + self.counts["forward"]
