"""Counters of the detector's hop of the live graph (pure, no rclpy): scans
received, scans missing from the stamp sequence (lost upstream: best-effort
/<s>/scan or a full subscription queue), scans dropped from a full backlog,
legs published, detection batches and their cost.

A sensor's turns come every ``scan_time`` seconds, so a stamp gap of k periods
means k - 1 turns never reached the callback.  The counts go into the node's
/diagnostics, so the loss of each hop can be measured, not guessed."""
from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass
class ScanCounts:
    """Running counts of a detector node for /diagnostics: scans received, missing, out of order, dropped, legs published, busy time."""
    received: int = 0
    missing: int = 0
    """turns absent between two received stamps (stamp gap / scan_time - 1, rounded)"""
    out_of_order: int = 0
    dropped: int = 0
    """scans dropped from the node's full detection backlog"""
    published: dict[str, int] = field(default_factory=dict)
    detected: int = 0
    batches: int = 0
    max_batch: int = 0
    busy_s: float = 0.0
    max_batch_s: float = 0.0
    first_stamp: float = math.nan
    last_stamp: float = math.nan

    def restart(self) -> None:
        """A clock step: the next stamp starts a new sequence (no gap counted across it)."""
        self.last_stamp = math.nan

    def scan(self, stamp: float, period: float) -> None:
        """One received scan with its first-sample stamp and rotation period (s)."""
        self.received += 1
        if not math.isfinite(self.first_stamp):
            self.first_stamp = stamp
        if math.isfinite(self.last_stamp) and period > 0:
            gap = (stamp - self.last_stamp) / period
            if gap < 0.5:
                self.out_of_order += 1
                return
            self.missing += max(0, int(round(gap)) - 1)
        self.last_stamp = stamp

    def leg(self, side: str) -> None:
        """Count one leg published on ``side``."""
        self.published[side] = self.published.get(side, 0) + 1

    def batch(self, scans: int, seconds: float) -> None:
        """One detection batch of ``scans`` scans that took ``seconds`` (detect + publish)."""
        self.batches += 1
        self.detected += scans
        self.max_batch = max(self.max_batch, scans)
        self.busy_s += seconds
        self.max_batch_s = max(self.max_batch_s, seconds)

    def as_dict(self) -> dict[str, float | int]:
        """The counts as diagnostics key -> value (mean detection time included)."""
        mean = self.busy_s / self.detected if self.detected else math.nan
        out: dict[str, float | int] = {"scans_received": self.received, "scans_missing": self.missing,
                                       "scans_out_of_order": self.out_of_order, "scans_dropped": self.dropped,
                                       "scans_detected": self.detected,
                                       "legs_published": sum(self.published.values())}
        out.update({f"legs_published_{s}": n for s, n in sorted(self.published.items())})
        out.update({"first_stamp": self.first_stamp, "last_stamp": self.last_stamp})
        out.update({"batches": self.batches, "max_batch": self.max_batch, "detect_mean_s": mean,
                    "max_batch_s": self.max_batch_s})
        return out
