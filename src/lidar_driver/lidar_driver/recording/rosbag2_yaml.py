"""The block-style YAML that rosbag2 writers produce, loaded without ruamel.

rosbag2's ``metadata.yaml`` and the ``offered_qos_profiles`` text of its mcap
channels are block mappings and sequences of plain scalars (names, paths,
decimal integers, ``true``/``false``, ``null``, ``''``), and one-line flow
mappings and sequences of those (rosbag2 v8 QoS text).  :func:`load` reads
exactly that subset and gives what ``ruamel.yaml.YAML(typ='safe').load`` gives
for it; anything outside the subset (nested flow collections, comments,
anchors, tags, quoted text, multi-line scalars other than one continuation
line, scalars a YAML resolver might read as something other than a string or
decimal integer) raises :class:`YamlSubsetError`, and the caller hands the
text to ruamel (through rosbags) instead.

Why a parser of its own next to PyYAML: ``read_scans`` loads metadata.yaml and
each channel's QoS text on every read, and ``yaml.load(text,
Loader=yaml.CSafeLoader)`` in its place makes the read more than 5 % slower
(``python bench/bench_read_scans.py``, both measured alternately in one run,
CPU time, best of 9: the shipped rosbag2 directory 2.22 -> 2.78 ms (+25 %),
its .mcap file 1.81 -> 1.92 ms (+6 %), the four-fold copy 5.24 -> 5.89 ms
(+12 %); the same scans either way).  PyYAML also resolves YAML 1.1
(``yes``/``on`` booleans, sexagesimal integers) where rosbags' ruamel reads
YAML 1.2, so its values could differ from rosbags' without an error; this
subset gives ruamel's values or steps aside.
"""
from __future__ import annotations

import re
from typing import Any

_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_INT = re.compile(r"-?(?:0|[1-9][0-9]*)")
_WORD = re.compile(r"[A-Za-z_/][A-Za-z0-9_./-]*")
_SPECIAL: dict[str, Any] = {"true": True, "True": True, "TRUE": True, "false": False, "False": False, "FALSE": False,
            "null": None, "Null": None, "NULL": None, "~": None, "[]": [], "{}": {}}
_AMBIGUOUS = {"y", "n", "yes", "no", "on", "off", "inf", "nan", ".inf", ".nan"}
"""words YAML 1.1 resolvers read as booleans or floats: not guessed here"""


class YamlSubsetError(ValueError):
    """The text is not in the block-style subset this loader reads."""


def load(text: str) -> Any:
    """The YAML document ``text`` (see the module docstring for the subset)."""
    lines = _lines(text)
    if not lines:
        raise YamlSubsetError("empty document")
    indent, body, number = lines[0]
    if len(lines) == 1 and not _is_entry(body) and not body.startswith("- "):
        return _scalar(body, number)   # a document of one scalar ('[]': no QoS profiles)
    value, at = _node(lines, 0, indent)
    if at != len(lines):
        raise YamlSubsetError(f"unexpected indentation at line {lines[at][2]}")
    return value


def _lines(text: str) -> list[tuple[int, str, int]]:
    """(indent, content, line number) of every non-blank line."""
    out = []
    for number, raw in enumerate(text.split("\n"), 1):
        line = raw.rstrip(" ")
        if not line:
            continue
        body = line.lstrip(" ")
        if "\t" in line or "#" in line or "\r" in line:
            raise YamlSubsetError(f"tab, carriage return or comment at line {number}")
        out.append((len(line) - len(body), body, number))
    return out


def _node(lines: list[tuple[int, str, int]], at: int, indent: int) -> tuple[Any, int]:
    if lines[at][1].startswith("- ") or lines[at][1] == "-":
        return _sequence(lines, at, indent)
    return _mapping(lines, at, indent)


def _sequence(lines: list[tuple[int, str, int]], at: int, indent: int) -> tuple[list, int]:
    items = []
    while at < len(lines) and lines[at][0] == indent and lines[at][1].startswith("- "):
        _, body, number = lines[at]
        rest = body[2:].lstrip(" ")
        inner = indent + len(body) - len(rest)
        if _is_entry(rest):
            lines[at] = (inner, rest, number)   # the item's mapping starts on the dash's line
            value, at = _mapping(lines, at, inner)
        else:
            value, at = _scalar(rest, number), at + 1
        items.append(value)
    return items, at


def _is_entry(body: str) -> bool:
    return not body.startswith(("{", "[")) and (": " in body or body.endswith(":"))


def _mapping(lines: list[tuple[int, str, int]], at: int, indent: int) -> tuple[dict, int]:
    out: dict[str, Any] = {}
    while at < len(lines) and lines[at][0] == indent and not lines[at][1].startswith("- "):
        _, body, number = lines[at]
        key, sep, rest = body.partition(":")
        if not sep or not _KEY.fullmatch(key) or (rest and not rest.startswith(" ")):
            raise YamlSubsetError(f"not a 'key: value' entry at line {number}")
        if key in out:
            raise YamlSubsetError(f"duplicate key {key!r} at line {number}")
        rest = rest.strip(" ")
        at += 1
        if rest:
            out[key] = _scalar(rest, number)
        else:
            out[key], at = _block_value(lines, at, indent)
    return out, at


def _block_value(lines: list[tuple[int, str, int]], at: int, indent: int) -> tuple[Any, int]:
    """The value of a key written without one on its line: a nested block, a
    sequence at the key's own indentation, one continuation line, or null."""
    if at < len(lines):
        child, body, number = lines[at]
        if child > indent and not _is_entry(body) and not body.startswith("- "):
            if at + 1 < len(lines) and lines[at + 1][0] > indent:
                raise YamlSubsetError(f"multi-line scalar at line {number}")
            return _scalar(body, number), at + 1
        if child > indent or (child == indent and body.startswith("- ")):
            return _node(lines, at, child)
    return None, at


def _scalar(text: str, number: int) -> Any:
    if len(text) > 2 and text[0] + text[-1] in ("{}", "[]"):
        return _flow(text, number)
    if text in _SPECIAL:
        value = _SPECIAL[text]
        return type(value)() if isinstance(value, (list, dict)) else value
    if text in ("''", '""'):
        return ""
    if _INT.fullmatch(text):
        return int(text)
    if _WORD.fullmatch(text) and text.lower() not in _AMBIGUOUS and text.lower() not in _SPECIAL:
        return text
    raise YamlSubsetError(f"scalar {text!r} at line {number} is outside the subset")


def _flow(text: str, number: int) -> dict | list:
    """A one-line flow mapping or sequence of plain scalars (``{nsec: 0, sec: 0}``:
    rosbag2 v8 QoS text); nesting and quotes are outside the subset."""
    inner = text[1:-1]
    if any(c in inner for c in "{}[]'\"") or not inner.strip(" "):
        raise YamlSubsetError(f"flow collection {text!r} at line {number} is outside the subset")
    items = [item.strip(" ") for item in inner.split(",")]
    if text[0] == "[":
        return [_scalar(item, number) for item in items]
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition(": ")
        if not sep or not _KEY.fullmatch(key) or key in out:
            raise YamlSubsetError(f"flow mapping entry {item!r} at line {number} is outside the subset")
        out[key] = _scalar(value.strip(" "), number)
    return out


__all__ = ["YamlSubsetError", "load"]
