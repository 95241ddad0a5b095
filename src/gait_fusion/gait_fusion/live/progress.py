"""Which of the detectors' progress reports the fusion may count.

A leg detector reports after each batch of scans that every leg up to a stamp is
out, and how many it has published on each side's topic so far
(/<s>/legs/progress).  The report and the legs travel on different topics, and
an executor may take the report before legs published ahead of it: a report
counts only once as many legs of that sensor have been received on each topic.
Counts that never catch up (the fusion joined after the detector had published,
or legs were lost) are taken as they stand after ``resync`` s of the receive
clock: from then on the difference is the offset.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field


@dataclass
class ProgressCounter:
    """Per sensor: legs received per side, reports waiting for their legs."""

    resync: float
    """s of the receive clock a report may wait for its legs before the counts are rebased"""
    received: dict[tuple[str, str], int] = field(default_factory=dict)
    offset: dict[tuple[str, str], int] = field(default_factory=dict)
    waiting: dict[str, deque[tuple[float, dict[str, int], float]]] = field(default_factory=dict)
    """per sensor: (stamp, published per side, receive time) of the reports not counted yet"""
    rebased: int = 0
    """times the counts were rebased (legs missed or the fusion joined late)"""
    announced: dict[tuple[str, str], int] = field(default_factory=dict)
    """per (sensor, side): the most legs a report said were published"""

    def leg(self, sensor: str, side: str, now: float) -> list[tuple[str, float]]:
        """One leg message received on /<sensor>/legs/<side>: the (sensor, stamp) reports it completes."""
        key = (sensor, side)
        self.received[key] = self.received.get(key, 0) + 1
        return self._ready(sensor, now)

    def report(self, sensor: str, stamp: float, published: dict[str, int], now: float) -> list[tuple[str, float]]:
        """A progress report received: the (sensor, stamp) reports now complete, this one included."""
        self.waiting.setdefault(sensor, deque()).append((stamp, published, now))
        for side, n in published.items():
            key = (sensor, side)
            self.announced[key] = max(self.announced.get(key, 0), n)
        return self._ready(sensor, now)

    def not_received(self) -> dict[str, int]:
        """Per sensor: legs its reports say were published that have not been received (in
        flight; at the end of the data, lost: published before the fusion subscribed, or
        dropped from a full subscription queue while it fell behind)."""
        out: dict[str, int] = {}
        for (sensor, side), n in self.announced.items():
            out[sensor] = out.get(sensor, 0) + max(0, n - self.received.get((sensor, side), 0))
        return out

    def _complete(self, sensor: str, published: dict[str, int]) -> bool:
        return all(self.received.get((sensor, side), 0) + self.offset.get((sensor, side), 0) >= n
                   for side, n in published.items())

    def _ready(self, sensor: str, now: float) -> list[tuple[str, float]]:
        q = self.waiting.get(sensor)
        if not q:
            return []
        if not self._complete(sensor, q[0][1]) and now - q[0][2] > self.resync:
            for side, n in q[-1][1].items():   # the newest report's counts as they stand
                key = (sensor, side)
                self.offset[key] = max(self.offset.get(key, 0), n - self.received.get(key, 0))
            self.rebased += 1
        out = []
        while q and self._complete(sensor, q[0][1]):
            out.append((sensor, q.popleft()[0]))
        return out[-1:]   # the newest complete report is all the live core needs
