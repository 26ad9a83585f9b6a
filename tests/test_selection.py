"""The chosen ensemble: the search over all subsets at once equals voting each subset on its own,
the choice (the simplest configuration within noise of the top, baselines first) and its
tie-breaks, cross-validated weights, the held-out measures, the voter's parameters file, and --select."""
from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from vpr_voter.evaluation.metrics import correct_matches, oracle_bound
from vpr_voter.evaluation.selection import (FOLDS, SelectionError, cross_validated_weights, fold_blocks, reciprocal_ranks,
                                  VOTER_KEY, select_ensemble, standard_error, technique_weights, truth_keys,
                                  write_voter_parameters)
from vpr_voter.stages.sequence import SequenceSettings, sequence_batch
from vpr_voter.voting.vote import vote_batch

REPO = Path(__file__).resolve().parent.parent
BALLOTS = REPO / "bags" / "corridor_ballots"
RULES = ("plurality", "borda", "condorcet", "contingent", "irv")
TECHNIQUES = ("a", "b", "c", "d")


def noisy_techniques(frames=60, places=40, k=6, seed=0, quality=(0.7, 0.5, 0.4, 0.2)):
    """Ballots of techniques that rank the true place (frame f: place f % places) first with the given
    probabilities, else somewhere in their top-k or not at all."""
    rng = np.random.default_rng(seed)
    ids = np.zeros((frames, len(quality), k), np.int64)
    for f in range(frames):
        true = f % places
        for n, q in enumerate(quality):
            others = rng.choice([p for p in range(places) if p != true], k, replace=False)
            row = others.copy()
            if rng.random() < q:
                row[0] = true
            elif rng.random() < 0.5:
                row[int(rng.integers(1, k))] = true
            ids[f, n] = row
    scores = np.sort(rng.random(ids.shape), axis=2)[:, :, ::-1].copy()
    truth = [{f % places} for f in range(frames)]
    return ids, scores, truth


def brute_force(ids, scores, truth, frames, rules, ks):
    """Every (subset, rule, K)'s correct count on `frames`, each subset voted on its own."""
    out = {}
    for size in range(1, ids.shape[1] + 1):
        for subset in itertools.combinations(range(ids.shape[1]), size):
            for rule in rules:
                for k in ks:
                    result = vote_batch(rule, ids[frames][:, list(subset), :k], scores[frames][:, list(subset), :k])
                    out[(subset, rule, k)] = int(correct_matches(result.winners, [truth[f] for f in frames]).sum())
    return out


def test_the_search_finds_what_voting_each_subset_alone_finds():
    ids, scores, truth = noisy_techniques()
    learn, held = np.arange(30), np.arange(30, 60)
    selection = select_ensemble(ids, scores, truth, TECHNIQUES, learn, held, RULES, (1, 3, 6))
    counts = brute_force(ids, scores, truth, learn, RULES, (1, 3, 6))
    assert selection.searched == len(counts) == 15 * 5 * 3
    assert selection.top_learn_accuracy == max(counts.values()) / len(learn)
    for config, learn_accuracy, _ in selection.runners_up:
        subset = tuple(TECHNIQUES.index(t) for t in config.techniques)
        assert counts[(subset, config.rule, config.k)] == round(learn_accuracy * len(learn))


def test_held_out_measures_are_those_of_the_held_out_frames():
    ids, scores, truth = noisy_techniques(seed=1)
    learn, held = np.arange(0, 60, 2), np.arange(1, 60, 2)
    s = select_ensemble(ids, scores, truth, TECHNIQUES, learn, held, RULES, (3, 6), paper_rules=("borda",))
    held_truth = [truth[f] for f in held]
    index = [TECHNIQUES.index(t) for t in s.best.techniques]
    chosen = vote_batch(s.best.rule, ids[held][:, index, :s.best.k], scores[held][:, index, :s.best.k])
    assert s.held_out_accuracy == correct_matches(chosen.winners, held_truth).mean()
    single = [correct_matches(ids[held, n, 0], held_truth).mean() for n in range(4)]
    assert s.best_single == (TECHNIQUES[int(np.argmax(single))], max(single))
    assert s.oracle == oracle_bound(ids[held, :, 0], held_truth)
    everyone = vote_batch("borda", ids[held][:, :, :s.best.k], scores[held][:, :, :s.best.k])
    assert s.paper_rules == {"borda": correct_matches(everyone.winners, held_truth).mean()}


