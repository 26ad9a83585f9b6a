"""Diagnostic statuses (`vpr_msgs_py.diagnostics.Status`) as a diagnostic_msgs/DiagnosticArray."""
from __future__ import annotations

from typing import Any, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from vpr_msgs_py.diagnostics import Status


def diagnostic_array(statuses: Sequence[Status], stamp: Any) -> Any:
    """A diagnostic_msgs/DiagnosticArray of the statuses, stamped `stamp` (a builtin_interfaces/Time)."""
    array = DiagnosticArray()
    array.header.stamp = stamp
    levels = {"OK": DiagnosticStatus.OK, "WARN": DiagnosticStatus.WARN, "ERROR": DiagnosticStatus.ERROR}
    for s in statuses:
        array.status.append(DiagnosticStatus(level=levels[s.level], name=s.name, message=s.message,
                                             hardware_id=s.hardware_id,
                                             values=[KeyValue(key=k, value=v) for k, v in s.values]))
    return array
