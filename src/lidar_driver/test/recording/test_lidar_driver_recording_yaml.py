"""What the direct mcap path knows without rosbags' parsers, against those
parsers: lidar_driver.recording.rosbag2_yaml against ruamel's safe loader (rosbags'
YAML), and the Jazzy definition texts against rosbags' message parser."""
from __future__ import annotations

from pathlib import Path

import pytest
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2.metadata import dump_qos_v8
from rosbags.rosbag2.storage_mcap import McapReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from ruamel.yaml import YAML

from lidar_driver.recording import RecordingWriter
from lidar_driver.recording.direct import jazzy_definition, qos_profiles
from lidar_driver.recording.rosbag2_yaml import YamlSubsetError, load

ROOT = Path(__file__).resolve().parents[4]
SHIPPED = ROOT / "data" / "sim" / "triangle_normal"
JAZZY = get_typestore(Stores.ROS2_JAZZY)


def ruamel(text: str):
    return YAML(typ="safe").load(text)


def written_texts(tmp_path: Path) -> list[str]:
    """metadata.yaml of both storages as the writer makes them, the mcap
    channels' QoS texts, and rosbag2 v8 QoS text (integer enums)."""
    texts = []
    for storage in ("mcap", "sqlite3"):
        with RecordingWriter(tmp_path / storage, storage=storage) as w:
            w.add_topic("/note", "std_msgs/String", latched=True)
            w.add_topic("/front/scan", "sensor_msgs/LaserScan")
        texts.append((tmp_path / storage / "metadata.yaml").read_text())
    reader = McapReader(tmp_path / "mcap" / "mcap.mcap")
    reader.open()
    for channel in reader.channels.values():     # metadata map: u32 key length, key, u32 value length, value
        meta = channel.metadata
        n = int.from_bytes(meta[:4], "little")
        assert meta[4:4 + n] == b"offered_qos_profiles"
        m = int.from_bytes(meta[4 + n:8 + n], "little")
        texts.append(meta[8 + n:8 + n + m].decode())
    reader.close()
    zero = QosTime(0, 0)
    texts.append(dump_qos_v8([Qos(QosHistory.KEEP_LAST, 10, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL,
                                  zero, QosTime(5, 100), QosLiveliness.AUTOMATIC, zero, False)]))
    return texts


def test_written_texts_load_as_ruamel_loads_them(tmp_path: Path) -> None:
    texts = written_texts(tmp_path)
    if SHIPPED.exists():
        texts.append((SHIPPED / "metadata.yaml").read_text())   # has a key whose value is on the next line
    assert len(texts) >= 5
    for text in texts:
        assert load(text) == ruamel(text)


@pytest.mark.parametrize("text", [
    "a: ''", "a:", "a: null", "a: ~", "a: true", "a: False", "a: -5", "a: 0", "a: []", "a: {}", "[]",
    "a:\n- 1\n- x", "a:\n  - b: 1\n    c: 2\n  - b: /x/y_z.mcap", "k: \n  RIHS01_abc", "a:\n  b:\n    c: 3\n  d: e",
    "- a: 1\n  b:\n  - 2\n- c", "a: sensor_msgs/msg/LaserScan\nb: keep_last", "a: {nsec: 0, sec: -3}",
    "a: [1, x, true]", "- {b: c}",
])
def test_subset_loads_as_ruamel(text: str) -> None:
    assert load(text) == ruamel(text)


@pytest.mark.parametrize("text", [
    "a: 0x10", "a: 010", "a: 1.5", "a: 1e3", "a: yes", "a: off", "a: [1, [2]]", "a: {b: {c: 1}}", "a: 'x''y'",
    "a: {b: 1, b: 2}", "a: {b:1}", "a: [1, 'x']", "a: [ ]",
    'a: "x\\ty"', "a: &x 1\nb: *x", "# c\na: 1", "a: 1 # c", "a: b c", "a:\n  b\n  c", "a: !!str 1",
    "a: .inf", "a:\tb", "a: 1\na: 2", "--- \na: 1", "a: 'b'",
])
def test_outside_the_subset_is_refused(text: str) -> None:
    """Valid YAML (or a duplicate key) this loader does not interpret: refused,
    so the caller leaves the text to ruamel."""
    with pytest.raises(YamlSubsetError):
        load(text)


def test_qos_profiles_equal_rosbags_parse(tmp_path: Path) -> None:
    from rosbags.rosbag2.metadata import parse_qos
    for text in written_texts(tmp_path)[2:]:
        assert qos_profiles(text) == parse_qos(text)


@pytest.mark.parametrize("msgtype", [
    "sensor_msgs/msg/LaserScan", "std_msgs/msg/String", "geometry_msgs/msg/PoseWithCovarianceStamped",
    "geometry_msgs/msg/PointStamped", "nav_msgs/msg/Path", "nav_msgs/msg/Odometry",
    "visualization_msgs/msg/MarkerArray", "diagnostic_msgs/msg/DiagnosticArray",
])
def test_jazzy_text_parses_into_the_jazzy_definitions(msgtype: str) -> None:
    """What lets the direct path skip parsing: the text rosbags writes for a
    Jazzy type parses (as AnyReader parses it) into exactly the Jazzy store's
    definitions, so the hash AnyReader would check is the store's own."""
    parsed = get_types_from_msg(jazzy_definition(msgtype), msgtype)
    for name, fields in parsed.items():
        assert fields == JAZZY.fielddefs[name], name
    store = get_typestore(Stores.EMPTY)
    store.register(parsed)
    assert store.hash_rihs01(msgtype) == JAZZY.hash_rihs01(msgtype)
    assert jazzy_definition("nosuch_msgs/msg/Thing") is None
