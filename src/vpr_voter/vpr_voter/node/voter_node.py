"""Node `voter`: synchronise each frame's ballots, vote with the rule chosen at run time, publish the place.

    ros2 run vpr_voter voter --ros-args -p rule:=condorcet

A managed (lifecycle) node: configure reads the map bag (`reference`: its poses, reference set and
size) and compiles the rules, activate subscribes to the ballots; with `autostart` (the default) it
does both at start. Subscribes vpr_msgs/Ballot on `vpr/ballots`; publishes vpr_msgs/PlaceMatch on
`vpr/place_match`, geometry_msgs/PoseWithCovarianceStamped on `vpr/pose` (with a posed map) and
diagnostic_msgs/DiagnosticArray on /diagnostics (1 Hz). Topic names are relative, so a namespace
(`-r __ns:=/robot1`) moves them. Every parameter is applied from the next frame or refused with the
reason (see `interface.VOTER_PARAMETERS` and `--help`).
"""
from __future__ import annotations

import sys
import time
from dataclasses import replace
from typing import Any

from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from rclpy.qos import QoSProfile, ReliabilityPolicy

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from std_srvs.srv import Trigger
from vpr_msgs.msg import Ballot, PlaceMatch

from vpr_msgs_py.convert import ballot_from_msg
from vpr_msgs_py.diagnostics import Status
from vpr_msgs_py.errors import InvalidBallotError
from vpr_msgs_py.parameters import help_text
from vpr_msgs_py.ros.diagnostics import diagnostic_array
from vpr_msgs_py.ros.managed_node import ManagedNode
from vpr_msgs_py.ros.node_main import NodeStartError, run_node
from vpr_voter.node.latency import LatencyWindow
from vpr_voter.stages.sequence import warm_up as warm_up_sequence
from vpr_voter.node.core import (Recorder, VoterCore, calibration_warning, min_confidence_warning, open_voting_warning,
                                  read_map, sync_config, voting_settings)
from vpr_voter.node.diagnostics import VoterDiagnostics
from vpr_voter.node.interface import RENAMED_PARAMETERS, VOTER_PARAMETERS
from vpr_voter.node.messages import place_match, pose_with_covariance
from vpr_voter.voting.vote import rules_to_compile, warm_up

TICK_S = 0.01
DIAGNOSTICS_S = 1.0
FALLBACK_WARN_EVERY_S = 60.0  # a rule that refuses frames may do so at every frame: once a minute, counted on /diagnostics
RELIABLE = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


