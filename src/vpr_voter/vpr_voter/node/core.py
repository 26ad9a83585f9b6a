"""What the voter does, without ROS: synchronise ballots, vote on each ready frame with the chosen
rule (its fallback where the rule refuses a frame), run the sequence stage over the decided frames
(optional), turn the evidence into a calibrated probability (optional), cut the rankings, estimate
the pose.

The decision of a frame is the sequence stage's winner when a stage runs, else the rule's; its
confidence is the calibrated P(correct) when a calibration is loaded, else the stage's (or the
rule's) own, except for a frame decided by one ballot (one technique voting, the others missing or
abstaining): there every rule's own confidence is 1 (its winner beats every place in a profile of one
voter), so the confidence is that ballot's margin (`vpr_voter.stages.raw_confidence`). None of these raw confidences is a
probability (`min_confidence_warning`). The stage forgets the past when the stream jumps (the
synchroniser resets) and on `reset_sequence()`.

The voter node is a thin shell around `VoterCore`: it turns messages into `BallotData`, feeds
`add`/`poll` with a steady clock, and publishes each `Outcome`. Settings change between frames
(`configure`); the frame being decided uses the settings it started with.
"""
from __future__ import annotations

import errno
import json
import time
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from vpr_msgs_py.ballot import BallotData
from vpr_voter.stages.calibration import Calibration, frame_evidence, load_calibration
from vpr_voter.stages.raw_confidence import ballot_margin
from vpr_voter.node.latency import LatencyWindow
from vpr_voter.voting.result import NO_DECISION, VoteResult
from vpr_voter.stages.sequence import SequenceResult, SequenceSettings, SequenceStage
from vpr_voter.node.synchroniser import NS_PER_S, Decision, SyncConfig, Synchroniser
from vpr_voter.voting.vote import vote
from vpr_voter.voting.weights import parse_weights, weights_for
# Imported where used: the map bag's reader (rosbags, vpr_msgs_py.dataset_bags) and the pose stage
# (stages.pose_estimate, scipy's spatial modules), which only a voter with a `reference` map needs; at the
# top they would add 0.4 s to every voter's start (0.3 s scipy's, 0.1 s the reader's, measured on this machine).

Pose = tuple[float, float, float, float, float, float, float]  # x, y, z, qx, qy, qz, qw


@dataclass(frozen=True)
class VotingSettings:
    rule: str = "condorcet"
    fallback_rule: str = "schulze"
    ranking_size: int = 10  # ids of the fused ranking kept (0 = all)
    ballot_depth: int = 0  # ids of each ballot the rule reads, its first ones (0 = all)
    weights: Mapping[str, float] = field(default_factory=dict)
    tie_break: str = "total,id"
    min_confidence: float = 0.0  # no pose below it
    pose_candidates: int = 5
    position_sigma_floor: float = 0.5
    yaw_sigma_floor: float = 0.05
    sequence: SequenceSettings = field(default_factory=SequenceSettings)
    calibration: Calibration | None = None


@dataclass(frozen=True)
class Outcome:
    """One decided frame: the synchroniser's decision, the vote, the sequence stage's answer, the
    decision (`winner`, `confidence`), the kept rankings and the pose."""

    decision: Decision
    result: VoteResult
    ranking: np.ndarray  # the rule's fused ranking cut to ranking_size
    ranking_scores: np.ndarray
    pose: Any | None  # vpr_voter.stages.pose_estimate.PoseEstimate
    sequence: SequenceResult | None = None
    sequence_ranking: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # cut to ranking_size
    sequence_scores: np.ndarray = field(default_factory=lambda: np.zeros(0))
    winner: int = NO_DECISION
    confidence: float = 0.0
    sequence_name: str = ""  # the stage that ran ("path", "hmm"), "" for none


def sync_config(values: Mapping[str, Any]) -> SyncConfig:
    """The synchroniser's configuration from the voter's parameter values (seconds -> ns)."""
    return SyncConfig(voters=tuple(values["voters"]), min_voters=int(values["min_voters"]),
                      timeout=float(values["timeout"]), slop_ns=int(round(float(values["slop"]) * NS_PER_S)),
                      max_pending=int(values["max_pending"]),
                      max_stamp_jump_ns=int(round(float(values["max_stamp_jump"]) * NS_PER_S)),
                      reference_set=str(values["reference_set"]), reference_count=int(values["reference_count"]))


