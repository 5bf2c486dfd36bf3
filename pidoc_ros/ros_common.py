"""What the three nodes share: declared-and-validated parameters, QoS, diagnostics, main().

Kept apart from the numeric core: this is the only place besides the nodes that imports rclpy.
"""
from __future__ import annotations

import math
import signal
import sys
import threading
from dataclasses import dataclass
from typing import Any, Callable

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidParameterValueException, ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

# results: a late subscriber (ros2 topic echo started afterwards) still gets the latest
LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
# reading results: latched too, with room for a few that arrive while the reader is busy
RESULT_READER_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.TRANSIENT_LOCAL)
# samples: reliable with a deep history, so a fast simulator does not overrun a busy reader
SAMPLE_QOS = QoSProfile(depth=20000, reliability=ReliabilityPolicy.RELIABLE,
                        history=HistoryPolicy.KEEP_LAST)
# as rclcpp's ClockQoS: only the newest time matters
CLOCK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
DIAGNOSTICS_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)

EXIT_OK, EXIT_FAILED, EXIT_BAD_PARAMETERS = 0, 1, 2
LEVELS = {"OK": DiagnosticStatus.OK, "WARN": DiagnosticStatus.WARN, "ERROR": DiagnosticStatus.ERROR}


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: its default, what it means, its range, and a rule the range cannot say."""
    name: str
    default: Any
    description: str
    lower: float | None = None
    upper: float | None = None
    read_only: bool = False
    check: Callable[[Any], str | None] | None = None
    allow_inf: bool = False          # a range up to inf admits inf itself; most must not

    def problem(self, value) -> str | None:
        """Why `value` is refused, beyond what the declared range says; None if it is fine."""
        if self.lower is not None and isinstance(value, float) and math.isinf(value) \
                and not self.allow_inf:
            return f"must be finite (got {value})"
        return self.check(value) if self.check is not None else None

    def descriptor(self) -> ParameterDescriptor:
        descriptor = ParameterDescriptor(description=self.description, read_only=self.read_only)
        if self.lower is not None:
            if isinstance(self.default, bool) or not isinstance(self.default, (int, float)):
                raise TypeError(f"{self.name}: a range needs a numeric default")
            if isinstance(self.default, int):
                descriptor.integer_range = [IntegerRange(
                    from_value=int(self.lower),
                    to_value=int(self.upper) if self.upper is not None else 2**31 - 1, step=1)]
            else:
                descriptor.floating_point_range = [FloatingPointRange(
                    from_value=float(self.lower),
                    to_value=math.inf if self.upper is None else float(self.upper))]
        return descriptor


def declare_parameters(node: Node, specs: list[ParamSpec],
                       check_all: Callable[[dict], str | None] | None = None) -> None:
    """Declare `specs`; refuse values that break a rule, at start-up and when set later.

    `check_all` sees every parameter with the proposed changes applied, for rules that
    span several of them (or that a shared validator already knows).
    """
    by_name = {spec.name: spec for spec in specs}

    def validate(params) -> SetParametersResult:
        proposed = {p.name: p.value for p in params}
        for name, value in proposed.items():
            spec = by_name.get(name)
            if spec is not None:
                reason = spec.problem(value)
                if reason:
                    return SetParametersResult(successful=False, reason=f"{name}: {reason}")
        if check_all is not None:
            current = {name: node.get_parameter(name).value for name in by_name
                       if node.has_parameter(name)}
            if len(current) == len(by_name):          # all declared: check the combination
                reason = check_all({**current, **proposed})
                if reason:
                    return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(validate)
    for spec in specs:
        node.declare_parameter(spec.name, spec.default, spec.descriptor())
    if check_all is not None:
        reason = check_all(parameter_values(node, specs))
        if reason:
            raise InvalidParameterValueException("parameters", "", reason)


def parameter_values(node: Node, specs: list[ParamSpec]) -> dict:
    return {spec.name: node.get_parameter(spec.name).value for spec in specs}


def steady_timer(node: Node, period_s: float, callback):
    """A timer on the wall clock, which keeps running whatever use_sim_time says."""
    return node.create_timer(period_s, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))


def diagnostic_status(name: str, level: str, message: str, values: dict,
                      hardware_id: str = "vdp") -> DiagnosticStatus:
    return DiagnosticStatus(level=LEVELS[level], name=name, message=message,
                            hardware_id=hardware_id,
                            values=[KeyValue(key=k, value=_format(v)) for k, v in values.items()])


def diagnostic_array(node: Node, statuses: list[DiagnosticStatus]) -> DiagnosticArray:
    array = DiagnosticArray(status=statuses)
    array.header.stamp = node.get_clock().now().to_msg()
    return array


def _format(value) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def run_node(make_node: Callable[[], Node], args=None) -> int:
    """init, spin until Ctrl-C / SIGTERM / shutdown, tear down in order; the exit code.

    The signals only set a flag: the executor finishes the callback it is in, the node's
    `close()` stops its worker, and only then does the context go (rclpy's own handlers
    would invalidate the context under a publishing callback).
    """
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    rclpy.init(args=sys.argv if args is None else args,
               signal_handler_options=SignalHandlerOptions.NO)
    node = None
    code = EXIT_OK
    try:
        node = make_node()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (InvalidParameterValueException, ParameterException) as error:
        print(f"[ERROR] refused parameters: {error}", file=sys.stderr)
        code = EXIT_BAD_PARAMETERS
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if close is not None:
                code = max(code, close() or EXIT_OK)
            node.destroy_node()
        rclpy.try_shutdown()
    return code
