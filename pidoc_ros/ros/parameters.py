"""ROS parameters declared from the core's `Setting`s: descriptions, ranges, read-only flags,
and the same rules checked at start-up and whenever a value is set at run time."""
from __future__ import annotations

import math
from collections.abc import Callable

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import ParameterException
from rclpy.node import Node

from pidoc_ros.core.settings import Setting

INT32_MAX = 2**31 - 1


def descriptor(setting: Setting) -> ParameterDescriptor:
    """What `ros2 param describe` shows: the meaning, the rule, and a range where ROS has one.

    A floating-point range up to inf admits inf itself; `Setting.problem` refuses it unless
    the setting gives inf a meaning.
    """
    result = ParameterDescriptor(description=setting.help, read_only=setting.read_only,
                                 additional_constraints=f"must be {setting.rule()}")
    if setting.lower is None or setting.kind not in (int, float):
        return result
    if setting.kind is int:
        result.integer_range = [IntegerRange(
            from_value=int(setting.lower),
            to_value=INT32_MAX if setting.upper is None else int(setting.upper), step=1)]
    else:
        result.floating_point_range = [FloatingPointRange(
            from_value=float(setting.lower),
            to_value=math.inf if setting.upper is None else float(setting.upper))]
    return result


class CombinationRefused(ParameterException):
    """Values each within its own rule that together break one (rclpy's exceptions name a
    single parameter and wrap the reason in its own words)."""

    def __init__(self, reason: str):
        Exception.__init__(self, reason)


def declare_parameters(node: Node, settings: list[Setting],
                       check_all: Callable[[dict], str | None] | None = None) -> None:
    """Declare `settings`; refuse values that break a rule, at start-up and when set later.

    `check_all` sees every parameter with the proposed changes applied, for rules that span
    several of them (or that a shared validator already knows).
    """
    by_name = {setting.name: setting for setting in settings}

    def validate(params) -> SetParametersResult:
        proposed = {p.name: p.value for p in params}
        for name, value in proposed.items():
            setting = by_name.get(name)
            reason = setting.problem(value) if setting is not None else None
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
    for setting in settings:
        node.declare_parameter(setting.name, setting.default, descriptor(setting))
    if check_all is not None:
        reason = check_all(parameter_values(node, settings))
        if reason:
            raise CombinationRefused(reason)


def parameter_values(node: Node, settings: list[Setting]) -> dict:
    return {setting.name: node.get_parameter(setting.name).value for setting in settings}


def parameters_help(settings: list[Setting]) -> str:
    """The parameter table that `--help` prints: name, default, rule, meaning."""
    rows = [(s.name, _default_text(s.default), s.rule() + (", read-only" if s.read_only else ""),
             s.help) for s in settings]
    widths = [max(len(row[i]) for row in rows + [("name", "default", "rule", "")])
              for i in range(3)]
    lines = ["  " + "  ".join(cell.ljust(width) for cell, width in zip(row[:3], widths))
             + "  " + row[3] for row in [("name", "default", "rule", "meaning"), *rows]]
    return "\n".join(line.rstrip() for line in lines)


def _default_text(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float) and not math.isfinite(value):
        return "." + str(value)                       # YAML's .nan / .inf, as -p takes them
    return repr(value) if isinstance(value, str) else str(value)