def voting_settings(values: Mapping[str, Any]) -> VotingSettings:
    """The voting settings from the voter's parameter values (the weights text parsed, the calibration
    of the rule, stage and K = ballot_depth, when set, read from its file). ValueError names what does not fit."""
    sequence = SequenceSettings(values["sequence"], int(values["sequence_length"]), float(values["velocity_min"]),
                                float(values["velocity_max"]), int(values["velocity_steps"]), int(values["hmm_band"]),
                                float(values["hmm_floor"]), float(values["hmm_lost"]), float(values["hmm_return"]),
                                float(values["hmm_lost_emission"]))
    depth = int(values["ballot_depth"])
    calibration = (load_calibration(values["calibration"], rule=values["rule"], sequence=sequence.sequence,
                                    k=depth or None)
                   if values["calibration"] else None)
    return VotingSettings(rule=values["rule"], fallback_rule=values["fallback_rule"], ranking_size=int(values["ranking_size"]),
                          ballot_depth=depth,
                          weights=parse_weights(values["weights"]), tie_break=values["tie_break"],
                          min_confidence=float(values["min_confidence"]),
                          pose_candidates=int(values["pose_candidates"]),
                          position_sigma_floor=float(values["position_sigma_floor"]),
                          yaw_sigma_floor=float(values["yaw_sigma_floor"]), sequence=sequence, calibration=calibration)


def calibration_warning(values: Mapping[str, Any], settings: VotingSettings) -> str:
    """"" when the loaded calibration was learned for these settings (as far as its file records
    them), else the warning the voter logs: what differs, and what to do."""
    if settings.calibration is None:
        return ""
    differences = settings.calibration.differences(asdict(settings.sequence), tuple(values["voters"]))
    if not differences:
        return ""
    return (f"calibration {values['calibration']} was learned for another configuration: {'; '.join(differences)}; "
            "its probabilities may not hold: learn one for these settings with vpr-evaluate --calibrate")


def min_confidence_warning(values: Mapping[str, Any]) -> str:
    """"" unless min_confidence is set without a calibration, else the warning the voter logs once at start."""
    if not float(values["min_confidence"]) or values["calibration"]:
        return ""
    return (f"min_confidence {float(values['min_confidence']):g} is set without a calibration: it thresholds the raw "
            "confidence (the rule's, or one ballot's margin), which is not a probability; learn one with vpr-evaluate "
            "BAGS --calibrate and start the voter with -p calibration:=FILE (OUT/calibration.json)")


def open_voting_warning(values: Mapping[str, Any]) -> str:
    """"" when `voters` names the techniques, else the warning the voter logs once at start."""
    if values["voters"]:
        return ""
    return ("voters is empty: any node on the domain may vote (every technique name that sends a ballot counts); "
            "restrict it to your techniques with -p voters:=[hog,sad]")


def read_map(path: str) -> Any:
    """The map bag's `MapPoses` (vpr_msgs_py.dataset_bags). ValueError names the bag and the problem, never the
    bag's contents: rosbags' own messages quote metadata.yaml's lines, so they are summed up, not passed on."""
    from vpr_msgs_py.bags import BagError
    from vpr_msgs_py.dataset_bags import read_map_poses

    try:
        return read_map_poses(path)
    except (BagError, OSError) as error:
        causes, cause = [], error.__cause__
        while cause is not None and len(causes) < 10:
            causes.append(cause)
            cause = cause.__cause__ or cause.__context__
        if not causes and "\n" not in str(error):  # the reader's own words: the path and what it lacks
            raise ValueError(f"cannot read the map bag {path}: {error}") from None
        marks = [c.problem_mark for c in causes if getattr(c, "problem_mark", None) is not None]
        where = (f"its metadata.yaml is not valid YAML (line {marks[-1].line + 1}, column {marks[-1].column + 1})"
                 if marks else f"{type(causes[-1] if causes else error).__name__} (truncated or corrupt?)")
        text = f"cannot read the map bag {path}: {where}; re-record it or import it again with vpr-import"
        raise ValueError(text) from None


