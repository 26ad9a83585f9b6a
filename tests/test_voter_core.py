"""The voter's core without ROS: outcomes of ready frames, and its diagnostics as data."""
import json

import pytest

import numpy as np

from vpr_msgs_py import BallotData
from vpr_msgs_py.diagnostics import MATCH_READERS
from vpr_voter.node.latency import LatencyWindow
from vpr_voter.node.synchroniser import SyncConfig
from vpr_voter.node.core import VoterCore, VotingSettings, record_line, sync_config, voting_settings
from vpr_voter.node.diagnostics import VoterDiagnostics
from vpr_voter.node.interface import VOTER_PARAMETERS
from vpr_voter.voting.vote import vote

DEFAULTS = {p.name: (list(p.default) if p.kind == "str_list" else p.default) for p in VOTER_PARAMETERS}


def ballot(stamp, technique, ids, reference_set="corridor/ref"):
    return BallotData(stamp, technique, reference_set, np.array(ids, dtype=np.int64),
                      np.linspace(1, 0.5, len(ids)), reference_count=100)


def test_parameter_values_make_the_configuration():
    config = sync_config({**DEFAULTS, "voters": ["hog"], "slop": 0.25, "max_stamp_jump": 2.0})
    assert config.voters == ("hog",) and config.slop_ns == 250_000_000 and config.max_stamp_jump_ns == 2 * 10**9
    settings = voting_settings({**DEFAULTS, "weights": "hog=2,sad=0.5"})
    assert settings.weights == {"hog": 2.0, "sad": 0.5} and settings.rule == "condorcet"


def test_a_decided_frame_is_the_vote_of_its_ballots_cut_to_ranking_size():
    core = VoterCore(SyncConfig(voters=("hog", "sad")), VotingSettings(rule="borda", ranking_size=2))
    core.add(ballot(5, "hog", [3, 1, 2]), 0.0)
    [outcome] = core.add(ballot(5, "sad", [1, 3, 4]), 0.1)
    expected = vote("borda", [([3, 1, 2], np.linspace(1, 0.5, 3)), ([1, 3, 4], np.linspace(1, 0.5, 3))])
    assert outcome.winner == expected.winner and outcome.ranking.tolist() == expected.ranking[:2].tolist()
    assert outcome.result.refused_rule == "" and outcome.pose is None
    line = json.loads(record_line(outcome))
    assert line["reference_id"] == expected.winner and line["voters"] == ["hog", "sad"] and line["abstained"] == []


def test_a_frame_the_rule_refuses_is_decided_by_the_fallback_and_counted():
    rng = np.random.default_rng(3)
    names = tuple(f"t{i}" for i in range(12))
    core = VoterCore(SyncConfig(voters=names), VotingSettings(rule="kemeny", fallback_rule="schulze"))
    outcomes = []
    for i, name in enumerate(names):
        outcomes += core.add(ballot(5, name, rng.permutation(12)), 0.0)
    [outcome] = outcomes
    assert outcome.result.refused_rule == "kemeny" and outcome.result.rule == "schulze" and outcome.winner >= 0
    assert core.counts["fallback"] == 1


def test_the_pose_is_the_top_place_and_is_withheld_below_min_confidence():
    poses = [(float(i), 0.0, 0.0, 0.0, 0.0, 0.0, 1.0) for i in range(100)]
    core = VoterCore(SyncConfig(voters=("hog", "sad")), VotingSettings(rule="plurality"), poses)
    core.add(ballot(5, "hog", [7, 8]), 0.0)
    [outcome] = core.add(ballot(5, "sad", [7, 9]), 0.0)
    assert outcome.pose is not None and outcome.pose.position[0] == 7.0
    core.configure(core.sync.config, VotingSettings(rule="plurality", min_confidence=0.9))
    core.add(ballot(6, "hog", [7, 8]), 1.0)
    [split] = core.add(ballot(6, "sad", [9, 7]), 1.0)  # plurality confidence 0.5
    assert split.pose is None and core.counts["pose_suppressed"] == 1


