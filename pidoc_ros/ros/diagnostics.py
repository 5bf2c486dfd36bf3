"""Statuses on /diagnostics: key/value pairs as text, levels by name, stamped by the caller."""
from __future__ import annotations

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

LEVELS = {"OK": DiagnosticStatus.OK, "WARN": DiagnosticStatus.WARN,
          "ERROR": DiagnosticStatus.ERROR}


def diagnostic_status(name: str, level: str, message: str, values: dict,
                      hardware_id: str = "vdp") -> DiagnosticStatus:
    return DiagnosticStatus(level=LEVELS[level], name=name, message=message,
                            hardware_id=hardware_id,
                            values=[KeyValue(key=k, value=_format(v)) for k, v in values.items()])


def diagnostic_array(stamp: Time, statuses: list[DiagnosticStatus]) -> DiagnosticArray:
    """`stamp`: the node clock's now (simulated time under use_sim_time), or for the simulator
    the simulated time it has reached."""
    array = DiagnosticArray(status=statuses)
    array.header.stamp = stamp
    return array


def _format(value) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)