def _reason(error: OSError) -> str:
    """An OSError's reason in words, without its path (the message names the file itself)."""
    if error.errno == errno.ENOSPC:
        return "no space left on the device"
    return (error.strerror or type(error).__name__).lower()


class Recorder:
    """The `record` file: one JSON line (`record_line`) appended and flushed per decided frame. A write that
    fails (a full disk) stops the recording, never the voting: `write` returns the warning to log, once, and
    `unrecorded` counts the decisions not written from that one on."""

    def __init__(self, path: str | Path) -> None:
        self.path, self.unrecorded = str(path), 0
        try:
            self.file: Any = open(path, "a")
        except OSError as error:
            raise ValueError(f"record {path}: cannot open it ({_reason(error)}); choose a writable file") from None

    def write(self, outcome: "Outcome") -> str:
        """Append the outcome's line: "" or, at the write that failed, the warning to log."""
        if self.file is None:
            self.unrecorded += 1
            return ""
        try:
            self.file.write(record_line(outcome) + "\n")
            self.file.flush()
        except OSError as error:
            self.unrecorded += 1
            self.close()
            return (f"record {self.path}: {_reason(error)}: recording stopped, the voter goes on deciding "
                    "(decisions not recorded are counted as unrecorded on /diagnostics); free space or mend the disk, "
                    "then restart the voter to record again")
        return ""

    def close(self) -> None:
        if self.file is not None:
            file, self.file = self.file, None
            try:
                file.close()  # flushes what a failed write left in its buffer: may fail again
            except OSError:
                pass