def test_diagnostics_warn_on_every_problem_since_the_last_report_and_never_report_empty_latency():
    core = VoterCore(SyncConfig(voters=("hog", "sad"), timeout=1.0), VotingSettings(rule="plurality"))
    diagnostics = VoterDiagnostics("/robot1/voter")
    empty = LatencyWindow(10)
    first = diagnostics.statuses(core, "plurality", empty, empty)
    assert all(s.level == "OK" for s in first) and all(s.name.startswith("/robot1/voter: ") for s in first)
    decided = dict(first[-1].values)
    assert decided["latency_p50_ms"] == "n/a" and decided["timed_out_latency_p99_ms"] == "n/a"
    core.add(ballot(5, "hog", [1]), 0.0)
    core.add(ballot(5, "rogue", [1], reference_set="other"), 0.0)
    core.add(ballot(5, "sad", [1]), 0.0)
    core.add(ballot(5, "sad", [1]), 0.1)  # late
    core.sync.reject("hog")  # malformed
    statuses = {s.hardware_id: s for s in diagnostics.statuses(core, "plurality", empty, empty, match_publishers=2,
                                                              match_subscribers=3)}
    assert dict(statuses["voter"].values)[MATCH_READERS] == "3"  # readers matched to the match writer
    assert statuses["sad"].level == "WARN" and "1 late (ballots after their frame was decided)" in statuses["sad"].message
    assert statuses["hog"].level == "WARN" and "malformed" in statuses["hog"].message
    assert statuses["voter"].level == "WARN" and "2 publishers on the match topic" in statuses["voter"].message
    again = {s.hardware_id: s for s in diagnostics.statuses(core, "plurality", empty, empty)}
    assert again["sad"].level == "OK" and dict(again["sad"].values)["late"] == "1"  # totals stay
    core.sync.add(ballot(6, "hog", [1]), 1.0)
    core.poll(2.5)  # timed out without sad: missing
    later = {s.hardware_id: s for s in diagnostics.statuses(core, "plurality", empty, empty)}
    assert later["sad"].level == "WARN" and "frames decided without its ballot" in later["sad"].message


def test_the_sequence_stage_live_equals_the_batch_stage_offline_and_resets_on_a_stream_jump():
    from conftest import REPO
    from vpr_voter.evaluation.ballots import load_ballot_bags
    from vpr_voter.stages.sequence import SequenceSettings, sequence_batch
    from vpr_voter.voting.vote import vote_batch

    table = load_ballot_bags([REPO / "bags" / "corridor_ballots"], 5)
    ids, scores = table.top(5)
    settings = SequenceSettings("path", sequence_length=5)
    core = VoterCore(SyncConfig(voters=tuple(table.techniques), reference_set=table.reference_set,
                                reference_count=table.reference_count),
                     VotingSettings(rule="condorcet", ranking_size=0, sequence=settings))
    outcomes = []
    for f, stamp in enumerate(table.stamps):
        for n, technique in enumerate(table.techniques):
            keep = ids[f, n] >= 0
            outcomes += core.add(BallotData(int(stamp), technique, table.reference_set, ids[f, n][keep],
                                            scores[f, n][keep], reference_count=table.reference_count), 0.0)
    offline = sequence_batch(settings, *(lambda r: (r.ranking, r.scores))(vote_batch("condorcet", ids, scores)),
                             places=table.reference_count)
    assert len(outcomes) == len(table.stamps)
    assert [o.winner for o in outcomes] == offline.winners.tolist()
    assert np.allclose([o.confidence for o in outcomes], offline.confidence)
    assert all(o.sequence_name == "path" and o.sequence_ranking[0] == o.winner for o in outcomes)
    core.add(BallotData(int(table.stamps[0]), table.techniques[0], table.reference_set, ids[0, 0], scores[0, 0]), 10.0)
    for t in (10.0, 10.6, 11.2):  # the stream starts again: after a timeout of such ballots it resets
        core.add(BallotData(int(table.stamps[1]), table.techniques[0], table.reference_set, ids[1, 0], scores[1, 0]), t)
    assert core.sync.frames["resets"] == 1
    core.poll(20.0)
    assert core.counts["sequence_resets"] == 1


def test_a_calibration_turns_the_confidence_into_a_probability(tmp_path):
    from vpr_voter.stages.calibration import Calibration, write_calibrations

    calibration = Calibration("logistic", ("rule_confidence",), coefficients=(4.0,), intercept=-2.0,
                              configuration={"rule": "plurality", "sequence": "none", "k": 5})
    path = tmp_path / "calibration.json"
    write_calibrations(path, [calibration])
    settings = voting_settings({**DEFAULTS, "rule": "plurality", "calibration": str(path)})
    core = VoterCore(SyncConfig(voters=("hog", "sad")), settings)
    core.add(ballot(5, "hog", [7, 8]), 0.0)
    [outcome] = core.add(ballot(5, "sad", [7, 9]), 0.0)
    assert outcome.result.confidence == 1.0
    assert outcome.confidence == pytest.approx(1 / (1 + np.exp(-(4.0 * 1.0 - 2.0))))
    with pytest.raises(ValueError, match="has no calibration for rule borda"):
        voting_settings({**DEFAULTS, "rule": "borda", "calibration": str(path)})


