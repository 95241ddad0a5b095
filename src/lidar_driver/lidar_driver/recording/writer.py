"""rosbag2 writer (mcap storage by default, sqlite3 too) and the Scan ->
sensor_msgs/LaserScan conversion it writes with."""
from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.interfaces import Connection, Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys.store import Typestore

from lidar_driver.recording.channels import LASER_SCAN, jazzy
from lidar_driver.recording.errors import RecordingError
from lidar_driver.scan import Scan, seconds_to_stamp


def _qos(latched: bool, reliable: bool) -> Qos:
    """The one offered profile written for a topic: keep last 10 (1 when latched)."""
    zero = QosTime(0, 0)
    return Qos(QosHistory.KEEP_LAST, 10 if not latched else 1,
               QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
               QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE,
               zero, zero, QosLiveliness.AUTOMATIC, zero, False)


class RecordingWriter:
    """rosbag2 writer (mcap storage by default, ``storage='sqlite3'`` too).

    ``ros_distro``: the distribution named in the metadata (metadata.yaml, the
    mcap metadata record, the sqlite schema table); None leaves rosbags' own
    name there (``rosbags``).

    >>> with RecordingWriter("out") as w:
    ...     w.add_topic("/front/scan", "sensor_msgs/msg/LaserScan")
    ...     w.write_scan("/front/scan", scan)
    """

    def __init__(self, path: str | Path, storage: str = "mcap", ros_distro: str | None = None) -> None:
        plugins = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
        if storage not in plugins:
            raise RecordingError(f"storage {storage!r} is not one of {sorted(plugins)}")
        self.path = Path(path)
        if self.path.exists():
            raise RecordingError(f"{self.path} exists already; a recording is never overwritten")
        self.typestore = jazzy()
        self._writer = Writer(self.path, version=9, storage_plugin=plugins[storage])
        self._writer.open()
        self._conns: dict[str, Connection] = {}
        self._closed = False
        self._ros_distro = ros_distro

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def topics(self) -> dict[str, str]:
        """{topic: message type} of the topics added."""
        return {t: c.msgtype for t, c in self._conns.items()}

    def add_topic(self, topic: str, msgtype: str, latched: bool = False,
                  reliable: bool | None = None) -> None:
        """Register a topic by ROS 2 type name (``pkg/msg/Type`` or ``pkg/Type``);
        QoS defaults: best effort for LaserScan, reliable otherwise."""
        msgtype = normalise_type(msgtype)
        if topic in self._conns:
            if self._conns[topic].msgtype != msgtype:
                raise RecordingError(f"{topic} is already recorded as {self._conns[topic].msgtype}, not {msgtype}")
            return
        if msgtype not in self.typestore.fielddefs:
            raise RecordingError(f"message type {msgtype} is unknown to the ROS 2 Jazzy typestore")
        if reliable is None:
            reliable = msgtype != LASER_SCAN
        self._conns[topic] = self._writer.add_connection(
            topic, msgtype, typestore=self.typestore,
            offered_qos_profiles=[_qos(latched, reliable)])

    def write(self, topic: str, log_time_ns: int, data: bytes | memoryview) -> None:
        """Write CDR bytes as they are."""
        conn = self._conns.get(topic)
        if conn is None:
            raise RecordingError(f"topic {topic} was not added to {self.path}")
        self._writer.write(conn, int(log_time_ns), bytes(data))

    def write_message(self, topic: str, log_time_ns: int, msg: Any) -> None:
        """Serialize a rosbags message object (``writer.typestore.types[...]``)."""
        if topic not in self._conns:
            raise RecordingError(f"topic {topic} was not added to {self.path}")
        self.write(topic, log_time_ns, self.typestore.serialize_cdr(msg, self._conns[topic].msgtype))

    def write_scan(self, topic: str, scan: Scan, log_time_ns: int | None = None) -> None:
        """Write a Scan as sensor_msgs/LaserScan (log time = stamp unless given)."""
        if topic not in self._conns:
            self.add_topic(topic, LASER_SCAN)
        self.write_message(topic, int(round(scan.stamp * 1e9)) if log_time_ns is None else log_time_ns,
                           scan_to_rosbags(scan, self.typestore))

    def close(self) -> None:
        """Write the index and metadata.yaml (once)."""
        if self._closed:
            return
        self._closed = True
        distro = self._ros_distro
        if distro is None:
            self._writer.close()
            return
        # rosbags writes its own name as ros_distro: into the text it hands the storage, and into metadata.yaml
        storage = self._writer.storage
        close_storage = storage.close

        def close_with_distro(version: int, metadata: str) -> None:
            if hasattr(storage, "cursor"):   # sqlite3 storage: its schema table names the distribution too
                storage.cursor.execute("UPDATE schema SET ros_distro = ?", (distro,))
            close_storage(version, _with_distro(metadata, distro))

        storage.close = close_with_distro
        self._writer.close()
        meta = self.path / "metadata.yaml"
        meta.write_text(_with_distro(meta.read_text(), distro))


def _with_distro(metadata: str, distro: str) -> str:
    """rosbag2 metadata YAML text with ``ros_distro: <distro>``."""
    text, n = re.subn(r"^(\s*)ros_distro: rosbags$", rf"\g<1>ros_distro: {distro}", metadata, count=1, flags=re.M)
    if n != 1:
        raise RecordingError("the rosbag2 metadata written by rosbags has no 'ros_distro: rosbags' line")
    return text


def normalise_type(msgtype: str) -> str:
    """'sensor_msgs/LaserScan' or 'sensor_msgs/msg/LaserScan' -> 'sensor_msgs/msg/LaserScan'."""
    parts = msgtype.split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    if len(parts) != 3 or not all(parts):
        raise RecordingError(f"{msgtype!r} is not a ROS message type name (pkg/msg/Type)")
    return msgtype


def scan_to_rosbags(scan: Scan, typestore: Typestore) -> Any:
    """A Scan as a rosbags sensor_msgs/msg/LaserScan object."""
    t = typestore.types
    sec, nsec = seconds_to_stamp(scan.stamp)
    header = t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec),
                                      frame_id=scan.frame_id)
    return t[LASER_SCAN](
        header=header, angle_min=float(scan.angle_min), angle_max=float(scan.angle_max),
        angle_increment=float(scan.angle_increment), time_increment=float(scan.time_increment),
        scan_time=float(scan.scan_time), range_min=float(scan.range_min), range_max=float(scan.range_max),
        ranges=np.asarray(scan.ranges, dtype=np.float32),
        intensities=np.asarray(scan.intensities, dtype=np.float32))


__all__ = ["RecordingWriter", "normalise_type", "scan_to_rosbags"]
