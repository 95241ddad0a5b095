"""What can be wrong with a recording: it cannot be opened
(:class:`RecordingError`: missing, not a recording format, not the format its
name says), its storage is damaged (:class:`RecordingDamaged`, raised after
every message before the damage), or one message does not decode
(:class:`SkippedMessage`, reported and skipped)."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


class RecordingError(Exception):
    """The recording cannot be opened at all (missing, unknown format)."""


class RecordingDamaged(RecordingError):
    """The recording is damaged; every message before the damage was yielded.

    Attributes say where it broke: ``file``, ``offset`` (byte offset in that
    file, or ``None``), ``row`` (sqlite row, or ``None``), ``message_index``
    (number of messages read before the damage), ``last_time_ns`` (log time of
    the last good message, or ``None``) and ``reason``.
    """

    def __init__(self, file: Path, reason: str, message_index: int,
                 last_time_ns: int | None, offset: int | None = None,
                 row: int | None = None) -> None:
        self.file, self.reason, self.message_index = Path(file), reason, message_index
        self.last_time_ns, self.offset, self.row = last_time_ns, offset, row
        where = f"byte offset {offset}" if offset is not None else (
            f"row {row}" if row is not None else "an unknown position")
        when = "before the first message" if last_time_ns is None else (
            f"after log time {format_ns(last_time_ns)} s")
        super().__init__(f"recording {self.file} is damaged at {where} ({reason}); "
                         f"{message_index} messages were read, {when}")


@dataclass(frozen=True)
class SkippedMessage:
    """A message of a readable recording whose payload does not decode (a
    flipped byte in a length field, a buggy writer): skipped, not the end of
    the recording.  ``index`` counts that topic's messages from 0."""

    topic: str
    index: int
    log_time_ns: int
    reason: str

    def __str__(self) -> str:
        return (f"{self.topic} message {self.index} (log time {format_ns(self.log_time_ns)} s) "
                f"does not decode, skipped: {self.reason}")


def format_ns(ns: int) -> str:
    """Integer nanoseconds as seconds with nine decimals, exactly (no float
    rounding: at 1.7e18 ns a float is 256 ns coarse)."""
    sign, ns = ("-", -ns) if ns < 0 else ("", ns)
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return f"{sign}{sec}.{nsec:09d}"


__all__ = ["RecordingDamaged", "RecordingError", "SkippedMessage", "format_ns"]
