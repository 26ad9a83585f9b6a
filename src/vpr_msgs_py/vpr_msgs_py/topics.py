"""A node's topics as data (name, type, direction, QoS, purpose), for its interface table in docs/ros-interface.md.

Node topics are relative names (`vpr/ballots`), so `-r __ns:=/robot1` moves a whole ensemble and
remapping works; only `/diagnostics` is global, as ROS tools expect. In the root namespace they
resolve to the absolute names that dataset bags record (`/vpr/query/image`, ...).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from vpr_msgs_py.markdown import pipe_table


@dataclass(frozen=True)
class Topic:
    name: str
    type: str
    direction: str  # "subscribes" or "publishes"
    qos: str
    description: str


def markdown_table(topics: Sequence[Topic]) -> str:
    return "\n".join(pipe_table(["topic", "type", "direction", "QoS", "what"],
                                ([f"`{t.name}`", f"`{t.type}`", t.direction, t.qos, t.description] for t in topics)))
