"""What every node of the project shares at the rclpy edge: the main loop and
parameter declaration with descriptors and validation.

Pure cores never import this module.
"""
from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import ParameterUninitializedException
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from lidar_driver.node_stop import StopSignals, TeardownBound, spin_until_stopped
from lidar_driver.param_spec import ParamSpec, Validator, format_help, help_requested
from lidar_driver.params_files import ParamsFileError, check_params_files, node_name, params_files, rejection_line

RCLError = _rclpy.RCLError

__all__ = ["FinishingNode", "ParamSpec", "ParameterError", "ParameterSet", "Validator", "float_range", "int_range",
           "run_node"]


class FinishingNode(Node):
    """A node with work of its own to end before rclpy's teardown (threads to join,
    files to write): ``finish`` does it (idempotent; here nothing), ``destroy_node``
    calls it first, and run_node calls it outside the teardown's time bound."""

    def finish(self) -> None:
        """End the node's own work; the node is still valid (it may log)."""

    def destroy_node(self) -> None:
        """:meth:`finish`, then destroy the node."""
        self.finish()
        super().destroy_node()


def run_node(node_factory: Callable[[], Node], args: Sequence[str] | None = None,
             threads: int = 1, parameters: Sequence[ParamSpec] | None = None, summary: str = "") -> int:
    """rclpy main loop in the ros2/demos shape: init, spin, catch Ctrl-C and
    external shutdown, always destroy the node.  Returns a process exit code.

    At the end a FinishingNode's ``finish()`` stops its own work (threads, files);
    then rclpy's teardown and the process exit are bounded (node_stop.TeardownBound).

    With ``parameters`` given, ``-h``/``--help`` among the arguments before
    ``--ros-args`` prints ``summary`` and the parameter table and returns 0
    before rclpy is initialised."""
    argv = list(args if args is not None else sys.argv)
    if parameters is not None and help_requested(argv[1:]):
        prog = Path(argv[0]).name if argv else "node"
        sys.stdout.write(format_help(prog, summary, parameters))
        return 0
    prog = Path(argv[0]).name if argv else "node"
    with StopSignals() as stop:   # node_stop: the spin ends between callbacks, the context still valid
        try:
            check_params_files(argv)
            # rclpy's own handlers would shut the context down at the signal, before the node is destroyed
            rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
        except (ParamsFileError, RCLError) as exc:
            print(f"{prog}: {(str(exc) or repr(exc)).splitlines()[0]}", file=sys.stderr)
            return 2
        node = None
        code = 0
        try:
            node = node_factory()
            executor = MultiThreadedExecutor(threads) if threads > 1 else SingleThreadedExecutor()
            executor.add_node(node)
            spin_until_stopped(executor, stop.event)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        except ParameterError as exc:
            print(rejection_line(prog, node_name(argv), str(exc), params_files(argv)), file=sys.stderr)
            code = 2
        finally:
            stop.cleanup()
            if isinstance(node, FinishingNode):
                node.finish()
            with TeardownBound(prog, code):
                if node is not None:
                    node.destroy_node()
                rclpy.try_shutdown()
    return code


class ParameterError(ValueError):
    """A parameter value was rejected; the message says which and why."""


def float_range(lo: float, hi: float) -> list[FloatingPointRange]:
    """Descriptor ``floating_point_range`` [lo, hi] (rclpy rejects values outside)."""
    return [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]


def int_range(lo: int, hi: int) -> list[IntegerRange]:
    """Descriptor ``integer_range`` [lo, hi] (rclpy rejects values outside)."""
    return [IntegerRange(from_value=int(lo), to_value=int(hi), step=0)]


class ParameterSet:
    """Declares a node's parameters with descriptors and validators, rejects bad
    values at start-up (ParameterError) and at run time (a failed
    SetParametersResult with the reason), and calls ``on_change`` with the
    accepted new values."""

    def __init__(self, node: Node) -> None:
        self._node = node
        self._validators: dict[str, Validator] = {}
        self._listeners: list[Callable[[dict[str, Any]], None]] = []
        self._declaring: str | None = None
        """the parameter being declared: a rejected start-up override raises, no warning logged"""
        self._override_rejected: tuple[Any, str] | None = None
        """(value, reason) of the override the validator rejected during that declare"""
        node.add_on_set_parameters_callback(self._check)
        node.add_post_set_parameters_callback(self._notify)

    def declare(self, name: str, default: Any, description: str,
                validator: Validator | None = None, read_only: bool = False,
                param_type: Parameter.Type | None = None, **descriptor: Any) -> Any:
        """Declare one parameter (``param_type`` for one without a value); returns its current value."""
        if validator is not None:
            self._validators[name] = validator
        desc = ParameterDescriptor(description=description, read_only=read_only, **descriptor)
        value = default if param_type is None else param_type
        self._declaring, self._override_rejected = name, None
        try:
            param = self._node.declare_parameter(name, value, desc)
        except Exception as exc:  # rclpy raises several types for a bad override
            if self._override_rejected is not None:   # the validator's own words, not rclpy's wrapping
                bad, reason = self._override_rejected
                raise ParameterError(f"{name}={bad!r} rejected: {reason}") from exc
            raise ParameterError(f"{name}: {exc}") from exc
        finally:
            self._declaring = None
        current = param.value
        if validator is not None and current is not None:
            reason = validator(current)
            if reason:
                raise ParameterError(f"{name}={current!r} rejected: {reason}")
        return current

    def declare_spec(self, spec: ParamSpec, **overrides: Any) -> Any:
        """Declare ``spec`` (fields replaced by ``overrides``, e.g. a run-time
        default or a validator that needs the node); returns the current value."""
        if overrides:
            spec = spec.with_(**overrides)
        descriptor: dict[str, Any] = {}
        if spec.bounds is not None:
            lo, hi = spec.bounds
            if spec.type == "integer":
                descriptor["integer_range"] = int_range(int(lo), int(hi))
            else:
                descriptor["floating_point_range"] = float_range(lo, hi)
        param_type = getattr(Parameter.Type, spec.type.upper()) if spec.default is None else None
        return self.declare(spec.name, spec.default, spec.description, spec.validator,
                            spec.read_only, param_type, **descriptor)

    def declare_all(self, specs: Sequence[ParamSpec]) -> dict[str, Any]:
        """Declare every spec in order; their current values by name."""
        return {spec.name: self.declare_spec(spec) for spec in specs}

    def on_change(self, listener: Callable[[dict[str, Any]], None]) -> None:
        """Call ``listener`` with every accepted change (name -> new value)."""
        self._listeners.append(listener)

    def get(self, name: str) -> Any:
        """Current value; None for a typed parameter declared without a value."""
        if not self._node.has_parameter(name):
            return None
        try:
            return self._node.get_parameter(name).value
        except ParameterUninitializedException:
            return None

    def _check(self, params: list[Parameter]) -> SetParametersResult:
        for p in params:
            validator = self._validators.get(p.name)
            if validator is None or p.value is None:  # None: typed, declared without a value
                continue
            reason = validator(p.value)
            if reason:
                if self._declaring == p.name:   # a start-up override: declare() raises with the reason
                    self._override_rejected = (p.value, reason)
                else:
                    self._node.get_logger().warning(f"rejected {p.name}={p.value!r}: {reason}")
                return SetParametersResult(successful=False, reason=f"{p.name}: {reason}")
        return SetParametersResult(successful=True)

    def _notify(self, params: list[Parameter]) -> None:
        changed = {p.name: p.value for p in params}
        for listener in self._listeners:
            listener(changed)