def test_the_time_the_sequence_stage_adds_is_measured_per_frame_and_reported_on_diagnostics():
    from vpr_voter.stages.sequence import SequenceSettings

    settings = VotingSettings(rule="borda", sequence=SequenceSettings("path", 20))
    core = VoterCore(SyncConfig(voters=("hog", "sad"), reference_count=100), VotingSettings(rule="borda"))
    diagnostics = VoterDiagnostics("/voter")
    empty = LatencyWindow(10)
    core.add(ballot(1, "hog", [3, 4]), 0.0)
    core.add(ballot(1, "sad", [3, 5]), 0.0)
    assert core.sequence_seconds.count == 0  # no stage: nothing added, nothing measured
    assert dict(diagnostics.statuses(core, "borda", empty, empty)[-1].values)["sequence_stage_p50_ms"] == "n/a"
    core.configure(core.sync.config, settings)
    for stamp in range(2, 7):
        core.add(ballot(stamp, "hog", [stamp + 2, stamp + 3]), float(stamp))
        core.add(ballot(stamp, "sad", [stamp + 2, stamp + 4]), float(stamp))
    assert core.sequence_seconds.count == 5  # one sample for each frame the stage ran on
    values = dict(diagnostics.statuses(core, "borda", empty, empty)[-1].values)
    assert values["sequence_stage_samples"] == "5"
    assert 0.0 < float(values["sequence_stage_p50_ms"]) <= float(values["sequence_stage_max_ms"])


def test_ballot_depth_votes_on_the_first_ids_of_each_ballot_only():
    def decided(depth: int):
        core = VoterCore(SyncConfig(voters=("hog", "sad")), voting_settings({**DEFAULTS, "rule": "borda",
                                                                            "ballot_depth": depth}))
        core.add(ballot(5, "hog", [3, 4, 5]), 0.0)
        [outcome] = core.add(ballot(5, "sad", [6, 4, 5]), 0.0)
        return outcome

    full, first = decided(0), decided(1)
    assert full.winner == 4  # 2 + 2 Borda points over all three ids
    alone = vote("borda", [([3], [1.0]), ([6], [1.0])])
    assert first.winner == alone.winner and first.result.ranking.tolist() == alone.ranking.tolist()
    assert set(first.ranking.tolist()) == {3, 6}  # the ids beyond the depth are never read


def test_ballot_depth_picks_the_calibration_learned_for_that_k(tmp_path):
    from vpr_voter.stages.calibration import Calibration, write_calibrations

    entries = [Calibration("constant", (), intercept=p, configuration={"rule": "plurality", "sequence": "none", "k": k})
               for k, p in ((5, 0.25), (20, 0.75))]
    path = tmp_path / "calibration.json"
    write_calibrations(path, entries)
    values = {**DEFAULTS, "rule": "plurality", "calibration": str(path)}
    assert voting_settings({**values, "ballot_depth": 5}).calibration.intercept == 0.25
    assert voting_settings(values).calibration.intercept == 0.75  # all ids: the largest K learned
    with pytest.raises(ValueError, match="K 10"):
        voting_settings({**values, "ballot_depth": 10})