def test_ties_go_to_the_ranking_then_to_fewer_techniques():
    ids, scores, truth = noisy_techniques(quality=(1.0, 0.3, 0.3, 0.3))
    s = select_ensemble(ids, scores, truth, TECHNIQUES, np.arange(30), np.arange(30, 60), RULES, (1, 6))
    assert s.learn_accuracy == 1.0
    # every rule over technique a alone is always right; a alone, with the first rule and the smallest K
    assert (s.best.techniques, s.best.rule, s.best.k) == (("a",), "plurality", 1)


def choice_by_definition(ids, scores, truth, learn, rules, ks, folds=FOLDS):
    """The module's choice, written plainly: every (subset, rule, K) voted on its own over the
    calibration frames; the top by (correct, reciprocal ranks, fewer techniques, rule order, K); its
    standard error over `folds` contiguous blocks; the simplest configuration within it (a single
    technique or all techniques first, by score; else the fewest techniques, then the score)."""
    n = ids.shape[1]
    frames = [truth[f] for f in learn]
    keys = truth_keys(truth, learn, 1000)
    entries = []
    for size in range(1, n + 1):
        for subset in itertools.combinations(range(n), size):
            for r, rule in enumerate(rules):
                for k in ks:
                    result = vote_batch(rule, ids[learn][:, list(subset), :k], scores[learn][:, list(subset), :k])
                    hits = correct_matches(result.winners, frames)
                    rr = round(float(reciprocal_ranks(result.ranking, keys, 1000).sum()), 9)
                    entries.append(dict(subset=subset, rule=rule, k=k, hits=hits, key=(-int(hits.sum()), -rr, size, r, k)))
    top = min(entries, key=lambda e: e["key"])
    blocks = np.array_split(np.arange(len(learn)), folds)
    se = np.std([top["hits"][b].mean() for b in blocks], ddof=1) / np.sqrt(folds)
    within = [e for e in entries if e["hits"].mean() >= top["hits"].mean() - se - 1e-12]

    def simplest(e):
        size = len(e["subset"])
        return (0,) + e["key"] if size in (1, n) else (1, size) + e["key"]
    return min(within, key=simplest), top, se


@pytest.mark.parametrize("seed", [0, 5, 16])
def test_the_choice_is_the_simplest_configuration_within_noise_of_the_top(seed):
    ids, scores, truth = noisy_techniques(frames=80, seed=seed, quality=(0.6, 0.55, 0.5, 0.45))
    learn, held = np.arange(40), np.arange(40, 80)
    expected, top, se = choice_by_definition(ids, scores, truth, learn, RULES, (1, 3, 6))
    s = select_ensemble(ids, scores, truth, TECHNIQUES, learn, held, RULES, (1, 3, 6))
    chosen = (tuple(TECHNIQUES[i] for i in expected["subset"]), expected["rule"], expected["k"])
    assert (s.best.techniques, s.best.rule, s.best.k) == chosen
    assert s.learn_accuracy == expected["hits"].mean()
    assert (s.top.techniques, s.top.rule, s.top.k) == (tuple(TECHNIQUES[i] for i in top["subset"]), top["rule"], top["k"])
    assert s.noise == pytest.approx(se) and s.folds == FOLDS


def test_the_choice_is_not_simply_the_top_score_on_a_small_split():
    # four mediocre techniques with independent errors, 40 calibration frames: the subset that happens
    # to score highest is within noise of a rule over all techniques, which is chosen
    ids, scores, truth = noisy_techniques(frames=80, seed=16, quality=(0.6, 0.55, 0.5, 0.45))
    s = select_ensemble(ids, scores, truth, TECHNIQUES, np.arange(40), np.arange(40, 80), RULES, (1, 3, 6))
    assert s.top.techniques == ("a", "c", "d")
    assert s.top_learn_accuracy > s.learn_accuracy >= s.top_learn_accuracy - s.noise
    assert s.best.techniques == TECHNIQUES


