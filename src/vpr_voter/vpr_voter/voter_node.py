"""Node `voter`: synchronise each frame's ballots, vote with the rule chosen at run time, publish the place.

    ros2 run vpr_voter voter --ros-args -p rule:=condorcet

Subscribes vpr_msgs/Ballot; publishes vpr_msgs/PlaceMatch, diagnostic_msgs/DiagnosticArray on
/diagnostics (1 Hz), and, when the reference set (a dataset bag named by `reference`) carries poses,
geometry_msgs/PoseWithCovarianceStamped of the matched place. `ros2 param set /voter rule borda`
takes effect from the next frame; an unknown rule or invalid weights are rejected with the reason.
"""
from __future__ import annotations

import json
import sys
import time

import numpy as np

from vpr_msgs_py.dataset import BALLOT_TOPIC, MATCH_TOPIC
from vpr_msgs_py.node_main import run_node
from vpr_voter.latency import LatencyWindow

PARAMETERS = [
    ("rule", "voting rule (default condorcet); see README for the list"),
    ("top_k", "ids of the fused ranking in PlaceMatch (default 10; 0 = all)"),
    ("voters", "techniques to expect (default: learned from arrivals)"),
    ("min_voters", "fewest ballots a frame needs after timeout (default 1)"),
    ("timeout", "seconds a frame waits for missing ballots (default 0.5)"),
    ("slop", "seconds two stamps may differ and still be one frame (default 0)"),
    ("max_pending", "frames waiting at most (default 100)"),
    ("weights", "'hog=1.5,sad=0.5' or a YAML/JSON weights file"),
    ("tie_break", "'total,id' (default) or 'id'"),
    ("ballot_topic", f"default {BALLOT_TOPIC}"),
    ("match_topic", f"default {MATCH_TOPIC}"),
    ("pose_topic", "PoseWithCovarianceStamped of the matched place (default /vpr/pose)"),
    ("reference", "dataset bag whose reference poses give the pose output (optional)"),
    ("pose_sigma", "metres of position standard deviation at confidence 1 (default 1.0)"),
    ("record", "JSON-lines file to append every decision to (optional)"),
]


