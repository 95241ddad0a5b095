"""Recording topics mapped to sensor names, for recordings made by others
(``--topic /hog/scan0:=hog`` on the command line, ``topics: {hog: /hog/scan0}``
in the ros__parameters YAML).  A sensor without a mapping reads ``/<s>/scan``;
a mapped topic's scans carry the sensor's name as frame_id, and its driver's
sample order is recognised unless ``scan_order: {<s>: reversed}`` says it."""
from __future__ import annotations

import re
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

TOPIC_ARGUMENT = re.compile(r"^(/?[A-Za-z0-9_~{}][A-Za-z0-9_~/{}]*):=([A-Za-z][A-Za-z0-9_]*)$")
"""``/recording/topic:=sensor``: a topic name as the recording has it (ROS 1
bags may lack the leading slash), ``:=``, a sensor name."""


def parse_topic_arguments(items: Iterable[str]) -> dict[str, str]:
    """``--topic`` values -> {sensor: recording topic}; ValueError naming the bad one."""
    out: dict[str, str] = {}
    for item in items:
        m = TOPIC_ARGUMENT.match(item.strip())
        if not m:
            raise ValueError(f"--topic {item!r}: expected /recording/topic:=sensor (e.g. /hog/scan0:=hog)")
        topic, sensor = m.groups()
        if sensor in out and out[sensor] != topic:
            raise ValueError(f"--topic {item!r}: sensor {sensor!r} is already mapped to {out[sensor]}")
        out[sensor] = topic
    return out


def topics_from_params(params: Mapping[str, Any]) -> dict[str, str]:
    """``topics.<s>`` entries of a flattened ros__parameters dict -> {sensor: topic}."""
    out = {}
    for key, value in params.items():
        if key.startswith("topics."):
            if not (isinstance(value, str) and value.strip()):
                raise ValueError(f"{key}: expected the recording's topic name, got {value!r}")
            out[key.split(".", 1)[1]] = value
    return out


def scan_orders_from_params(params: Mapping[str, Any], sensors: Sequence[str]) -> dict[str, str]:
    """``scan_order.<s>`` entries of a flattened ros__parameters dict -> {sensor:
    order}, each one of SCAN_ORDERS (docs/sensor_conventions.md); ValueError
    naming the key when the value or the sensor is not one of those."""
    from lidar_driver.scan_msg import SCAN_ORDERS

    out = {}
    for key, value in params.items():
        if not key.startswith("scan_order."):
            continue
        sensor = key.split(".", 1)[1]
        if sensor not in sensors:
            raise ValueError(f"{key}: {sensor!r} is not one of sensors {list(sensors)}")
        if value not in SCAN_ORDERS:
            raise ValueError(f"{key}: expected one of {list(SCAN_ORDERS)}, got {value!r}")
        out[sensor] = str(value)
    return out


def sensor_topics(sensors: Sequence[str], mapped: Mapping[str, str] | None = None) -> dict[str, str]:
    """{recording topic: sensor} for ``sensors``: the mapped topic, else /<s>/scan.
    ValueError when a mapping names a sensor that is not configured."""
    mapped = dict(mapped or {})
    stray = sorted(set(mapped) - set(sensors))
    if stray:
        raise ValueError(f"--topic / topics.{stray[0]}: {stray[0]!r} is not one of sensors {list(sensors)}")
    return {mapped.get(s, f"/{s}/scan"): s for s in sensors}