def test_a_calibration_learned_for_other_sequence_settings_or_voters_is_named_in_a_warning(tmp_path):
    from vpr_voter.stages.calibration import Calibration, write_calibrations
    from vpr_voter.node.core import calibration_warning

    learned = {"rule": "borda", "sequence": "path", "k": 5, "techniques": ["hog", "sad"],
               "sequence_settings": {"sequence": "path", "sequence_length": 5, "velocity_min": 0.8, "velocity_max": 1.2,
                                     "velocity_steps": 5, "hmm_band": 1, "hmm_floor": 1.0}}
    path = tmp_path / "calibration.json"
    write_calibrations(path, [Calibration("constant", (), intercept=0.5, configuration=learned)])
    values = {**DEFAULTS, "rule": "borda", "sequence": "path", "sequence_length": 5, "voters": ["hog", "sad"],
              "calibration": str(path)}
    assert calibration_warning(values, voting_settings(values)) == ""  # as learned
    assert calibration_warning({**values, "calibration": ""}, voting_settings({**values, "calibration": ""})) == ""
    other = {**values, "sequence_length": 10, "voters": ["hog", "sad", "cohog"]}
    warning = calibration_warning(other, voting_settings(other))
    assert "sequence_length 10 (learned with 5)" in warning and "voters hog, sad, cohog" in warning
    assert "vpr-evaluate --calibrate" in warning
    unnamed = {**values, "voters": [], "hmm_floor": 2.0}  # voters learned from arrivals; the path ignores hmm_floor
    assert calibration_warning(unnamed, voting_settings(unnamed)) == ""


def test_calibrated_frames_whose_ballots_are_longer_than_the_calibrations_k_are_counted(tmp_path):
    from vpr_voter.stages.calibration import Calibration, write_calibrations

    path = tmp_path / "calibration.json"
    write_calibrations(path, [Calibration("constant", (), intercept=0.5,
                                          configuration={"rule": "plurality", "sequence": "none", "k": 2})])
    values = {**DEFAULTS, "rule": "plurality", "calibration": str(path)}
    diagnostics = VoterDiagnostics("/voter")
    empty = LatencyWindow(10)
    for depth, ids, beyond in ((0, [7, 8], 0), (0, [7, 8, 9], 1), (2, [7, 8, 9], 0)):
        core = VoterCore(SyncConfig(voters=("hog",)), voting_settings({**values, "ballot_depth": depth}))
        core.add(ballot(5, "hog", ids), 0.0)
        assert core.counts["beyond_calibration"] == beyond, (depth, ids)
        decisions = diagnostics.statuses(core, "plurality", empty, empty)[-1]
        assert dict(decisions.values)["beyond_calibration"] == str(beyond)
        assert (decisions.level == "WARN") == bool(beyond)
        diagnostics = VoterDiagnostics("/voter")


def unsized(stamp, technique, ids):
    """A ballot that states no reference_count (a technique that does not know its map's size)."""
    return BallotData(stamp, technique, "corridor/ref", np.array(ids, dtype=np.int64), np.linspace(1, 0.5, len(ids)))


def test_the_hmm_without_a_reference_count_refuses_its_frames_until_the_count_is_known():
    """Before: sequence:=hmm with neither reference nor reference_count, and ballots stating no count, raised
    ValueError on the first frame, which killed the voter."""
    from vpr_voter.voting.result import NO_DECISION
    from vpr_voter.stages.sequence import SequenceSettings

    settings = VotingSettings(rule="borda", sequence=SequenceSettings("hmm"))
    core = VoterCore(SyncConfig(voters=("hog", "sad")), settings)
    core.add(unsized(5, "hog", [3, 4]), 0.0)
    [refused] = core.add(unsized(5, "sad", [3, 5]), 0.0)
    assert refused.winner == NO_DECISION and refused.confidence == 0.0 and refused.pose is None
    assert refused.sequence is None and refused.sequence_name == "" and refused.result.winner == 3  # the rule's, shown
    assert core.counts["sequence_refused"] == 1
    core.configure(SyncConfig(voters=("hog", "sad"), reference_count=100), settings)  # set at run time
    core.add(unsized(6, "hog", [3, 4]), 1.0)
    [decided] = core.add(unsized(6, "sad", [3, 5]), 1.0)
    assert decided.sequence_name == "hmm" and decided.winner == 3 and core.counts["sequence_refused"] == 1


@pytest.mark.parametrize("sequence", ["none", "path", "hmm"])
def test_a_frame_every_technique_abstained_on_gets_no_outcome(sequence):
    """Before: a frame of empty ballots reaching the core got the sequence stage's winner from earlier frames,
    with a confidence and a pose (path, hmm), or an outcome without a decision (none); a frame of no ballots
    raised VotingInputError."""
    from vpr_voter.stages.sequence import SequenceSettings
    from vpr_voter.node.synchroniser import Decision

    poses = [(float(i), 0.0, 0.0, 0.0, 0.0, 0.0, 1.0) for i in range(100)]
    core = VoterCore(SyncConfig(voters=("hog", "sad"), reference_count=100),
                     VotingSettings(rule="borda", sequence=SequenceSettings(sequence)), poses)
    for stamp in range(3):
        assert len(core.add(ballot(stamp, "hog", [stamp + 5, stamp + 6]), 0.0) +
                   core.add(ballot(stamp, "sad", [stamp + 5, stamp + 7]), 0.0)) == 1
    assert core.add(ballot(10, "hog", []), 1.0) + core.add(ballot(10, "sad", []), 1.0) + core.poll(5.0) == []
    empty = Decision(11, "corridor/ref", (ballot(11, "hog", []), ballot(11, "sad", [])), (), (), 5.0, 5.0, True)
    assert core.decide(empty) is None
    assert core.decide(Decision(12, "corridor/ref", (), (), ("hog", "sad"), 5.0, 5.0, True)) is None
    assert core.counts["abstained_frames"] == 2