class VoterCore:
    """Ballots in, outcomes out. `counts` holds fallback (frames decided by the fallback rule),
    refused (frames neither rule decided), pose_suppressed (confidence below min_confidence),
    sequence_resets and beyond_calibration (calibrated frames whose ballots, read whole because
    ballot_depth is 0, hold more ids than the K the calibration was learned at), sequence_refused
    (frames the hmm refused: the map's size unknown) and abstained_frames (frames whose ballots were all
    empty, given no outcome). `sequence_seconds`
    holds the time the sequence stage added to each frame it ran on (its update, and its creation on
    the first frame after a switch), measured on this process's clock (time.perf_counter)."""

    def __init__(self, config: SyncConfig, settings: VotingSettings, poses: Sequence[Pose | None] | None = None):
        self.sync = Synchroniser(config)
        self.settings = settings
        self.poses = poses if poses and any(p is not None for p in poses) else None
        if self.poses is not None:
            from vpr_voter.stages.pose_estimate import place_spacing

            self.spacing = place_spacing(self.poses)  # once per map: every pose's covariance reads it
        self.counts: Counter = Counter()
        self.stage: SequenceStage | None = None
        self._stream_resets = 0
        self.sequence_seconds = LatencyWindow()

    @property
    def position_scale(self) -> float:
        """The pose covariance's position scale: the calibration's when it has one (`pose_estimate`)."""
        from vpr_voter.stages.pose_estimate import DEFAULT_POSITION_SCALE

        calibration = self.settings.calibration
        return calibration.position_scale if calibration is not None and calibration.position_scale else DEFAULT_POSITION_SCALE

    def configure(self, config: SyncConfig, settings: VotingSettings) -> None:
        self.sync.configure(config)
        if settings.sequence != self.settings.sequence:
            self.stage = None  # a new stage from the next frame
        self.settings = settings

    def reset_sequence(self) -> None:
        """Forget the sequence stage's past (the next frame starts a new sequence)."""
        if self.stage is not None:
            self.stage.reset()
            self.counts["sequence_resets"] += 1

    def _sequence(self, result: VoteResult) -> SequenceResult | None:
        """The stage's answer for this frame; None without a stage, or when the hmm cannot run (no map size)."""
        settings = self.settings.sequence
        if not settings.enabled:
            return None
        if self.sync.frames["resets"] != self._stream_resets:  # the stream jumped: its past is not this one's
            self._stream_resets = self.sync.frames["resets"]
            self.reset_sequence()
        if self.stage is None:
            places = self.sync.reference_count or (len(self.poses) if self.poses else 0)
            if settings.sequence == "hmm" and not places:
                return None  # refused: the caller counts it
            self.stage = SequenceStage(settings, places=places)
        return self.stage.update(result.ranking, result.scores)

    def add(self, ballot: BallotData, now: float) -> list[Outcome]:
        return self._decided(self.sync.add(ballot, now))

    def poll(self, now: float) -> list[Outcome]:
        return self._decided(self.sync.poll(now))

    def flush(self) -> list[Outcome]:
        return self._decided(self.sync.flush())

    def _decided(self, decisions: list[Decision]) -> list[Outcome]:
        return [o for o in map(self.decide, decisions) if o is not None]

    def decide(self, decision: Decision) -> Outcome | None:
        """The frame's outcome; None for a frame without a ballot that holds an id (every technique abstained)."""
        s = self.settings
        if not any(len(b.ids) for b in decision.ballots):
            self.counts["abstained_frames"] += 1
            return None
        depth = s.ballot_depth or None
        ballots = [(b.ids[:depth], b.scores[:depth]) for b in decision.ballots]
        weights = weights_for(decision.voters, s.weights)
        result = vote(s.rule, ballots, weights=weights, tie_break=s.tie_break,
                      fallback_rule=s.fallback_rule or None)
        if result.refused_rule:
            self.counts["fallback" if result.winner >= 0 else "refused"] += 1
        started = time.perf_counter()
        sequence = self._sequence(result)
        refused = sequence is None and s.sequence.enabled
        if sequence is not None:
            self.sequence_seconds.add(time.perf_counter() - started)
        if refused:
            self.counts["sequence_refused"] += 1
        winner = sequence.winner if sequence is not None else NO_DECISION if refused else int(result.winner)
        confidence = sequence.confidence if sequence is not None else 0.0 if refused else float(result.confidence)
        voting = [scores for (ids, scores), w in zip(ballots, weights) if len(ids) and w > 0]
        if sequence is None and not refused and len(voting) == 1 and winner >= 0:  # one ballot: the rule's is 1
            confidence = ballot_margin(voting[0])
        if s.calibration is not None and winner >= 0:
            confidence = s.calibration.probability(frame_evidence(result, ballots, sequence))
            learned_k = int(s.calibration.configuration.get("k", 0))
            if learned_k and not s.ballot_depth and any(len(ids) > learned_k for ids, _ in ballots):
                self.counts["beyond_calibration"] += 1
        keep = (lambda a: a) if s.ranking_size == 0 else (lambda a: a[:s.ranking_size])
        ranking, scores = (sequence.ranking, sequence.scores) if sequence is not None else (result.ranking, result.scores)
        pose = None
        if self.poses is not None and winner >= 0:
            if confidence >= s.min_confidence:
                from vpr_voter.stages.pose_estimate import estimate_pose

                pose = estimate_pose(ranking, scores, self.poses, candidates=s.pose_candidates,
                                     position_sigma_floor=s.position_sigma_floor, yaw_sigma_floor=s.yaw_sigma_floor,
                                     probability=min(max(float(confidence), 0.0), 1.0), spacing=self.spacing,
                                     position_scale=self.position_scale)
            else:
                self.counts["pose_suppressed"] += 1
        empty = np.zeros(0)
        return Outcome(decision, result, np.asarray(keep(result.ranking)), np.asarray(keep(result.scores)), pose,
                       sequence, np.asarray(keep(sequence.ranking)) if sequence is not None else empty.astype(np.int64),
                       np.asarray(keep(sequence.scores)) if sequence is not None else empty, winner, float(confidence),
                       s.sequence.sequence if sequence is not None else "")

def record_line(outcome: Outcome) -> str:
    """The JSON line `record` appends for a decided frame."""
    d, r = outcome.decision, outcome.result
    return json.dumps({"stamp_ns": d.stamp_ns, "rule": r.rule, "refused_rule": r.refused_rule,
                       "reference_id": outcome.winner, "confidence": round(outcome.confidence, 9),
                       "rule_reference_id": int(r.winner), "rule_confidence": round(float(r.confidence), 9),
                       "voters": list(d.voters), "missing": list(d.missing), "abstained": list(d.abstained)})
