"""Calibrated confidence: the evidence of a frame (one frame and the batch agree), the learned maps,
the file the voter loads, the measures of calibration, and --calibrate in the evaluator."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from vpr_voter.evaluation.calibrate import fit_calibration
from vpr_voter.evaluation.reliability import recall_at_precision, reliability
from vpr_voter.evaluation.splits import SplitError, split_frames
from vpr_voter.stages.calibration import (FEATURES, Calibration, CalibrationError, batch_evidence, frame_evidence,
                                          load_calibration, write_calibrations)
from vpr_voter.stages.sequence import SequenceSettings, SequenceStage, sequence_batch
from vpr_voter.voting.vote import vote, vote_batch

REPO = Path(__file__).resolve().parent.parent
BALLOTS = REPO / "bags" / "corridor_ballots"


def test_evidence_of_a_frame_follows_its_definitions():
    ballots = [([3, 1], [0.9, 0.2]), ([3, 2], [0.8, 0.1]), ([1, 3], [0.7, 0.6]), ([], [])]  # one abstains
    result = vote("borda", ballots)
    assert result.winner == 3
    evidence = frame_evidence(result, ballots)
    s1, s2 = result.scores[:2]
    assert evidence.tolist() == pytest.approx([result.confidence, (s1 - s2) / (abs(s1) + abs(s2)), 2 / 4, 0.0,
                                               1.0, 0.0, 0.0])
    stage = SequenceStage(SequenceSettings("path", 3)).update(result.ranking, result.scores)
    with_stage = frame_evidence(result, ballots, stage)
    assert with_stage[3] == stage.confidence and with_stage[2] == 2 / 4  # the stage's winner is 3 too
    hmm = SequenceStage(SequenceSettings("hmm", velocity_min=0.0, velocity_max=0.0), places=5)
    for _ in range(3):
        answer = hmm.update([1, 3], [2.0, 1.0])  # the stage settles on 1, the frame's vote says 3
    evidence = dict(zip(FEATURES, frame_evidence(result, ballots, answer)))
    lo, hi = min(result.scores), max(result.scores)
    assert answer.winner == 1 and evidence["vote_agreement"] == pytest.approx((result.scores[1] - lo) / (hi - lo))
    assert (evidence["belief_entropy"], evidence["lost"]) == (answer.entropy, answer.lost) and 0 < answer.lost < 1


def test_evidence_is_zero_without_a_decision():
    result = vote("borda", [([], []), ([], [])])
    assert result.winner == -1
    assert frame_evidence(result, [([], []), ([], [])]).tolist() == [0.0] * len(FEATURES)


def random_frames(frames=40, voters=4, k=5, places=30, seed=0):
    rng = np.random.default_rng(seed)
    ids = np.stack([np.stack([rng.choice(places, k, replace=False) for _ in range(voters)]) for _ in range(frames)])
    scores = np.sort(rng.random((frames, voters, k)), axis=2)[:, :, ::-1].copy()
    ids[::9, 1] = -1  # abstentions
    return ids.astype(np.int64), scores


@pytest.mark.parametrize("rule,sequence", [("borda", "path"), ("condorcet", "path"), ("irv", "path"),
                                           ("borda", "hmm"), ("plurality", "hmm")])
def test_batch_evidence_equals_the_frame_evidence(rule, sequence):
    ids, scores = random_frames()
    batch = vote_batch(rule, ids, scores)
    stage_batch = sequence_batch(SequenceSettings(sequence, 4), batch.ranking, batch.scores, places=30)
    evidence = batch_evidence(batch, ids, stage_batch)
    if sequence == "hmm":
        assert evidence[:, FEATURES.index("lost")].any() and evidence[:, FEATURES.index("belief_entropy")].any()
    assert 0 < evidence[:, FEATURES.index("vote_agreement")].mean() < 1
    stage = SequenceStage(SequenceSettings(sequence, 4), places=30)
    for f in range(len(ids)):
        ballots = [(row[row >= 0], s[row >= 0]) for row, s in zip(ids[f], scores[f])]
        result = vote(rule, ballots)
        np.testing.assert_allclose(frame_evidence(result, ballots, stage.update(result.ranking, result.scores)),
                                   evidence[f], atol=1e-12)


def synthetic(frames, seed):
    """Evidence whose second feature is P(correct) itself."""
    rng = np.random.default_rng(seed)
    evidence = rng.random((frames, len(FEATURES)))
    return evidence, rng.random(frames) < evidence[:, 1]


def test_logistic_map_is_calibrated_on_held_out_frames():
    evidence, correct = synthetic(4000, 1)
    calibration = fit_calibration(evidence, correct, "logistic")
    held_evidence, held_correct = synthetic(4000, 2)
    before = reliability(np.full(4000, 0.99), held_correct)
    after = reliability(calibration.probabilities(held_evidence), held_correct)
    assert after.ece < 0.03 < before.ece
    assert np.argmax(np.abs(calibration.coefficients)) == 1  # the informative feature


def test_isotonic_map_takes_the_most_informative_feature_and_is_monotone():
    evidence, correct = synthetic(2000, 3)
    calibration = fit_calibration(evidence, correct, "isotonic")
    assert calibration.features == ("margin",)
    assert all(b >= a for a, b in zip(calibration.y, calibration.y[1:]))
    grid = np.zeros((11, len(FEATURES)))
    grid[:, 1] = np.linspace(0, 1, 11)
    assert np.all(np.diff(calibration.probabilities(grid)) >= 0)


def test_a_split_without_mistakes_gives_a_smoothed_constant():
    calibration = fit_calibration(np.random.default_rng(0).random((8, 4)), np.ones(8, bool))
    assert calibration.method == "constant"
    assert calibration.probability([0.5, 0.5, 0.5] + [0.0] * 4) == pytest.approx(9 / 10)


def test_a_file_of_the_four_features_before_the_lost_state_still_loads_and_is_flagged(tmp_path):
    old = {"method": "logistic", "features": ["rule_confidence", "margin", "agreement", "sequence_score"],
           "coefficients": [1.0, -2.0, 0.5, 3.0], "intercept": -1.5, "rule": "borda", "k": 20, "sequence": "hmm",
           "sequence_settings": {"sequence": "hmm", "velocity_min": 0.8, "velocity_max": 1.2, "hmm_band": 1,
                                 "hmm_floor": 1.0}}
    path = tmp_path / "old.json"
    path.write_text(json.dumps({"format": "vpr-ensemble calibration 1", "calibrations": [old]}))
    loaded = load_calibration(path, rule="borda", sequence="hmm")
    evidence = np.array([0.4, 0.2, 0.5, 0.7, 0.9, 0.3, 0.1])  # today's evidence; the map reads its four
    z = -1.5 + 0.4 - 0.4 + 0.25 + 2.1
    assert loaded.probability(evidence) == pytest.approx(1 / (1 + np.exp(-z)))
    used = {"sequence": "hmm", "velocity_min": 0.8, "velocity_max": 1.2, "hmm_band": 1, "hmm_floor": 1.0}
    assert loaded.differences(dict(used, hmm_lost=0.0)) == []
    assert loaded.differences(dict(used, hmm_lost=0.03)) == ["hmm_lost 0.03 (learned before the hmm had a lost state)"]


def test_the_file_round_trips_and_picks_the_configuration(tmp_path):
    evidence, correct = synthetic(300, 4)
    maps = [fit_calibration(evidence, correct, method, {"rule": rule, "k": k, "sequence": "none"})
            for method, rule, k in (("logistic", "borda", 5), ("isotonic", "borda", 10), ("logistic", "condorcet", 5))]
    path = tmp_path / "calibration.json"
    write_calibrations(path, maps, "test")
    loaded = load_calibration(path, rule="borda")
    assert loaded.configuration["k"] == 10  # the largest K learned for borda
    assert loaded.probabilities(evidence) == pytest.approx(maps[1].probabilities(evidence))
    five = load_calibration(path, rule="borda", k=5)
    point = dict(zip(FEATURES, evidence[0]))
    assert five.probability(point) == pytest.approx(maps[0].probability(evidence[0]))
    with pytest.raises(CalibrationError, match="has no calibration for rule irv; it has: borda, K = 5"):
        load_calibration(path, rule="irv")
    with pytest.raises(CalibrationError, match="does not exist"):
        load_calibration(tmp_path / "missing.json")
    (tmp_path / "other.json").write_text(json.dumps({"weights": {"hog": 1}}))
    with pytest.raises(CalibrationError, match="not a calibration file"):
        load_calibration(tmp_path / "other.json")
    with pytest.raises(CalibrationError, match="lacks"):
        five.probability({"margin": 0.5})


def test_a_position_scale_round_trips_and_is_no_part_of_the_configuration(tmp_path):
    evidence, correct = synthetic(300, 4)
    learned = fit_calibration(evidence, correct, "logistic", {"rule": "borda", "k": 5, "sequence": "none"})
    path = tmp_path / "calibration.json"
    write_calibrations(path, [learned, Calibration("constant", (), intercept=0.5, position_scale=0.21,
                                                   configuration={"rule": "irv", "k": 5, "sequence": "none"})])
    assert load_calibration(path, rule="borda").position_scale is None  # learned without poses
    loaded = load_calibration(path, rule="irv")
    assert loaded.position_scale == 0.21 and "position_scale" not in loaded.configuration
    assert "position scale 0.21 spacings" in loaded.describe()


def test_reliability_measures_by_hand():
    confidence = np.array([0.95, 0.95, 0.85, 0.15, 0.05])
    correct = np.array([True, False, True, False, False])
    measures = reliability(confidence, correct)
    # bins: [0.9, 1): 2 frames, conf 0.95, acc 0.5; [0.8, 0.9): conf 0.85, acc 1; [0.1, 0.2): 0.15, 0; [0, 0.1): 0.05, 0
    assert measures.ece == pytest.approx((2 * 0.45 + 0.15 + 0.15 + 0.05) / 5)
    assert measures.counts.tolist() == [1, 1, 0, 0, 0, 0, 0, 0, 1, 2]
    assert measures.recall_at_100_precision == 0.0  # the most confident pair holds a mistake
    assert recall_at_precision(confidence, correct, 0.6) == pytest.approx(2 / 5)  # 2 of the first 3


def test_splits():
    assert [a.tolist() for a in split_frames(5, "blocks")] == [[0, 1, 2], [3, 4]]
    assert [a.tolist() for a in split_frames(5, "interleaved")] == [[0, 2, 4], [1, 3]]
    with pytest.raises(SplitError, match="blocks or interleaved"):
        split_frames(5, "random")


def test_loading_a_malformed_entry_says_what_to_do(tmp_path):
    path = tmp_path / "c.json"
    path.write_text(json.dumps({"format": "vpr-ensemble calibration 1",
                                "calibrations": [{"method": "logistic", "features": list(FEATURES)}]}))
    with pytest.raises(CalibrationError, match="re-create it with vpr-evaluate --calibrate"):
        load_calibration(path)
    assert isinstance(Calibration.from_json({"method": "constant", "features": [], "probability": 0.5}), Calibration)


@pytest.mark.slow
def test_calibrate_writes_the_file_the_voter_loads_and_reports_before_and_after(tmp_path):
    from vpr_voter.evaluation.cli import main

    out = tmp_path / "report"
    assert main([str(BALLOTS), "--top-k", "5", "--rules", "borda,condorcet", "--calibrate", "--sequence", "path",
                 "--sequence-length", "5", "--sequence-sweep", "", "--out", str(out), "--quiet"]) == 0
    report = json.loads((out / "report.json").read_text())
    entries = report["probability_calibration"]["entries"]
    assert {(e["rule"], e["sequence"]) for e in entries} == {("borda", "none"), ("borda", "path"),
                                                             ("condorcet", "none"), ("condorcet", "path")}
    for e in entries:
        assert set(e["before"]) >= {"ece", "auc_pr", "recall_at_100_precision", "recall_at_99_precision", "bins"}
    calibration = load_calibration(out / "calibration.json", rule="condorcet", sequence="path")
    assert calibration.configuration["k"] == 5 and calibration.configuration["learned_on"] == "the first half of the frames"
    summary = (out / "summary.md").read_text()
    assert "## Calibrated confidence" in summary and (out / "reliability-k5.png").exists()
    assert "weights" in report["calibration"]  # the per-technique weights are still learned


@pytest.mark.parametrize("k", [10, 20])
def test_calibration_removes_condorcets_confident_mistakes_on_corridor(k):
    # the issue: wrong live decisions on Corridor with confidence >= 0.95 (condorcet, the voter's rule)
    from vpr_voter.evaluation.ballots import load_ballot_bags
    from vpr_voter.evaluation.metrics import correct_matches

    table = load_ballot_bags([BALLOTS], k)
    result = vote_batch("condorcet", table.ids, table.scores)
    correct = correct_matches(result.winners, table.truth)
    learn, held = split_frames(len(correct), "blocks")
    evidence = batch_evidence(result, table.ids)
    probability = fit_calibration(evidence[learn], correct[learn]).probabilities(evidence[held])
    confident_mistakes_before = int(np.sum((result.confidence[held] >= 0.95) & ~correct[held]))
    confident_mistakes_after = int(np.sum((probability >= 0.95) & ~correct[held]))
    assert confident_mistakes_before >= 5
    assert confident_mistakes_after < confident_mistakes_before / 2


HEAD = {"format": "vpr-ensemble calibration 1"}
LOGISTIC = {"method": "logistic", "features": ["margin"], "coefficients": [1.0], "intercept": 0.0}
ISOTONIC = {"method": "isotonic", "features": ["margin"], "x": [0.0, 1.0], "y": [0.2, 0.8]}


@pytest.mark.parametrize("entry, problem", [
    ({"method": "constant", "features": [], "probability": 7.5}, "probability must be a number in [0, 1]"),
    ({"method": "constant", "features": [], "probability": float("nan")}, "probability must be a number in [0, 1]"),
    ({"method": "constant", "features": [], "probability": True}, "probability must be a number in [0, 1]"),
    ({**LOGISTIC, "coefficients": [float("nan")]}, "coefficients must be finite numbers"),
    ({**LOGISTIC, "intercept": float("inf")}, "intercept must be a finite number"),
    ({**ISOTONIC, "y": [0.2, 1.5]}, "y must be numbers in [0, 1]"),
    ({**ISOTONIC, "x": [0.0, float("nan")]}, "x must be finite numbers"),
    ({**ISOTONIC, "y": [0.8, 0.2]}, "y must be non-decreasing"),
    ({**LOGISTIC, "features": ["margin", "margin"], "coefficients": [1.0, 1.0]}, "a feature appears twice"),
    ({**LOGISTIC, "k": -1}, "k must be a non-negative integer"),
    ({**LOGISTIC, "k": 2.5}, "k must be a non-negative integer"),
    ({**LOGISTIC, "position_scale": 0.0}, "position_scale must be a number in (0, 100]"),
    ({**LOGISTIC, "position_scale": float("nan")}, "position_scale must be a number in (0, 100]"),
    ({**LOGISTIC, "position_scale": "0.3"}, "position_scale must be a number in (0, 100]"),
])
def test_a_calibration_that_would_publish_a_confidence_outside_0_1_is_refused(tmp_path, entry, problem):
    """Before: probability 7.5 or a NaN coefficient was loaded, and PlaceMatch.confidence became 7.5 or NaN."""
    path = tmp_path / "c.json"
    path.write_text(json.dumps({**HEAD, "calibrations": [entry]}))  # NaN and Infinity as Python's json writes them
    with pytest.raises(CalibrationError) as error:
        load_calibration(path)
    assert f"{path} entry 0" in str(error.value) and problem in str(error.value), str(error.value)


def test_the_voter_refuses_such_a_calibration_at_start_and_at_run_time(tmp_path):
    from vpr_voter.node.core import voting_settings
    from vpr_voter.node.interface import VOTER_PARAMETERS

    path = tmp_path / "c.json"
    path.write_text(json.dumps({**HEAD, "calibrations": [{"method": "constant", "features": [], "probability": 7.5,
                                                          "rule": "condorcet", "sequence": "none"}]}))
    values = {p.name: (list(p.default) if p.kind == "str_list" else p.default) for p in VOTER_PARAMETERS}
    with pytest.raises(ValueError, match="probability must be a number in"):  # check_values and configure call it
        voting_settings({**values, "calibration": str(path)})


@pytest.mark.parametrize("entry", [
    {"method": "hunter2-SECRET", "features": []},
    {"method": "logistic", "features": ["hunter2-SECRET"], "coefficients": [1.0], "intercept": 0.0},
    {"method": "logistic", "features": ["margin"], "coefficients": ["hunter2-SECRET"], "intercept": 0.0},
    {"method": "constant", "features": [], "probability": "hunter2-SECRET"},
    {"method": "isotonic", "features": ["margin"], "x": ["hunter2-SECRET"], "y": [0.5]},
    {"method": "logistic", "features": "hunter2-SECRET", "coefficients": [1.0], "intercept": 0.0},
    {"method": "logistic", "features": ["margin"], "coefficients": [1.0], "intercept": 0.0, "k": "hunter2-SECRET"},
])
def test_a_refused_calibration_entry_is_named_never_quoted(tmp_path, entry):
    """Before: "malformed entry (ValueError(\"could not convert string to float: 'hunter2-SECRET'\"))" and
    "unknown evidence ['hunter2-SECRET']" quoted the file back to whoever set the parameter."""
    path = tmp_path / "c.json"
    path.write_text(json.dumps({**HEAD, "calibrations": [entry]}))
    with pytest.raises(CalibrationError) as error:
        load_calibration(path)
    assert f"{path} entry 0" in str(error.value) and "hunter2" not in str(error.value), str(error.value)


def test_a_file_that_is_no_calibration_is_named_never_quoted(tmp_path):
    for name, content in (("secret.yaml", b"db_password: hunter2-SECRET\n"), ("binary.json", b"\xff\xfehunter2"),
                          ("other.json", b'{"format": "hunter2-SECRET"}')):
        (tmp_path / name).write_bytes(content)
        with pytest.raises(CalibrationError) as error:
            load_calibration(tmp_path / name)
        assert str(tmp_path / name) in str(error.value) and "hunter2" not in str(error.value), str(error.value)