def create_node():
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import PoseWithCovarianceStamped
    from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from vpr_msgs.msg import Ballot, PlaceMatch

    from vpr_msgs_py.convert import ballot_from_msg
    from vpr_msgs_py.errors import InvalidBallotError
    from vpr_msgs_py.stamps import ns_to_stamp
    from vpr_voter.profile import parse_tie_break
    from vpr_voter.rules import RULES, get_rule
    from vpr_voter.synchroniser import SyncConfig, Synchroniser
    from vpr_voter.voting import vote
    from vpr_voter.weights import parse_weights, weights_for

    class VoterNode(Node):
        def __init__(self) -> None:
            super().__init__("voter")
            d = lambda text: ParameterDescriptor(description=text)  # noqa: E731
            self.rule = self.declare_parameter("rule", "condorcet", d(f"voting rule: {', '.join(RULES)}")).value
            get_rule(self.rule)
            self.top_k = int(self.declare_parameter("top_k", 10, d("ids in the fused ranking (0 = all)")).value)
            voters = [v for v in self.declare_parameter("voters", [""], d("techniques to expect")).value if v]
            config = SyncConfig(
                voters=tuple(voters),
                min_voters=int(self.declare_parameter("min_voters", 1, d("fewest ballots per frame")).value),
                timeout=float(self.declare_parameter("timeout", 0.5, d("seconds to wait for ballots")).value),
                slop_ns=int(float(self.declare_parameter("slop", 0.0, d("stamp tolerance (s)")).value) * 1e9),
                max_pending=int(self.declare_parameter("max_pending", 100, d("frames waiting at most")).value),
            )
            self.weights = parse_weights(self.declare_parameter("weights", "", d("technique=weight,...")).value)
            self.tie_break = self.declare_parameter("tie_break", "total,id", d("tie-break chain")).value
            parse_tie_break(self.tie_break)
            ballot_topic = self.declare_parameter("ballot_topic", BALLOT_TOPIC).value
            match_topic = self.declare_parameter("match_topic", MATCH_TOPIC).value
            pose_topic = self.declare_parameter("pose_topic", "/vpr/pose").value
            reference = self.declare_parameter("reference", "").value
            self.pose_sigma = float(self.declare_parameter("pose_sigma", 1.0).value)
            record = self.declare_parameter("record", "").value
            self.record = open(record, "a") if record else None
            self.sync = Synchroniser(config)
            self.latencies = LatencyWindow(10_000)  # seconds from a frame's last ballot to its publish
            self.poses = self.load_poses(reference)
            reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
            self.publisher = self.create_publisher(PlaceMatch, match_topic, reliable)
            self.pose_publisher = self.create_publisher(PoseWithCovarianceStamped, pose_topic, 10) if self.poses else None
            self.diagnostics = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
            self.create_subscription(Ballot, ballot_topic, self.on_ballot, reliable)
            self.create_timer(0.01, self.on_tick)
            self.create_timer(1.0, self.publish_diagnostics)
            self.add_on_set_parameters_callback(self.on_set_parameters)
            self._types = (PlaceMatch, PoseWithCovarianceStamped, DiagnosticArray, DiagnosticStatus, KeyValue)
            self.get_logger().info(f"voting with {self.rule} on {ballot_topic} -> {match_topic}")

        def load_poses(self, reference: str):
            if not reference:
                return None
            from vpr_technique_nodes.reference import load_reference

            poses = load_reference(reference).poses
            return poses if any(p is not None for p in poses) else None

        def on_set_parameters(self, params):
            changes = {}
            for p in params:
                try:
                    if p.name == "rule":
                        get_rule(p.value)
                    elif p.name == "weights":
                        changes["weights"] = parse_weights(p.value)
                    elif p.name == "tie_break":
                        parse_tie_break(p.value)
                    elif p.name == "top_k" and int(p.value) < 0:
                        raise ValueError("top_k must be >= 0")
                except ValueError as error:
                    return SetParametersResult(successful=False, reason=str(error))
            for p in params:
                if p.name == "rule":
                    self.rule = p.value
                elif p.name == "tie_break":
                    self.tie_break = p.value
                elif p.name == "top_k":
                    self.top_k = int(p.value)
            if "weights" in changes:
                self.weights = changes["weights"]
            return SetParametersResult(successful=True)

        def on_ballot(self, msg) -> None:
            now = time.monotonic()
            try:
                ballot = ballot_from_msg(msg)
            except InvalidBallotError as error:
                self.sync.malformed(msg.technique)
                self.get_logger().warning(f"dropped a malformed ballot: {error}", throttle_duration_sec=10.0)
                return
            for decision in self.sync.add(ballot, now):
                self.decide(decision, arrival=now)

        def on_tick(self) -> None:
            now = time.monotonic()
            for decision in self.sync.poll(now):
                self.decide(decision, arrival=now)

        def decide(self, decision, arrival: float) -> None:
            PlaceMatch, PoseWithCovarianceStamped = self._types[:2]
            names = list(decision.voters)
            result = vote(self.rule, [(b.ids, b.scores) for b in decision.ballots],
                          weights=weights_for(names, self.weights), tie_break=self.tie_break)
            first = decision.ballots[0]
            msg = PlaceMatch()
            msg.header.stamp.sec, msg.header.stamp.nanosec = ns_to_stamp(decision.stamp_ns)
            msg.header.frame_id = first.frame_id
            msg.reference_id = int(result.winner)
            msg.confidence = float(result.confidence)
            msg.rule = self.rule
            msg.reference_set = decision.reference_set
            msg.voters = names
            msg.missing = list(decision.missing)
            keep = len(result.ranking) if self.top_k == 0 else self.top_k
            msg.ranking = [int(i) for i in result.ranking[:keep]]
            msg.ranking_scores = [float(s) for s in result.scores[:keep]]
            msg.decision_latency = float(time.monotonic() - decision.first_arrival)
            self.publisher.publish(msg)
            if decision.complete:  # a timed-out frame waited on purpose; its latency is the timeout's
                self.latencies.add(time.monotonic() - decision.last_arrival)
            if self.pose_publisher is not None and 0 <= result.winner < len(self.poses) and self.poses[result.winner]:
                self.publish_pose(msg.header, self.poses[result.winner], result.confidence)
            if self.record:
                self.record.write(json.dumps({"stamp_ns": decision.stamp_ns, "rule": self.rule, "winner": int(result.winner),
                                              "confidence": round(float(result.confidence), 9), "voters": names,
                                              "missing": list(decision.missing)}) + "\n")
                self.record.flush()

        def publish_pose(self, header, pose, confidence: float) -> None:
            PoseWithCovarianceStamped = self._types[1]
            out = PoseWithCovarianceStamped()
            out.header = header
            out.header.frame_id = "map"
            p = out.pose.pose
            p.position.x, p.position.y, p.position.z = pose[:3]
            p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = pose[3:]
            variance = (self.pose_sigma / max(confidence, 0.05)) ** 2  # grows as confidence falls
            cov = np.zeros((6, 6))
            cov[np.diag_indices(6)] = [variance] * 3 + [variance / 10.0] * 3
            out.pose.covariance = cov.ravel().tolist()
            self.pose_publisher.publish(out)

        def publish_diagnostics(self) -> None:
            _, _, DiagnosticArray, DiagnosticStatus, KeyValue = self._types
            array = DiagnosticArray()
            array.header.stamp = self.get_clock().now().to_msg()
            for technique in sorted(set(self.sync.counts) | set(self.sync.expected())):
                counts = self.sync.counts[technique]
                status = DiagnosticStatus(name=f"vpr_voter: ballots of {technique}", hardware_id=technique)
                status.level = DiagnosticStatus.OK if not counts["missing"] else DiagnosticStatus.WARN
                status.message = "ok" if not counts["missing"] else f"{counts['missing']} frames without its ballot"
                status.values = [KeyValue(key=k, value=str(counts[k])) for k in
                                 ("received", "missing", "late", "duplicate", "wrong_reference_set", "malformed")]
                array.status.append(status)
            voter = DiagnosticStatus(name="vpr_voter: decisions", hardware_id="voter", level=DiagnosticStatus.OK,
                                     message=f"rule {self.rule}")
            voter.values = [KeyValue(key="decided", value=str(self.sync.frames["decided"])),
                            KeyValue(key="dropped", value=str(self.sync.frames["dropped"])),
                            KeyValue(key="evicted", value=str(self.sync.frames["evicted"])),
                            KeyValue(key="pending", value=str(len(self.sync.pending))),
                            KeyValue(key="latency_p50_ms", value=f"{self.latencies.percentile(50) * 1e3:.3f}"),
                            KeyValue(key="latency_p99_ms", value=f"{self.latencies.percentile(99) * 1e3:.3f}"),
                            KeyValue(key="latency_max_ms", value=f"{self.latencies.maximum * 1e3:.3f}"),
                            KeyValue(key="latency_samples", value=str(self.latencies.count)),
                            KeyValue(key="latency_window", value=str(len(self.latencies)))]
            array.status.append(voter)
            self.diagnostics.publish(array)

    return VoterNode()


def main(argv: list[str] | None = None) -> int:
    return run_node(create_node, "vpr-voter", __doc__.splitlines()[0], PARAMETERS, argv)


if __name__ == "__main__":
    sys.exit(main())
