"""Linear salvage scans of damaged storage files, one parser per format
(:mod:`.mcap`, :mod:`.sqlite`, :mod:`.ros1`), each following its file-format
specification.  A scan yields, in file order, every message whose bytes are
intact, then raises :class:`~lidar_driver.recording.errors.RecordingDamaged`
naming the file, the byte offset (or row), the messages read and the last
good log time."""

from lidar_driver.recording.salvage.mcap import McapScan
from lidar_driver.recording.salvage.ros1 import Ros1Scan
from lidar_driver.recording.salvage.scan import FileScan
from lidar_driver.recording.salvage.sqlite import SqliteScan

SCANNERS: dict[str, type[FileScan]] = {"mcap": McapScan, "sqlite3": SqliteScan, "ros1": Ros1Scan}
"""the salvage parser of each storage kind"""

__all__ = ["SCANNERS", "FileScan", "McapScan", "Ros1Scan", "SqliteScan"]
