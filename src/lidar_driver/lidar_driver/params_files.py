"""ROS 2 parameter files (``--ros-args --params-file FILE``) checked before rcl
reads them, so a missing or malformed file is one line naming the file and
what is expected instead of rcl's RCLError traceback; and which file set a
rejected parameter, for the message that rejects it.

A parameter file is a YAML mapping of node sections: ``<node or /**>:
ros__parameters: {name: value, ...}``, optionally nested in namespaces
(``/ns: <node>: ros__parameters: ...``).  Dotted parameter names
(``extrinsics.lidar1``) are nested mappings in the file.
"""
from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import yaml

SECTION = "ros__parameters"


class ParamsFileError(ValueError):
    """A parameter file that cannot be used; the message names it and what is expected."""


def ros_args(argv: Sequence[str]) -> list[str]:
    """The arguments after the first ``--ros-args`` (empty without one)."""
    argv = list(argv)
    return argv[argv.index("--ros-args") + 1:] if "--ros-args" in argv else []


def params_files(argv: Sequence[str]) -> list[Path]:
    """The ``--params-file`` paths among the ROS arguments, in order."""
    args = ros_args(argv)
    return [Path(args[i + 1]) for i, a in enumerate(args[:-1]) if a == "--params-file"]


def node_name(argv: Sequence[str], default: str = "") -> str:
    """The node name a ``-r __node:=NAME`` remap gives, else ``default``."""
    args = ros_args(argv)
    for flag, value in zip(args, args[1:]):
        if flag in ("-r", "--remap") and value.startswith("__node:="):
            return value.split(":=", 1)[1]
    return default


def yaml_error(path: Path, exc: yaml.YAMLError) -> str:
    """'FILE: not valid YAML at line L, column C: <problem>' (1-based)."""
    mark = getattr(exc, "problem_mark", None)
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    return f"{path}: not valid YAML{where}: {problem}"


def load_params_file(path: Path, flag: str = "--params-file") -> dict[str, Any]:
    """The file as a mapping of node sections, or ParamsFileError naming it."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ParamsFileError(f"{flag} {path}: does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ParamsFileError(f"{flag} {path}: cannot be read ({exc})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ParamsFileError(f"{flag} {yaml_error(path, exc)}") from None
    if not isinstance(data, dict) or not data:
        raise ParamsFileError(f"{flag} {path}: expected a mapping of node sections "
                              f"('<node or /**>: {SECTION}: {{name: value}}'), got {type(data).__name__}")
    for key, section in _sections(data, path, flag):
        if not isinstance(section, dict):
            raise ParamsFileError(f"{flag} {path}: {key}.{SECTION} must be a mapping of parameter names to "
                                  f"values, got {type(section).__name__}")
    return data


def _sections(data: dict[str, Any], path: Path, flag: str, prefix: str = "") -> Iterator[tuple[str, Any]]:
    """(node key, its ros__parameters) for every node section, namespaces walked."""
    for key, value in data.items():
        name = f"{prefix}{key}"
        if not isinstance(value, dict) or not value:
            raise ParamsFileError(f"{flag} {path}: {name} must hold '{SECTION}:' (a node section) "
                                  f"or node sections (a namespace), got {value!r}")
        if SECTION in value:
            yield name, value[SECTION]
        else:
            yield from _sections(value, path, flag, prefix=f"{name}/")


def check_params_files(argv: Sequence[str]) -> None:
    """Every ``--params-file`` of ``argv`` exists and is a parameter file (ParamsFileError)."""
    for path in params_files(argv):
        load_params_file(path)


def _lookup(section: dict[str, Any], name: str) -> tuple[bool, Any]:
    if name in section:
        return True, section[name]
    node: Any = section
    for part in name.split("."):
        if not isinstance(node, dict) or part not in node:
            return False, None
        node = node[part]
    return True, node


def file_setting(paths: Sequence[Path], node: str, name: str) -> tuple[Path, Any] | None:
    """The last of ``paths`` whose ``/**`` or ``node`` section sets parameter
    ``name``, and the value it gives; None when none does."""
    found = None
    for path in paths:
        try:
            data = load_params_file(path)
        except ParamsFileError:
            continue
        for key, section in _sections(data, path, "--params-file"):
            if key.lstrip("/").split("/")[-1] in ("**", node) or key in ("/**", "**"):
                hit, value = _lookup(section, name)
                if hit:
                    found = (path, value)
    return found


def rejected_name(reason: str) -> str:
    """The parameter a ParameterError's text starts with ('name: ...' or 'name=value rejected: ...')."""
    head = reason.split(":", 1)[0]
    return head.split("=", 1)[0].strip()


def rejection_line(prog: str, node: str, reason: str, paths: Sequence[Path]) -> str:
    """One line for a parameter rejected at start-up: the program, the node, the
    file that set the parameter (when one did) and the reason."""
    name = rejected_name(reason)
    reason = reason.removesuffix(f": {name}")   # rclpy's exceptions end with the name once more
    setting = file_setting(paths, node, name) if name else None
    where = f" (set to {setting[1]!r} in {setting[0]})" if setting is not None else ""
    return f"{prog}{f' [{node}]' if node else ''}: parameter {reason}{where}"


def with_setting(reason: str, paths: Sequence[Path | str], node: str) -> str:
    """A rejected parameter's reason (``rejected_name`` first) with the file that set
    it, '<reason> (set in FILE)', when one of ``paths`` did (offline tools)."""
    name = rejected_name(reason)
    setting = file_setting([Path(p) for p in paths], node, name) if name else None
    return f"{reason} (set in {setting[0]})" if setting is not None else reason
