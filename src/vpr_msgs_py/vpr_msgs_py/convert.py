"""vpr_msgs/Ballot messages to and from `BallotData`.

`ballot_from_msg` reads either an rclpy message or a rosbags one (the same fields); `ballot_to_bag`
builds a rosbags one (the nodes build their rclpy Ballot themselves). Nothing here imports rclpy.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from vpr_msgs_py.ballot import BallotData
from vpr_msgs_py.stamps import ns_to_stamp, stamp_to_ns


def ballot_from_msg(msg: Any) -> BallotData:
    """Validated `BallotData` of a Ballot message; raises InvalidBallotError naming the problem."""
    return BallotData(
        stamp_ns=stamp_to_ns(msg.header.stamp),
        technique=str(msg.technique),
        reference_set=str(msg.reference_set),
        ids=np.asarray(msg.ids, dtype=np.int64),
        scores=np.asarray(msg.scores, dtype=np.float64),
        compute_time=float(msg.compute_time),
        reference_count=int(msg.reference_count),
        frame_id=str(msg.header.frame_id),
    )


def ballot_to_bag(ballot: BallotData, store: Any) -> Any:
    """A rosbags `vpr_msgs/msg/Ballot` of the typestore `store` (see `typestore.vpr_typestore`)."""
    types = store.types
    sec, nanosec = ns_to_stamp(ballot.stamp_ns)
    header = types["std_msgs/msg/Header"](
        stamp=types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id=ballot.frame_id
    )
    return types["vpr_msgs/msg/Ballot"](
        header=header,
        technique=ballot.technique,
        reference_set=ballot.reference_set,
        ids=ballot.ids.astype(np.uint32),
        scores=ballot.scores.astype(np.float32),
        compute_time=float(ballot.compute_time),
        reference_count=int(ballot.reference_count),
    )