def test_the_record_file_on_a_full_disk_stops_recording_once_and_the_voter_goes_on(tmp_path):
    """Before: record:=FILE on a full disk raised OSError (No space left on device) at a write: the voter died."""
    from vpr_voter.node.core import Recorder

    core = VoterCore(SyncConfig(voters=("hog",)), VotingSettings(rule="plurality"))
    outcomes = [o for stamp in range(3) for o in core.add(ballot(stamp, "hog", [stamp + 1]), 0.0)]
    full = Recorder("/dev/full")  # every write to it fails with ENOSPC
    warnings = [full.write(o) for o in outcomes]
    assert "/dev/full" in warnings[0] and "no space left" in warnings[0] and warnings[1:] == ["", ""]
    assert full.unrecorded == 3
    full.close()
    good = Recorder(tmp_path / "decisions.jsonl")
    assert [good.write(o) for o in outcomes] == ["", "", ""] and good.unrecorded == 0
    good.close()
    lines = (tmp_path / "decisions.jsonl").read_text().splitlines()
    assert [json.loads(line)["reference_id"] for line in lines] == [1, 2, 3]
    with pytest.raises(ValueError, match=r"record .*missing.*cannot open"):
        Recorder(tmp_path / "missing" / "decisions.jsonl")


def test_any_node_may_vote_without_voters_and_the_warning_says_how_to_restrict_it():
    from vpr_voter.node.core import open_voting_warning

    warning = open_voting_warning({**DEFAULTS, "voters": []})
    assert "any node on the domain may vote" in warning and "-p voters:=[hog,sad]" in warning
    assert open_voting_warning({**DEFAULTS, "voters": ["hog"]}) == ""


def test_a_damaged_map_bag_is_named_without_quoting_its_files(tmp_path):
    """Before: reference:=BAG with a damaged metadata.yaml answered with the file's lines (rosbags quotes them)."""
    from vpr_voter.node.core import read_map

    bag = tmp_path / "map"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("a: [db_password\n  token: hunter2-SECRET\n")
    (bag / "map.mcap").write_bytes(b"")
    with pytest.raises(ValueError) as error:
        read_map(str(bag))
    message = str(error.value)
    assert str(bag) in message and "line 2" in message and "\n" not in message
    assert "hunter2" not in message and "db_password" not in message
    with pytest.raises(ValueError, match="is not a rosbag2 bag"):
        read_map(str(tmp_path / "nothing"))


# ---- a confidence that means something without a calibration (issue 25) ----

def scored(stamp, technique, ids, scores):
    return BallotData(stamp, technique, "corridor/ref", np.array(ids, dtype=np.int64), np.array(scores, dtype=float),
                      reference_count=100)


def test_the_margin_of_one_ballot_is_its_best_gap_as_a_share_of_its_score_range():
    from vpr_voter.stages.raw_confidence import ballot_margin

    assert ballot_margin([0.9, 0.8, 0.5]) == pytest.approx(0.25)
    assert ballot_margin([-0.2, -0.3, -0.6]) == pytest.approx(0.25)  # negated distances (sad): offsets do not matter
    assert ballot_margin([90.0, 80.0, 50.0]) == pytest.approx(0.25)  # nor scales
    assert ballot_margin([0.7, 0.7, 0.1]) == 0.0 and ballot_margin([0.5, 0.5, 0.5]) == 0.0  # a tie at the top
    assert ballot_margin([0.9, 0.2, 0.2]) == 1.0  # every other id alike
    assert ballot_margin([0.9]) == 1.0  # nothing competes with it
    assert ballot_margin([0.9, np.nan, 0.8, 0.5]) == pytest.approx(0.25)  # non-finite scores are passed over


