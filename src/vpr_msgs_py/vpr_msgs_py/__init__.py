"""ROS-free helpers for the vpr_msgs interfaces.

- `ballot`: the `BallotData` value type and its validation,
- `convert`: `vpr_msgs` messages (rclpy's or rosbags') to and from `BallotData` and numpy arrays,
- `typestore`: a rosbags typestore with the `vpr_msgs` types registered, for bag I/O without rclpy,
- `stamps`: header stamps as integer nanoseconds.
"""
from vpr_msgs_py.ballot import BallotData, validate_ballot
from vpr_msgs_py.errors import InvalidBallotError
from vpr_msgs_py.stamps import ns_to_stamp, stamp_to_ns

__all__ = ["BallotData", "InvalidBallotError", "ns_to_stamp", "stamp_to_ns", "validate_ballot"]
