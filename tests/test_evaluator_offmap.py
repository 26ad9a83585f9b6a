"""Off-map queries in the evaluator: a query whose ground truth is empty (no reference is correct) counts
as a negative (an answer to it is a false positive), accuracy is over the on-map queries, the share of
off-map queries answered is reported at the report's operating thresholds, and a frame with no ground
truth message at all is left out of every figure; decisions.csv carries what recomputes them."""
from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from helpers.ballot_bags import write_ballots
from vpr_voter.evaluation.cli import main as evaluate_main

FRAMES = 20
OFF_MAP = (3, 8, 13, 17)  # empty ground truth
UNLABELLED = 19  # no ground-truth message
WRONG = (5, 10)  # on-map frames where a and b agree on the wrong place


def truth_of(q: int) -> list[int] | None:
    return None if q == UNLABELLED else [] if q in OFF_MAP else [q % 5]


def ids_of(q: int, technique: str) -> list[int]:
    t = q % 5
    if q in WRONG:
        return {"a": [(t + 1) % 5, t], "b": [(t + 1) % 5, t], "c": [t, (t + 2) % 5]}[technique]
    if q == 6:  # right, by two of three
        return {"a": [t, (t + 2) % 5], "b": [t, (t + 3) % 5], "c": [(t + 1) % 5, t]}[technique]
    if q == 17:  # off the map, yet a and b agree: a confident false positive
        return {"a": [4, 0], "b": [4, 0], "c": [2, 3]}[technique]
    if q in OFF_MAP:  # off the map: the techniques disagree
        return {"a": [0, 1], "b": [2, 3], "c": [4, 0]}[technique]
    return [t, (t + 1 + "abc".index(technique)) % 5]


@pytest.fixture
def off_map_bag(tmp_path):
    return write_ballots(tmp_path / "offmap", FRAMES, ids_of=ids_of, techniques=("a", "b", "c"), truth_of=truth_of)


def decisions(out) -> list[dict[str, str]]:
    with open(out / "decisions.csv") as f:
        return list(csv.DictReader(f))


def recall_at_precision_by_hand(confidence: list[float], correct: list[bool], positives: int, precision: float):
    """(largest recall, its threshold) over thresholds t (accept confidence >= t) whose accepted answers
    have at least `precision`; (0, None) when none has. Plain Python, not the evaluator's code."""
    best, threshold = 0.0, None
    for t in sorted(set(confidence), reverse=True):
        accepted = [c for x, c in zip(confidence, correct) if x >= t]
        if sum(accepted) / len(accepted) >= precision - 1e-12 and sum(accepted) / positives > best:
            best, threshold = sum(accepted) / positives, t
    return best, threshold


def test_off_map_queries_are_negatives_and_reported_apart(tmp_path, off_map_bag, capsys):
    out = tmp_path / "report"
    assert evaluate_main([str(off_map_bag), "--rules", "plurality,borda", "--top-k", "2", "--out", str(out), "--quiet"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["queries"] == {"on_map": 15, "off_map": 4, "without_ground_truth": 1}
    plurality = report["by_k"]["2"]["rules"]["plurality"]
    assert plurality["correct"] == 13 and plurality["accuracy"] == pytest.approx(13 / 15)  # on-map queries only
    # confidence 1: 12 on-map frames, all right; 0.667: frames 5, 10 (wrong), 6 (right) and off-map 17
    assert plurality["recall_at_100_precision"] == pytest.approx(12 / 15)
    off = plurality["off_map"]
    assert off["queries"] == 4 and off["answered"] == 1.0  # every off-map query got an answer (confidence > 0)
    assert off["threshold_99_precision"] == pytest.approx(1.0) and off["answered_at_99_precision"] == 0.0
    assert plurality["recall_at_99_precision"] == pytest.approx(12 / 15)
    err = capsys.readouterr().err
    assert "1 frames have no ground truth message" in err and "off-map" in err
    summary = (out / "summary.md").read_text()
    assert "Off-map queries" in summary and "4 off-map" in summary


def test_decisions_csv_recomputes_the_reports_figures(tmp_path, off_map_bag):
    out = tmp_path / "report"
    assert evaluate_main([str(off_map_bag), "--rules", "plurality,borda", "--top-k", "1,2", "--sequence", "hmm",
                          "--out", str(out), "--quiet"]) == 0
    report = json.loads((out / "report.json").read_text())
    rows = decisions(out)
    assert {row["ground_truth"] for row in rows if int(row["frame"]) in OFF_MAP} == {"off-map"}
    assert {row["ground_truth"] for row in rows if int(row["frame"]) == UNLABELLED} == {"none"}
    assert {row["stage"] for row in rows} == {"hmm"} and all(row["probability"] == "" for row in rows)
    for k in ("1", "2"):
        for rule in ("plurality", "borda"):
            mine = [row for row in rows if row["k"] == k and row["rule"] == rule and row["ground_truth"] != "none"]
            on_map = sum(row["ground_truth"] == "on-map" for row in mine)
            frame = report["by_k"][k]["rules"][rule]
            assert frame["accuracy"] == pytest.approx(sum(int(row["correct"]) for row in mine) / on_map)
            recall, threshold = recall_at_precision_by_hand([float(row["confidence"]) for row in mine],
                                                            [row["correct"] == "1" for row in mine], on_map, 0.99)
            assert frame["recall_at_99_precision"] == pytest.approx(recall, abs=1e-6)
            answered = [row for row in mine if row["ground_truth"] == "off-map" and int(row["reference_id"]) >= 0
                        and threshold is not None and float(row["confidence"]) >= threshold]
            assert frame["off_map"]["answered_at_99_precision"] == pytest.approx(len(answered) / len(OFF_MAP))
            stage = report["sequence"]["by_k"][k]["rules"][rule]
            assert stage["accuracy"] == pytest.approx(sum(int(row["stage_correct"]) for row in mine) / on_map)
            recall, _ = recall_at_precision_by_hand([float(row["stage_confidence"]) for row in mine],
                                                    [row["stage_correct"] == "1" for row in mine], on_map, 0.99)
            assert stage["recall_at_99_precision"] == pytest.approx(recall, abs=1e-6)
            assert stage["frame_accuracy"] == frame["accuracy"]


def test_no_ground_truth_message_is_not_an_empty_ground_truth(off_map_bag):
    from vpr_voter.evaluation.ballots import load_ballot_bags

    table = load_ballot_bags([off_map_bag], 2)
    assert np.flatnonzero(~table.labelled).tolist() == [UNLABELLED]
    assert np.flatnonzero(table.off_map).tolist() == list(OFF_MAP)
    assert table.on_map.sum() == 15 and not table.on_map[UNLABELLED] and not table.off_map[UNLABELLED]
