"""The voter's outgoing messages, built by pure functions from an `Outcome` (tested without a graph).

rclpy's message types are imported when a function runs, so the module imports without ROS.
"""
from __future__ import annotations

from typing import Any

from vpr_msgs_py.stamps import ns_to_stamp
from vpr_voter.node.core import Outcome


def place_match(outcome: Outcome, latency_s: float) -> Any:
    """The vpr_msgs/PlaceMatch of a decided frame (header: the frame's stamp and camera frame)."""
    from vpr_msgs.msg import PlaceMatch

    d, r = outcome.decision, outcome.result
    msg = PlaceMatch()
    msg.header.stamp.sec, msg.header.stamp.nanosec = ns_to_stamp(d.stamp_ns)
    msg.header.frame_id = d.ballots[0].frame_id if d.ballots else ""
    msg.reference_id = int(outcome.winner)
    msg.confidence = float(outcome.confidence)
    msg.rule = r.rule
    msg.refused_rule = r.refused_rule
    msg.reference_set = d.reference_set
    msg.voters = list(d.voters)
    msg.missing = list(d.missing)
    msg.abstained = list(d.abstained)
    msg.ranking = [int(i) for i in outcome.ranking]
    msg.ranking_scores = [float(s) for s in outcome.ranking_scores]
    msg.rule_confidence = float(r.confidence)
    if outcome.sequence is not None:
        msg.sequence = outcome.sequence_name
        msg.sequence_ranking = [int(i) for i in outcome.sequence_ranking]
        msg.sequence_scores = [float(x) for x in outcome.sequence_scores]
        msg.sequence_confidence = float(outcome.sequence.confidence)
    msg.decision_latency = float(latency_s)
    return msg


def pose_with_covariance(outcome: Outcome, map_frame: str) -> Any | None:
    """The geometry_msgs/PoseWithCovarianceStamped of the outcome's pose in `map_frame` (None without one)."""
    from geometry_msgs.msg import PoseWithCovarianceStamped

    estimate = outcome.pose
    if estimate is None:
        return None
    msg = PoseWithCovarianceStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = ns_to_stamp(outcome.decision.stamp_ns)
    msg.header.frame_id = map_frame
    p = msg.pose.pose
    p.position.x, p.position.y, p.position.z = (float(v) for v in estimate.position)
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = (float(v) for v in estimate.orientation)
    msg.pose.covariance = [float(v) for v in estimate.covariance.ravel()]
    return msg