class VoterNode(ManagedNode):
    def __init__(self, **kwargs: Any) -> None:
        self.from_map: dict[str, Any] = {}  # reference_set and reference_count read from the map bag
        self.core: VoterCore | None = None
        self.beyond_calibration_seen = 0  # the core's beyond_calibration count last warned about
        self.sequence_refused_seen = 0  # the core's sequence_refused count last warned about
        self.reported: dict[str, int] = {}  # the node's own /diagnostics counts at the previous report
        self.subscription = self.tick = self.diagnostics_timer = self.record = None
        self.match_publisher = self.pose_publisher = self.diagnostics_publisher = self.reset_service = None
        super().__init__("voter", lambda overrides: VOTER_PARAMETERS, RENAMED_PARAMETERS, **kwargs)

    def check_values(self, values: dict[str, Any]) -> None:
        sync_config(values), voting_settings(values)

    # --- lifecycle -------------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            values = dict(self.values)
            poses, self.from_map = None, {}
            if values["reference"]:
                map_poses = read_map(values["reference"])
                self.from_map = {"reference_set": map_poses.reference_set, "reference_count": len(map_poses.poses)}
                poses = map_poses.poses
            values = self.effective(values)
            self.core = VoterCore(sync_config(values), voting_settings(values), poses)
            self.beyond_calibration_seen = self.sequence_refused_seen = 0
            self.reported = {}
            compiled = warm_up(rules_to_compile([values["rule"]], values["fallback_rule"]), parallel=False,
                               say=self.get_logger().info, batch=False)  # it decides frame by frame
            stage = voting_settings(values).sequence
            if stage.enabled:  # the stage's kernels too, here rather than on the first frame
                compiled[f"sequence {stage.sequence}"] = warm_up_sequence(stage)
            self.record = Recorder(values["record"]) if values["record"] else None
        except (NodeStartError, ValueError, OSError) as error:
            return self.fail_start(error)
        self.latencies = LatencyWindow(10_000)  # complete frames: first ballot -> publish
        self.timed_out_latencies = LatencyWindow(10_000)
        self.diagnostics = VoterDiagnostics(self.get_fully_qualified_name())
        self.match_publisher = self.create_lifecycle_publisher(PlaceMatch, values["match_topic"], RELIABLE)
        self.pose_publisher = (self.create_lifecycle_publisher(PoseWithCovarianceStamped, values["pose_topic"], 10)
                               if self.core.poses else None)
        self.diagnostics_publisher = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.diagnostics_timer = self.create_timer(DIAGNOSTICS_S, self.publish_diagnostics, clock=self.steady)
        self.reset_service = self.create_service(Trigger, "~/reset_sequence", self.on_reset_sequence)
        self.configured = True
        posed = f", poses of {sum(p is not None for p in poses)} references" if poses else ""
        kernels = ", ".join(name for name in compiled if name.startswith("sequence"))
        for warning in (calibration_warning(values, self.core.settings), open_voting_warning(values),
                        min_confidence_warning(values)):  # before "configured:", which ends the configure's lines
            if warning:
                self.get_logger().warning(warning)
        fallback = (f"fallback {values['fallback_rule']}" if values["fallback_rule"] in compiled else
                    f"fallback {values['fallback_rule']} unused: {values['rule']} decides every frame")
        self.get_logger().info(f"configured: {values['rule']} ({fallback}{', ' + kernels if kernels else ''}, "
                               f"compiled in {sum(compiled.values()):.2f} s){posed}")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.subscription = self.create_subscription(Ballot, self.values["ballot_topic"], self.on_ballot, RELIABLE)
        self.tick = self.create_timer(TICK_S, self.on_tick, clock=self.steady)
        self.get_logger().info(f"voting with {self.values['rule']} on {self.subscription.topic_name} -> "
                               f"{self.match_publisher.topic_name}")
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.release("subscription", "tick")
        self.publish(self.core.flush())  # what is pending is decided now, while the publishers are active
        return super().on_deactivate(state)

    def close(self) -> None:
        self.release("subscription", "tick", "diagnostics_timer", "match_publisher", "pose_publisher",
                     "diagnostics_publisher", "reset_service")
        if self.record is not None:
            self.record.close()
            self.record = None
        self.core, self.configured = None, False

    # --- parameters ------------------------------------------------------------------------------
    def effective(self, values: dict[str, Any]) -> dict[str, Any]:
        """Parameter values with an empty reference_set / reference_count taken from the map bag."""
        return {**values, **{k: v for k, v in self.from_map.items() if not values[k]}}

    def parameters_applied(self) -> None:
        if self.core is not None:
            values = self.effective(self.values)
            settings = voting_settings(values)
            warm_up(rules_to_compile([settings.rule], settings.fallback_rule), parallel=False, batch=False,
                    say=self.get_logger().info)  # a rule switched at run time compiles now, saying so, not on a frame
            warm_up_sequence(settings.sequence)  # a stage switched on at run time compiles now, not on a frame
            changed = settings.min_confidence != self.core.settings.min_confidence
            self.core.configure(sync_config(values), settings)
            for warning in (calibration_warning(values, settings), changed and min_confidence_warning(values)):
                if warning:
                    self.get_logger().warning(warning)

    # --- frames ----------------------------------------------------------------------------------
    def on_ballot(self, msg: Ballot) -> None:
        now = time.monotonic()
        core = self.core
        max_ids = self.values["max_ids"]
        if len(msg.ids) > max_ids or len(msg.scores) > max_ids:  # cheap: nothing of it is read
            core.sync.reject(msg.technique, "oversized")
            self.warn(f"oversized {msg.technique}", f"dropped a ballot of '{msg.technique}' with {len(msg.ids)} ids: "
                      f"longer than max_ids = {max_ids}")
            return
        try:
            ballot = ballot_from_msg(msg)
        except InvalidBallotError as error:
            core.sync.reject(msg.technique)
            self.warn(f"malformed {msg.technique}", f"dropped a malformed ballot: {error}")
            return
        self.publish(core.add(ballot, now))

    def on_reset_sequence(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """~/reset_sequence (std_srvs/Trigger): the sequence stage forgets the past (e.g. after a relocation)."""
        self.core.reset_sequence()
        response.success = True
        response.message = ("sequence stage reset" if self.core.settings.sequence.enabled
                            else "no sequence stage runs (sequence:=none)")
        return response

    def on_tick(self) -> None:
        self.publish(self.core.poll(time.monotonic()))

    def publish(self, outcomes: list) -> None:
        for event in self.core.sync.events:
            self.get_logger().warning(event)
        self.core.sync.events.clear()
        beyond = self.core.counts["beyond_calibration"]
        if beyond > self.beyond_calibration_seen and self.core.settings.calibration is not None:
            self.beyond_calibration_seen = beyond
            k = self.core.settings.calibration.configuration.get("k")
            self.warn("beyond_calibration", f"ballots hold more ids than the K = {k} the calibration was learned at "
                      f"({beyond} frames so far): its probabilities may not hold; set ballot_depth to {k}")
        if self.core.counts["sequence_refused"] > self.sequence_refused_seen:
            self.sequence_refused_seen = self.core.counts["sequence_refused"]
            self.warn("sequence_refused", "the hmm stage needs the reference count, which is unknown (no reference "
                      "map, reference_count 0, ballots stating none): frames are published undecided (reference_id -1); "
                      f"set reference_count (ros2 param set {self.get_fully_qualified_name()} reference_count N) or "
                      "start with reference:=MAP")
        for outcome in outcomes:
            latency = time.monotonic() - outcome.decision.first_arrival
            self.match_publisher.publish(place_match(outcome, latency))
            (self.latencies if outcome.decision.complete else self.timed_out_latencies).add(latency)
            if self.pose_publisher is not None and outcome.pose is not None:
                self.pose_publisher.publish(pose_with_covariance(outcome, self.values["map_frame"]))
            if outcome.result.refused_rule:
                self.warn("fallback", f"{outcome.result.refused_rule} refused a frame; "
                          f"{outcome.result.rule or 'no rule'} decided it", every_s=FALLBACK_WARN_EVERY_S)
            if self.record is not None and (warning := self.record.write(outcome)):
                self.get_logger().warning(warning)

    def publish_diagnostics(self) -> None:
        if self.core is None:
            return
        publishers = self.count_publishers(self.match_publisher.topic_name) if self.match_publisher else 1
        if publishers > 1:
            self.warn("publishers", f"{publishers} publishers on {self.match_publisher.topic_name}: another voter "
                      "publishes decisions there too; give each voter its own namespace or match_topic")
        subscribers = self.match_publisher.get_subscription_count() if self.match_publisher else 0  # matched readers
        statuses = self.diagnostics.statuses(self.core, self.values["rule"], self.latencies,
                                             self.timed_out_latencies, publishers, subscribers)
        statuses[-1] = self.with_own_counts(statuses[-1])
        self.diagnostics_publisher.publish(diagnostic_array(statuses, self.get_clock().now().to_msg()))

    def with_own_counts(self, decisions: Status) -> Status:
        """The decisions status with `unrecorded` (decisions the record file did not take) and `sequence_refused`
        (frames the hmm refused): WARN while one grew since the previous report."""
        counts = {"unrecorded": self.record.unrecorded if self.record is not None else 0,
                  "sequence_refused": self.core.counts["sequence_refused"]}
        grown = [f"{n - self.reported.get(k, 0)} {k}" for k, n in counts.items() if n > self.reported.get(k, 0)]
        self.reported.update(counts)
        values = decisions.values + tuple((k, str(n)) for k, n in counts.items())
        if not grown:
            return replace(decisions, values=values)
        message = "; ".join(grown) if decisions.level == "OK" else f"{decisions.message}; {'; '.join(grown)}"
        return replace(decisions, level="WARN", message=message, values=values)


def main(argv: list[str] | None = None) -> int:
    return run_node(VoterNode, "vpr-voter", __doc__.splitlines()[0], help_text(VOTER_PARAMETERS), argv)


if __name__ == "__main__":
    sys.exit(main())
