"""The voter's outgoing messages, built by pure functions from an Outcome: no graph, no node."""
import numpy as np
import pytest

from vpr_msgs_py import BallotData
from vpr_voter.node.synchroniser import SyncConfig
from vpr_voter.node.core import VoterCore, VotingSettings

pytestmark = pytest.mark.ros  # the rclpy message types (built by `make`), not a graph


def outcome(poses=None, sequence=None):
    from vpr_voter.stages.sequence import SequenceSettings

    settings = VotingSettings(rule="borda", ranking_size=2, sequence=sequence or SequenceSettings())
    core = VoterCore(SyncConfig(voters=("hog", "sad", "cohog"), reference_count=100), settings, poses)
    ballots = [BallotData(1_600_000_000 * 10**9 + 5, name, "corridor/ref", np.array(ids), np.linspace(1, 0.5, len(ids)),
                          frame_id="camera") for name, ids in (("hog", [7, 8, 9]), ("sad", [7, 9]))]
    core.add(ballots[0], 0.0)
    core.add(BallotData(ballots[0].stamp_ns, "cohog", "corridor/ref", np.zeros(0, np.int64), np.zeros(0)), 0.0)
    [result] = core.add(ballots[1], 0.0)
    return result


def test_a_place_match_carries_the_decision_the_cut_ranking_and_who_voted():
    from vpr_voter.node.messages import place_match

    msg = place_match(outcome(), latency_s=0.004)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id) == (1_600_000_000, 5, "camera")
    assert msg.reference_id == 7 and msg.rule == "borda" and msg.refused_rule == ""
    assert list(msg.ranking) == [7, 8] and len(msg.ranking_scores) == 2  # ranking_size = 2; 8 ties 9, wins on "total"
    assert list(msg.voters) == ["hog", "sad"] and list(msg.abstained) == ["cohog"] and list(msg.missing) == []
    assert msg.confidence == pytest.approx(msg.rule_confidence) and msg.sequence == ""
    assert msg.decision_latency == pytest.approx(0.004)


def test_the_sequence_stage_fills_its_fields():
    from vpr_voter.stages.sequence import SequenceSettings
    from vpr_voter.node.messages import place_match

    msg = place_match(outcome(sequence=SequenceSettings("path", sequence_length=3)), latency_s=0.0)
    assert msg.sequence == "path" and msg.sequence_ranking[0] == msg.reference_id == 7
    assert len(msg.sequence_ranking) <= 2 and 0 < msg.sequence_confidence <= 1


def test_a_pose_is_the_matched_places_in_the_map_frame_with_its_covariance():
    from vpr_voter.node.messages import pose_with_covariance

    poses = [(float(i), 2.0 * i, 0.0, 0.0, 0.0, 0.0, 1.0) for i in range(100)]
    result = outcome(poses)
    msg = pose_with_covariance(result, "map")
    assert msg.header.frame_id == "map" and (msg.pose.pose.position.x, msg.pose.pose.position.y) == (7.0, 14.0)
    assert np.allclose(np.reshape(msg.pose.covariance, (6, 6)), result.pose.covariance)
    assert pose_with_covariance(outcome(), "map") is None  # a map without poses: no pose message
