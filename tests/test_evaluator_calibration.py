"""vpr-evaluate --calibration FILE: a calibration learnt by --calibrate on one run, applied to another
with nothing relearnt; its figures (ECE, the reliability bins, recall at 99% precision) are those of
decisions.csv's probabilities, and a file without an entry for what is evaluated is refused naming
what it has."""
from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from helpers.ballot_bags import write_ballots
from vpr_voter.evaluation.cli import main as evaluate_main

TECHNIQUES = ("a", "b", "c")
FRAMES = 80


def noisy_bag(path, seed: int):
    """Three techniques that rank the true place (q % 5) first with probability 0.75, 0.6, 0.45, with random
    scores; every 9th query is off the map (an empty ground truth)."""
    rng = np.random.default_rng(seed)
    ballots = {}
    for q in range(FRAMES):
        for n, t in enumerate(TECHNIQUES):
            true = q % 5
            first = true if rng.random() < (0.75, 0.6, 0.45)[n] else int(rng.choice([p for p in range(5) if p != true]))
            second = int(rng.choice([p for p in range(5) if p != first]))
            top = float(rng.uniform(0.5, 1.0))
            ballots[q, t] = ([first, second], [top, top * float(rng.uniform(0.2, 1.0))])
    return write_ballots(path, FRAMES, ids_of=lambda q, t: ballots[q, t][0], scores_of=lambda q, t: ballots[q, t][1],
                         techniques=TECHNIQUES, truth_of=lambda q: [] if q % 9 == 4 else [q % 5])


def ece_by_hand(confidence, correct, bins=10):
    """Expected calibration error over equal-width bins of [0, 1], written out."""
    total = 0.0
    for b in range(bins):
        inside = [(c, x) for c, x in zip(confidence, correct) if min(int(c * bins), bins - 1) == b]
        if inside:
            total += len(inside) / len(confidence) * abs(np.mean([x for _, x in inside]) - np.mean([c for c, _ in inside]))
    return total


def recall_at_99_by_hand(confidence, correct, positives):
    best = 0.0
    for t in sorted(set(confidence), reverse=True):
        accepted = [x for c, x in zip(confidence, correct) if c >= t]
        if sum(accepted) / len(accepted) >= 0.99 - 1e-12:
            best = max(best, sum(accepted) / positives)
    return best


@pytest.fixture(scope="module")
def learnt(tmp_path_factory):
    folder = tmp_path_factory.mktemp("learnt")
    out = folder / "report"
    assert evaluate_main([str(noisy_bag(folder / "first", 1)), "--rules", "borda,plurality", "--top-k", "2",
                          "--calibrate", "--sequence", "path", "--sequence-length", "3", "--sequence-sweep", "",
                          "--out", str(out), "--quiet"]) == 0
    return out / "calibration.json"


@pytest.mark.parametrize("sequence", ["none", "path"])
def test_a_calibration_learnt_on_one_run_is_applied_to_another_and_its_figures_are_decisions_csvs(
        tmp_path, learnt, sequence):
    from vpr_voter.stages.calibration import batch_evidence, load_calibration
    from vpr_voter.evaluation.ballots import load_ballot_bags
    from vpr_voter.stages.sequence import SequenceSettings, sequence_batch
    from vpr_voter.voting.vote import vote_batch

    bag, out = noisy_bag(tmp_path / "second", 2), tmp_path / "report"
    before = learnt.read_bytes()
    assert evaluate_main([str(bag), "--rules", "borda,plurality", "--top-k", "2", "--calibration", str(learnt),
                          "--sequence", sequence, "--sequence-length", "3", "--sequence-sweep", "",
                          "--out", str(out), "--quiet"]) == 0
    assert learnt.read_bytes() == before and not (out / "calibration.json").exists()  # nothing relearnt
    report = json.loads((out / "report.json").read_text())
    calibration = report["probability_calibration"]
    assert calibration["applied"] == str(learnt)
    with open(out / "decisions.csv") as f:
        rows = list(csv.DictReader(f))
    table = load_ballot_bags([bag], 2)
    for entry in calibration["entries"]:
        assert entry["sequence"] == sequence
        mine = [row for row in rows if row["rule"] == entry["rule"] and row["k"] == "2"]
        assert len(mine) == FRAMES and all(row["probability"] != "" for row in mine)
        probability = [float(row["probability"]) for row in mine]
        correct = [(row["stage_correct"] if sequence != "none" else row["correct"]) == "1" for row in mine]
        on_map = sum(row["ground_truth"] == "on-map" for row in mine)
        after = entry["after"]
        assert after["ece"] == pytest.approx(ece_by_hand(probability, correct), abs=1e-5)
        assert after["recall_at_99_precision"] == pytest.approx(recall_at_99_by_hand(probability, correct, on_map), abs=1e-6)
        assert sum(after["bins"]["count"]) == FRAMES
        own = [float(row["stage_confidence"] if sequence != "none" else row["confidence"]) for row in mine]
        assert entry["before"]["ece"] == pytest.approx(ece_by_hand(own, correct), abs=1e-5)
        # the file's map, applied to this run's evidence (learnt on the other bag, not here)
        result = vote_batch(entry["rule"], *table.top(2))
        stage = sequence_batch(SequenceSettings(sequence, 3), result.ranking, result.scores, places=5) \
            if sequence != "none" else None
        winners = stage.winners if stage is not None else result.winners
        learned = load_calibration(learnt, rule=entry["rule"], sequence=sequence, k=2)
        expected = np.where(winners >= 0, learned.probabilities(batch_evidence(result, table.ids[:, :, :2], stage)), 0.0)
        np.testing.assert_allclose(probability, expected, atol=1e-6)
    assert "## Calibrated confidence" in (out / "summary.md").read_text() and (out / "reliability-k2.png").is_file()


@pytest.mark.parametrize("options, asked", [
    (["--rules", "irv", "--top-k", "2"], "rule irv"),
    (["--rules", "borda", "--top-k", "2", "--sequence", "hmm"], "sequence hmm"),
    (["--rules", "borda", "--top-k", "1"], "K 1"),
])
def test_a_calibration_without_an_entry_for_what_is_evaluated_is_refused_naming_what_it_has(
        tmp_path, learnt, capsys, options, asked):
    bag = noisy_bag(tmp_path / "second", 2)
    assert evaluate_main([str(bag), "--calibration", str(learnt), *options, "--out", str(tmp_path / "r"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("vpr-evaluate: --calibration ") and asked in err[0], err
    assert "it has: borda, K = 2, sequence none" in err[0] and not (tmp_path / "r").exists()


def test_calibrate_and_calibration_together_are_refused(tmp_path, learnt, capsys):
    bag = noisy_bag(tmp_path / "second", 2)
    assert evaluate_main([str(bag), "--calibrate", "--calibration", str(learnt), "--out", str(tmp_path / "r"),
                          "--quiet"]) == 2
    assert "use one of them" in capsys.readouterr().err