@pytest.mark.parametrize("seed", range(6))
def test_the_choice_never_scores_below_the_baselines_on_the_calibration_split(seed):
    ids, scores, truth = noisy_techniques(frames=60, seed=seed, quality=(0.7, 0.5, 0.45, 0.3))
    learn = np.arange(30)
    s = select_ensemble(ids, scores, truth, TECHNIQUES, learn, np.arange(30, 60), RULES, (1, 6))
    frames = [truth[f] for f in learn]
    singles = [correct_matches(ids[learn, n, 0], frames).mean() for n in range(len(TECHNIQUES))]
    everyone = [correct_matches(vote_batch(rule, ids[learn][:, :, :k], scores[learn][:, :, :k]).winners, frames).mean()
                for rule in RULES for k in (1, 6)]
    assert s.learn_accuracy >= max(singles + everyone) - 1e-12


def test_blocks_and_their_standard_error():
    assert fold_blocks(7, 3).tolist() == [0, 0, 0, 1, 1, 2, 2]
    assert fold_blocks(2, 5).tolist() == [0, 1]  # fewer frames than blocks: one frame each
    assert standard_error(np.array([0.5, 1.0, 0.75])) == pytest.approx(np.std([0.5, 1.0, 0.75], ddof=1) / np.sqrt(3))
    assert standard_error(np.array([0.8])) == 0.0


def test_weights_are_learned_on_the_other_blocks():
    rng = np.random.default_rng(0)
    top1 = rng.random((12, 3)) < [0.9, 0.5, 0.2]
    block = fold_blocks(12, 3)
    weights = cross_validated_weights(top1, block)
    for f in range(12):
        np.testing.assert_allclose(weights[f], technique_weights(top1[block != block[f]]))
    np.testing.assert_allclose(cross_validated_weights(top1, np.zeros(12, np.int64)), np.tile(technique_weights(top1), (12, 1)))


def test_weighted_choices_are_scored_by_cross_validation():
    ids, scores, truth = noisy_techniques(seed=4)
    learn = np.arange(30)
    s = select_ensemble(ids, scores, truth, TECHNIQUES, learn, np.arange(30, 60), ("borda",), (6,), weighted=True)
    frames = [truth[f] for f in learn]
    weights = cross_validated_weights(np.stack([correct_matches(ids[learn, n, 0], frames) for n in range(4)], axis=1),
                                      fold_blocks(len(learn)))
    for config, learn_accuracy, _ in s.runners_up:
        index = [TECHNIQUES.index(t) for t in config.techniques]
        result = vote_batch("borda", ids[learn][:, index], scores[learn][:, index],
                            weights=weights[:, index] if config.weights else None)
        assert correct_matches(result.winners, frames).mean() == learn_accuracy


def test_reciprocal_ranks():
    ranking = np.array([[5, 3, 9], [1, 2, -1], [7, -1, -1]])
    keys = truth_keys([{3}, {8}, {7}], np.arange(3), 10)
    assert reciprocal_ranks(ranking, keys, 10).tolist() == [0.5, 0.0, 1.0]


def test_the_parameters_file_is_the_voters(tmp_path):
    ids, scores, truth = noisy_techniques(seed=2)
    s = select_ensemble(ids, scores, truth, TECHNIQUES, np.arange(30), np.arange(30, 60), RULES, (3,), weighted=True)
    path = tmp_path / "ensemble.yaml"
    write_voter_parameters(path, s, "the first half", "the second half")
    parameters = yaml.safe_load(path.read_text())[VOTER_KEY]["ros__parameters"]
    assert parameters["rule"] == s.best.rule and parameters["voters"] == list(s.best.techniques)
    assert parameters["ballot_depth"] == s.best.k  # the voter votes at the chosen K whatever the ballots' length
    from vpr_voter.node.interface import VOTER_PARAMETERS

    assert set(parameters) <= {p.name for p in VOTER_PARAMETERS}
    if s.best.weights:
        from vpr_voter.voting.weights import parse_weights

        assert parse_weights(parameters["weights"]) == pytest.approx(dict(zip(s.best.techniques, s.best.weights)), rel=1e-5)
    rclpy_parameter = pytest.importorskip("rclpy.parameter")
    loaded = rclpy_parameter.parameter_dict_from_yaml_file(str(path))  # what --params-file reads
    assert loaded["rule"].value.string_value == s.best.rule
    assert loaded["ballot_depth"].value.integer_value == s.best.k


