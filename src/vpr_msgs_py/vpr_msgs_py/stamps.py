"""Header stamps (builtin_interfaces/Time) as integer nanoseconds, the key of a frame."""
from __future__ import annotations

from typing import Any

NS_PER_S = 1_000_000_000


def stamp_to_ns(stamp: Any) -> int:
    """Nanoseconds of a Time-like object with `sec` and `nanosec` (rclpy or rosbags message)."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> tuple[int, int]:
    """(sec, nanosec) of a non-negative nanosecond count."""
    if ns < 0:
        raise ValueError(f"a header stamp cannot be negative, got {ns} ns")
    return divmod(int(ns), NS_PER_S)
