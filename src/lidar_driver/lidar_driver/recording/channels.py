"""What a recording holds: channels (topic, type, serialization, QoS hints)
and raw messages; the one QoS reader and the one ROS 2 Jazzy typestore
shared by the readers, the salvage parsers and the writer."""
from __future__ import annotations

import functools
from dataclasses import dataclass

import yaml
from rosbags.interfaces import Connection, Qos, QosDurability, QosReliability
from rosbags.rosbag2.metadata import parse_qos
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

LASER_SCAN = "sensor_msgs/msg/LaserScan"


@functools.cache
def jazzy() -> Typestore:
    """The ROS 2 Jazzy store, built once (``get_typestore`` builds a new one
    per call); only read, never registered into (a recording's own
    definitions go into a new store)."""
    return get_typestore(Stores.ROS2_JAZZY)


@dataclass(frozen=True)
class Channel:
    """A recorded topic as written: type, serialization and QoS hints."""

    topic: str
    msgtype: str
    encoding: str = "cdr"
    latched: bool = False
    reliable: bool | None = None
    msgdef: str = ""
    msgdef_format: str = "msg"


@dataclass(frozen=True, slots=True)
class RawMessage:
    """One recorded message: payload bytes exactly as stored."""

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes
    channel: Channel


class QosUnreadable(ValueError):
    """An ``offered_qos_profiles`` value that is not a list of QoS profiles."""


def read_qos(value: str | list) -> list[Qos]:
    """The QoS profiles of an ``offered_qos_profiles`` value
    (``rosbag2.metadata.parse_qos``): its list as loaded, or its YAML text
    (loaded by PyYAML's C safe loader); :class:`QosUnreadable` when it is
    neither.  The direct reader loads the text itself, with the loader whose
    results it checks against rosbags' (:func:`lidar_driver.recording.direct.qos_profiles`)."""
    if isinstance(value, str) and value:
        try:
            value = yaml.load(value, Loader=yaml.CSafeLoader)
        except (yaml.YAMLError, RecursionError) as exc:   # nesting deeper than the stack: not a rosbag2 text
            raise QosUnreadable(f"offered_qos_profiles is not YAML: {type(exc).__name__}: {exc}") from exc
        if not isinstance(value, list):
            raise QosUnreadable("offered_qos_profiles is not a list")
    try:
        return parse_qos(value)
    except Exception as exc:  # the same profile rosbags would fail on
        raise QosUnreadable(f"offered_qos_profiles unreadable: {type(exc).__name__}: {exc}") from exc


def qos_hints(profiles: list[Qos]) -> tuple[bool, bool | None]:
    """(latched, reliable) of a topic's offered profiles: latched when any is
    transient local, reliable when all are reliable, None without profiles."""
    latched = any(q.durability == QosDurability.TRANSIENT_LOCAL for q in profiles)
    reliable = None if not profiles else all(q.reliability == QosReliability.RELIABLE for q in profiles)
    return latched, reliable


def qos_text_hints(text: str) -> tuple[bool, bool | None]:
    """(latched, reliable) of an ``offered_qos_profiles`` text; no hints
    (False, None) when it is empty or unreadable (a damaged recording's)."""
    try:
        return qos_hints(read_qos(text)) if text else (False, None)
    except QosUnreadable:
        return False, None


def channel_from_connection(conn: Connection) -> Channel:
    """The Channel of a rosbags connection (ROS 1 or rosbag2)."""
    ext = conn.ext
    fmt = "idl" if conn.msgdef.format.name == "IDL" else "msg"
    if hasattr(ext, "latching"):
        return Channel(conn.topic, conn.msgtype, "ros1", bool(ext.latching), None,
                       conn.msgdef.data, fmt)
    latched, reliable = qos_hints(list(getattr(ext, "offered_qos_profiles", []) or []))
    return Channel(conn.topic, conn.msgtype, ext.serialization_format, latched, reliable,
                   conn.msgdef.data, fmt)


__all__ = ["LASER_SCAN", "Channel", "QosUnreadable", "RawMessage", "channel_from_connection", "jazzy",
           "qos_hints", "qos_text_hints", "read_qos"]