def test_too_many_techniques_are_refused():
    ids = np.zeros((4, 17, 2), np.int64)
    with pytest.raises(SelectionError, match="at most 16"):
        select_ensemble(ids, np.zeros(ids.shape), [{0}] * 4, [f"t{i}" for i in range(17)], np.arange(2), np.arange(2, 4),
                        RULES, (1,))


@pytest.mark.slow
@pytest.mark.extended  # a selection over every subset: about 11 s
def test_select_writes_the_voters_parameters_and_a_selection_section(tmp_path):
    from vpr_voter.evaluation.cli import main

    out = tmp_path / "report"
    assert main([str(BALLOTS), "--top-k", "1,5", "--rules", "borda", "--select", "--out", str(out), "--quiet"]) == 0
    report = json.loads((out / "report.json").read_text())
    selection = report["selection"]
    assert selection["searched"] == 255 * 5 * 2 * 3  # x the stages none, path and hmm
    assert set(selection["paper_rules"]) == set(RULES)
    assert selection["learned_on"] != selection["measured_on"]
    parameters = yaml.safe_load((out / "ensemble.yaml").read_text())[VOTER_KEY]["ros__parameters"]
    assert parameters["voters"] == selection["best"]["techniques"]
    assert parameters["sequence"] == selection["best"]["sequence"] and selection["stages"] == ["none", "path", "hmm"]
    summary = (out / "summary.md").read_text()
    assert "## Selection" in summary and "best single technique" in summary and "oracle bound" in summary


@pytest.mark.parametrize("tie_break", ["total,id", "id"])
def test_the_written_parameters_decide_live_as_the_search_measured(tmp_path, tie_break):
    """ensemble.yaml in a voter fed the technique nodes' full 20-id ballots decides every frame as the
    chosen configuration did in the search (its K read from ballot_depth, its voters, its weights, its
    tie-break chain)."""
    from vpr_msgs_py import BallotData
    from vpr_voter.evaluation.splits import split_frames
    from vpr_voter.evaluation.ballots import load_ballot_bags
    from vpr_voter.node.synchroniser import SyncConfig
    from vpr_voter.node.core import VoterCore, voting_settings
    from vpr_voter.node.interface import VOTER_PARAMETERS

    table = load_ballot_bags([BALLOTS], 20)
    learn, held = split_frames(len(table.ids), "blocks")
    s = select_ensemble(table.ids, table.scores, table.truth, table.techniques, learn, held, RULES, (1, 5),
                        weighted=True, tie_break=tie_break)
    assert s.best.k < table.k  # the ballots hold more ids than the choice reads
    path = tmp_path / "ensemble.yaml"
    write_voter_parameters(path, s, "the first half", "the second half")
    parameters = yaml.safe_load(path.read_text())[VOTER_KEY]["ros__parameters"]
    assert parameters["tie_break"] == tie_break
    defaults = {p.name: (list(p.default) if p.kind == "str_list" else p.default) for p in VOTER_PARAMETERS}
    core = VoterCore(SyncConfig(voters=tuple(parameters["voters"])), voting_settings({**defaults, **parameters}))
    chosen = [table.techniques.index(t) for t in s.best.techniques]
    expected = vote_batch(s.best.rule, table.ids[:, chosen, :s.best.k], table.scores[:, chosen, :s.best.k],
                          weights=list(s.best.weights) or None, tie_break=tie_break).winners
    for f, stamp in enumerate(table.stamps):
        outcomes = []
        for n in chosen:
            outcomes += core.add(BallotData(int(stamp), table.techniques[n], table.reference_set, table.ids[f, n],
                                            table.scores[f, n], reference_count=table.reference_count), float(f))
        [outcome] = outcomes
        assert outcome.winner == expected[f], f"frame {f}"


STAGES = (SequenceSettings(), SequenceSettings("path", 5), SequenceSettings("hmm"))


