"""Node parameters as plain data: the one description of every parameter.

Each node module holds a table of :class:`ParamSpec`; the node declares its
parameters from it (``ParameterSet.declare_spec``), ``--help`` prints it
(:func:`format_help`) and ``tools/param_docs.py`` writes docs/parameters.md from
it.  No rclpy import: the tables can be read without a ROS context.
"""
from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

Validator = Callable[[Any], str | None]
"""Returns None when a value is acceptable, else the reason it is not."""

TYPES = ("bool", "integer", "double", "string", "bool_array", "integer_array", "double_array", "string_array")
"""rclpy parameter type names (``rclpy.parameter.Parameter.Type`` lower-cased)."""


def _infer_type(default: Any) -> str:
    if isinstance(default, bool):
        return "bool"
    if isinstance(default, int):
        return "integer"
    if isinstance(default, float):
        return "double"
    if isinstance(default, str):
        return "string"
    if isinstance(default, (list, tuple)) and default:
        return _infer_type(default[0]) + "_array"
    raise ValueError(f"cannot infer a parameter type from default {default!r}: give type=")


@dataclass(frozen=True)
class ParamSpec:
    """One node parameter.

    ``default`` None declares a typed parameter without a value (``type`` is
    then required).  ``bounds`` becomes the descriptor's floating-point or
    integer range (rclpy enforces it); ``limits`` states in words what the
    ``validator`` accepts, for the documentation.
    """

    name: str
    default: Any
    description: str
    type: str = ""
    bounds: tuple[float, float] | None = None
    limits: str = ""
    validator: Validator | None = field(default=None, compare=False)
    read_only: bool = False
    default_text: str = ""
    """shown instead of ``default`` when the node computes the default at start-up"""

    def __post_init__(self) -> None:
        kind = self.type or _infer_type(self.default)
        if kind not in TYPES:
            raise ValueError(f"{self.name}: type {kind!r} is not one of {TYPES}")
        object.__setattr__(self, "type", kind)

    def with_(self, **changes: Any) -> "ParamSpec":
        """A copy with some fields changed (a per-sensor name, a run-time default)."""
        return replace(self, **changes)

    @property
    def default_shown(self) -> str:
        """The default as documented."""
        return self.default_text or format_value(self.default)

    @property
    def range_text(self) -> str:
        """The accepted values in words: the bounds, the limits, or both."""
        parts = []
        if self.bounds is not None:
            lo, hi = self.bounds
            parts.append(f"[{format_value(lo)}, {format_value(hi)}]")
        if self.limits:
            parts.append(self.limits)
        return "; ".join(parts)


def format_value(value: Any) -> str:
    """A default as a user writes it after ``-p name:=``."""
    if value is None:
        return "(unset)"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        text = f"{value:.6g}"
        return text if any(c in text for c in ".en") else text + ".0"
    if isinstance(value, str):
        return repr(value) if value == "" or value.strip() != value else value
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(repr(v) if isinstance(v, str) else format_value(v) for v in value) + "]"
    return str(value)


def help_requested(argv: Sequence[str]) -> bool:
    """``-h`` or ``--help`` among the node's own arguments (before ``--ros-args``)."""
    own = list(argv)
    if "--ros-args" in own:
        own = own[:own.index("--ros-args")]
    return "-h" in own or "--help" in own


def first_paragraph(doc: str | None) -> str:
    """The first paragraph of a docstring, joined into one line."""
    if not doc:
        return ""
    paragraph = doc.strip().split("\n\n")[0]
    return " ".join(line.strip() for line in paragraph.splitlines())


def format_parameters(parameters: Iterable[ParamSpec], width: int = 100) -> str:
    """The parameter section of a ``--help``: one entry per parameter (type, default, meaning, accepted values)."""
    import textwrap

    lines = ["parameters (--ros-args -p NAME:=VALUE, or --params-file FILE):"]
    for p in parameters:
        head = f"  {p.name} ({p.type}, default {p.default_shown}"
        head += ", read-only)" if p.read_only else ")"
        lines.append(head)
        text = p.description + (f" [accepts: {p.range_text}]" if p.range_text else "")
        lines += textwrap.wrap(text, width, initial_indent="      ", subsequent_indent="      ")
    return "\n".join(lines) + "\n"


def format_help(prog: str, summary: str, parameters: Iterable[ParamSpec], width: int = 100) -> str:
    """``--help`` text of a node executable: usage, summary and the parameter section."""
    import textwrap

    lines = [f"usage: {prog} [-h] [--ros-args [-p NAME:=VALUE ...] [--params-file FILE] [-r FROM:=TO ...]]", ""]
    if summary:
        lines += textwrap.wrap(summary, width) + [""]
    return "\n".join(lines) + "\n" + format_parameters(parameters, width)
