"""The voter node's ROS interface as data: its parameters, its topics and its diagnostics.

The node declares exactly these parameters (descriptors, ranges, `--help`), and the node sections of
docs/ros-interface.md are checked against these tables by a test.
"""
from __future__ import annotations

from vpr_msgs_py.parameters import Param
from vpr_msgs_py.topics import Topic
from vpr_voter.voting.profile import parse_tie_break
from vpr_voter.voting.rules import get_rule
from vpr_voter.voting.vote import DEFAULT_FALLBACK_RULE
from vpr_voter.voting.weights import parse_weights


def _rule(name: str) -> None:
    get_rule(name)


def _weights(text: str) -> None:
    parse_weights(text)


def _tie_break(text: str) -> None:
    parse_tie_break(text)


# Names the voter no longer has, refused with what to use instead.
RENAMED_PARAMETERS = {
    "top_k": "the voter's top_k is now ranking_size (the ids of PlaceMatch's ranking); the K the rule votes at "
             "(vpr-evaluate --top-k, the paper's K) is ballot_depth, and a technique's top_k is its ballot's length",
}

VOTER_PARAMETERS: tuple[Param, ...] = (
    Param("rule", "condorcet", "voting rule (see the rule table)", validate=_rule),
    Param("fallback_rule", DEFAULT_FALLBACK_RULE, "rule that decides a frame the rule refuses (kemeny beyond its exact bound)",
          validate=_rule),
    Param("ranking_size", 10, "ids of the fused ranking in PlaceMatch (0 = all); the K the rule votes at is "
          "ballot_depth", minimum=0, maximum=100_000),
    Param("voters", (), "techniques to expect; ballots of others are ignored (empty: learned from arrivals)"),
    Param("min_voters", 1, "fewest ballots a frame needs after the timeout (else it is dropped)", minimum=1,
          maximum=1000),
    Param("timeout", 0.5, "seconds a frame waits for missing ballots", minimum=0.0, maximum=60.0),
    Param("slop", 0.0, "seconds two stamps may differ and still be one frame", minimum=0.0, maximum=10.0),
    Param("max_pending", 1000, "frames waiting at most (the oldest is decided beyond it); a burst after a "
          "stalled link can hold hundreds", minimum=1,
          maximum=100_000),
    Param("max_stamp_jump", 10.0, "seconds a stamp may lie from the newest accepted one (else rejected; "
          "a whole stream that moves resets the voter)", minimum=0.001, maximum=1e9),
    Param("max_ids", 1000, "longest ballot accepted (longer ones are rejected unread)", minimum=1,
          maximum=1_000_000),
    Param("ballot_depth", 0, "ids of each ballot the rule reads, its first ones (0 = all): the K of "
          "vpr-evaluate --top-k and --select, so that technique ballots of top_k 20 can be voted at K = 5", minimum=0,
          maximum=1_000_000),
    Param("reference_set", "", "the reference map ballots must name (empty: the map's, or learned from the "
          "first decided frame, then fixed)"),
    Param("reference_count", 0, "references in the map; ids at or beyond it are rejected (0: the map's, or "
          "learned from the first frame)", minimum=0, maximum=2**32 - 1),
    Param("weights", "", "per-technique weights, 'hog=1.5,sad=0.5' or a YAML/JSON file", validate=_weights,
          when="start", path=True),
    Param("tie_break", "total,id", "tie-break chain after the rule's score: 'total,id' or 'id'",
          validate=_tie_break),
    Param("ballot_topic", "vpr/ballots", "ballots to vote on (vpr_msgs/Ballot)", when="configure"),
    Param("match_topic", "vpr/place_match", "decisions (vpr_msgs/PlaceMatch)", when="configure"),
    Param("pose_topic", "vpr/pose", "pose of the matched place (geometry_msgs/PoseWithCovarianceStamped)",
          when="configure"),
    Param("reference", "", "map bag: its reference poses give the pose output, its name and size fix "
          "reference_set and reference_count (optional)", when="configure", path=True),
    Param("map_frame", "map", "frame_id of the published pose"),
    Param("min_confidence", 0.0, "no pose is published below this confidence", minimum=0.0, maximum=1.0),
    Param("pose_candidates", 5, "top-ranked places whose poses make the pose and its covariance", minimum=1,
          maximum=1000),
    Param("position_sigma_floor", 0.5, "metres added (as a standard deviation) to the position spread",
          minimum=0.0, maximum=1e6),
    Param("yaw_sigma_floor", 0.05, "radians added (as a standard deviation) to the heading spread",
          minimum=0.0, maximum=10.0),
    Param("sequence", "none", "sequence stage after the rule: none, path (best straight path through the last "
          "sequence_length frames) or hmm (a forward filter over places)", choices=("none", "path", "hmm")),
    Param("sequence_length", 10, "frames the path stage searches (L)", minimum=1, maximum=10_000),
    Param("velocity_min", 0.8, "slowest path, reference places per frame (negative: reversing)", minimum=-1000.0,
          maximum=1000.0),
    Param("velocity_max", 1.2, "fastest path, reference places per frame", minimum=-1000.0, maximum=1000.0),
    Param("velocity_steps", 5, "velocities from velocity_min to velocity_max, evenly spaced", minimum=1, maximum=1000),
    Param("hmm_band", 1, "+-places around the hmm's expected step", minimum=0, maximum=10_000),
    Param("hmm_floor", 1.0, "an unlisted place's hmm emission (the fused winner's is 1 + hmm_floor)",
          minimum=1e-9, maximum=1e6),
    Param("hmm_lost", 0.03, "P(the hmm leaves the map for its lost state) a frame (0: no lost state)", minimum=0.0,
          maximum=1.0),
    Param("hmm_return", 0.3, "P(the hmm's lost state returns to the map, at a uniform place) a frame", minimum=0.0,
          maximum=1.0),
    Param("hmm_lost_emission", 1.1, "the hmm lost state's emission (beside a place's hmm_floor + observation)",
          minimum=1e-9, maximum=1e6),
    Param("calibration", "", "calibration file of vpr-evaluate --calibrate: PlaceMatch.confidence becomes "
          "P(correct) (it must hold an entry for the rule and sequence stage, and for K = ballot_depth when set)",
          when="start", path=True),
    Param("record", "", "JSON-lines file every decision is appended to (optional)", when="start", path=True),
    Param("autostart", True, "configure and activate at start (false: wait for a lifecycle manager)",
          when="start"),
)

VOTER_TOPICS: tuple[Topic, ...] = (
    Topic("vpr/ballots", "vpr_msgs/msg/Ballot", "subscribes", "reliable, keep last 1000",
          "ballots of every technique (parameter ballot_topic)"),
    Topic("vpr/place_match", "vpr_msgs/msg/PlaceMatch", "publishes", "reliable, keep last 1000",
          "one decision per frame (parameter match_topic)"),
    Topic("vpr/pose", "geometry_msgs/msg/PoseWithCovarianceStamped", "publishes", "reliable, keep last 10",
          "pose of the matched place, with `reference` set to a map with poses (parameter pose_topic)"),
    Topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", "publishes", "reliable, keep last 10",
          "1 Hz: per technique and for the decisions (see below)"),
)