def staged_choice_by_definition(ids, scores, truth, learn, rules, ks, stages, places, folds=FOLDS):
    """`choice_by_definition` with the stages: each (subset, rule, K, stage) voted on its own over every
    frame, the stage run over the whole stream, scored on the calibration frames; a stage ranks after the
    number of techniques in the top's ties, and in simplicity after being a baseline or the subset's size."""
    n = ids.shape[1]
    frames = [truth[f] for f in learn]
    keys = truth_keys(truth, learn, 1000)
    entries = []
    for size in range(1, n + 1):
        for subset in itertools.combinations(range(n), size):
            for r, rule in enumerate(rules):
                for k in ks:
                    result = vote_batch(rule, ids[:, list(subset), :k], scores[:, list(subset), :k])
                    for g, stage in enumerate(stages):
                        winners, ranking = result.winners, result.ranking
                        if stage.enabled:
                            staged = sequence_batch(stage, result.ranking, result.scores, places=places)
                            winners, ranking = staged.winners, staged.ranking
                        hits = correct_matches(winners[learn], frames)
                        rr = round(float(reciprocal_ranks(ranking[learn], keys, 1000).sum()), 9)
                        entries.append(dict(subset=subset, rule=rule, k=k, stage=stage, hits=hits,
                                            key=(-int(hits.sum()), -rr, size, g, r, k)))
    top = min(entries, key=lambda e: e["key"])
    blocks = np.array_split(np.arange(len(learn)), folds)
    se = np.std([top["hits"][b].mean() for b in blocks], ddof=1) / np.sqrt(folds)
    within = [e for e in entries if e["hits"].mean() >= top["hits"].mean() - se - 1e-12]

    def simplest(e):
        size, staged = len(e["subset"]), int(e["stage"].enabled)
        return (0, staged) + e["key"] if size in (1, n) else (1, size, staged) + e["key"]
    return min(within, key=simplest), top, se


@pytest.mark.parametrize("sequential", [True, False])
def test_the_search_includes_the_sequence_stage_and_a_stage_that_clearly_wins_is_chosen(tmp_path, sequential):
    # the true place advances one place a frame: a stage recovers what the frames alone miss; shuffled
    # frames (no order to follow) make the stage useless, and the choice goes without one
    ids, scores, truth = noisy_techniques(frames=80, places=80, seed=3, quality=(0.45, 0.4, 0.35, 0.3))
    if not sequential:
        order = np.random.default_rng(0).permutation(80)
        ids, scores, truth = ids[order], scores[order], [truth[f] for f in order]
    learn, held = np.arange(40), np.arange(40, 80)
    s = select_ensemble(ids, scores, truth, TECHNIQUES, learn, held, RULES[:2], (1, 6), stages=STAGES,
                        reference_count=80)
    assert s.searched == 15 * 2 * 2 * 3
    expected, top, se = staged_choice_by_definition(ids, scores, truth, learn, RULES[:2], (1, 6), STAGES, 80)
    chosen = (tuple(TECHNIQUES[i] for i in expected["subset"]), expected["rule"], expected["k"], expected["stage"])
    assert (s.best.techniques, s.best.rule, s.best.k, s.best.stage) == chosen
    assert s.learn_accuracy == expected["hits"].mean() and s.noise == pytest.approx(se)
    frame_by_frame = select_ensemble(ids, scores, truth, TECHNIQUES, learn, held, RULES[:2], (1, 6))
    if sequential:
        assert s.best.stage.enabled and s.learn_accuracy > frame_by_frame.learn_accuracy + 3 * s.noise
        assert s.held_out_accuracy > frame_by_frame.held_out_accuracy
    else:
        assert not s.best.stage.enabled
    path = tmp_path / "ensemble.yaml"
    write_voter_parameters(path, s, "the first half", "the second half")
    parameters = yaml.safe_load(path.read_text())[VOTER_KEY]["ros__parameters"]
    assert parameters["sequence"] == s.best.stage.sequence
    if s.best.stage.enabled:
        assert {n: parameters[n] for n in ("sequence_length", "velocity_min", "hmm_band", "hmm_floor")} == \
            {n: getattr(s.best.stage, n) for n in ("sequence_length", "velocity_min", "hmm_band", "hmm_floor")}
    from vpr_voter.node.interface import VOTER_PARAMETERS

    assert set(parameters) <= {p.name for p in VOTER_PARAMETERS}
