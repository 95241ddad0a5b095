"""What every salvage parser shares: the file, the running message count and
last log time (for the damage report), the typestore built from the
definitions the file carries."""
from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from lidar_driver.recording.channels import RawMessage, jazzy
from lidar_driver.recording.errors import RecordingDamaged


class FileScan:
    """Linear scan of one storage file; subclasses implement ``run``.
    ``counter`` is [messages given, last log time], shared by the files of
    one recording."""

    def __init__(self, file: Path, counter: list) -> None:
        self.file, self.counter = file, counter
        self.at: int | None = None
        """byte offset of the record (or page) being scanned"""
        self.typestore: Typestore = jazzy()
        self._types: dict[str, Any] = {}

    def run(self) -> Iterator[RawMessage]:
        """Every intact message in file order, then RecordingDamaged at the damage."""
        raise NotImplementedError

    def _register(self, msgtype: str, msgdef: str, fmt: str) -> None:
        if not msgdef or msgtype in self._types:
            return
        try:
            typs = get_types_from_idl(msgdef) if fmt == "idl" else get_types_from_msg(msgdef, msgtype)
        except Exception:  # unparsable definition: fall back to the Jazzy store's own
            return
        self._types.update(typs)
        store = get_typestore(Stores.EMPTY)
        store.register(self._types)
        self.typestore = store

    def _emit(self, msg: RawMessage) -> RawMessage:
        self.counter[0] += 1
        self.counter[1] = msg.log_time_ns
        return msg

    def _damage(self, reason: str, offset: int | None = None, row: int | None = None) -> RecordingDamaged:
        return RecordingDamaged(self.file, reason, self.counter[0], self.counter[1], offset, row)


__all__ = ["FileScan"]