def test_one_technique_gets_its_ballots_margin_not_the_rules_1():
    """Before: with one technique every rule's confidence is 1 (its winner beats every place in a ballot of one
    voter), so min_confidence suppressed nothing."""
    core = VoterCore(SyncConfig(voters=("hog",)), VotingSettings(rule="condorcet"))
    [clear] = core.add(scored(5, "hog", [7, 8, 9, 3], [0.95, 0.6, 0.55, 0.5]), 0.0)
    [close] = core.add(scored(6, "hog", [7, 8, 9, 3], [0.90, 0.89, 0.55, 0.5]), 0.0)
    assert clear.result.confidence == 1.0 and close.result.confidence == 1.0  # the rule's own: PlaceMatch.rule_confidence
    assert clear.confidence == pytest.approx(0.35 / 0.45) and close.confidence == pytest.approx(0.01 / 0.4)
    assert json.loads(record_line(close))["confidence"] == pytest.approx(0.025)


def test_two_ballots_keep_the_rules_confidence_and_one_ballot_left_by_an_abstention_gets_its_margin():
    core = VoterCore(SyncConfig(voters=("hog", "sad")), VotingSettings(rule="plurality"))
    core.add(scored(5, "hog", [7, 8, 9], [0.9, 0.8, 0.5]), 0.0)
    [both] = core.add(scored(5, "sad", [9, 7, 8], [-0.1, -0.2, -0.3]), 0.0)
    assert both.confidence == both.result.confidence == 0.5
    core.add(scored(6, "hog", [7, 8, 9], [0.9, 0.8, 0.5]), 1.0)
    [alone] = core.add(scored(6, "sad", [], []), 1.0)  # sad abstains
    assert alone.result.confidence == 1.0 and alone.confidence == pytest.approx(0.25)


def test_min_confidence_is_applied_to_the_margin_of_one_technique():
    poses = [(3.0 * i, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0) for i in range(100)]
    core = VoterCore(SyncConfig(voters=("hog",)), VotingSettings(rule="borda", min_confidence=0.5), poses)
    [clear] = core.add(scored(5, "hog", [7, 8, 9, 3], [0.95, 0.6, 0.55, 0.5]), 0.0)
    [close] = core.add(scored(6, "hog", [7, 8, 9, 3], [0.90, 0.89, 0.55, 0.5]), 0.0)
    assert clear.pose is not None and close.pose is None and core.counts["pose_suppressed"] == 1


def test_the_pose_covariance_grows_as_the_confidence_falls_and_comes_from_the_maps_spacing():
    poses = [(3.0 * i, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0) for i in range(100)]
    core = VoterCore(SyncConfig(voters=("hog", "sad")), VotingSettings(rule="plurality"), poses)
    core.add(ballot(5, "hog", [7, 40]), 0.0)
    [agreed] = core.add(ballot(5, "sad", [7, 41]), 0.0)  # plurality confidence 1
    core.add(ballot(6, "hog", [7, 40]), 1.0)
    [split] = core.add(ballot(6, "sad", [40, 7]), 1.0)  # plurality confidence 0.5, the other candidate 99 m off
    assert agreed.confidence == 1.0 and agreed.pose.covariance[0, 0] == pytest.approx(3.0 ** 2 / 4 + 0.5 ** 2)
    assert split.confidence == 0.5 and split.pose.covariance[0, 0] > 1.5 * agreed.pose.covariance[0, 0]


def test_min_confidence_without_a_calibration_is_warned_about_with_how_to_get_a_probability(tmp_path):
    from vpr_voter.stages.calibration import Calibration, write_calibrations
    from vpr_voter.node.core import min_confidence_warning

    warning = min_confidence_warning({**DEFAULTS, "min_confidence": 0.5})
    assert "min_confidence 0.5" in warning and "not a probability" in warning
    assert "vpr-evaluate" in warning and "--calibrate" in warning and "-p calibration:=FILE" in warning
    assert min_confidence_warning(DEFAULTS) == ""  # 0: nothing is suppressed
    path = tmp_path / "calibration.json"
    write_calibrations(path, [Calibration("constant", ("rule_confidence",), intercept=0.9,
                                          configuration={"rule": "condorcet", "sequence": "none"})])
    assert min_confidence_warning({**DEFAULTS, "min_confidence": 0.5, "calibration": str(path)}) == ""
