"""ROS-free helpers for the vpr_msgs interfaces, and what the vpr nodes share.

- `ballot`: the `BallotData` value type and its one validation (`VotingInputError`, `errors`),
- `convert`: `vpr_msgs` messages (rclpy's or rosbags') to and from `BallotData` and numpy arrays,
- `typestore`, `bags`: a rosbags typestore with the `vpr_msgs` types, bag I/O without rclpy,
- `dataset`, `dataset_bags`: the dataset bags' conventions and their readers (maps, poses, queries),
- `images`: sensor_msgs images to and from numpy arrays, any depth decoded to 8 bits,
- `stamps`: header stamps as integer nanoseconds,
- for the nodes: `parameters` (one table per node), `topics`, `diagnostics` (statuses and their names);
- `markdown`: the pipe tables of the docs and the evaluation reports;
- `ros`: the rclpy glue the nodes share (lifecycle base class, `main()`, declaring a table, publishing
  diagnostics), the only subpackage that imports rclpy.
"""
from vpr_msgs_py.ballot import BallotData, validate_ballot
from vpr_msgs_py.errors import InvalidBallotError, VotingInputError
from vpr_msgs_py.stamps import ns_to_stamp, stamp_to_ns

__all__ = ["BallotData", "InvalidBallotError", "VotingInputError", "ns_to_stamp", "stamp_to_ns", "validate_ballot"]
