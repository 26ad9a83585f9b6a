"""Techniques in the report as rules are: AUC-PR, recall at 100% precision and R@N rows (a technique's
decision is its top-1, its confidence the top-1 score), and a tie for the best single technique
reported as a tie."""
from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import REPO
from helpers.ballot_bags import write_ballots
from vpr_voter.evaluation.ballots import load_ballot_bags
from vpr_voter.evaluation.cli import main as evaluate_main

BALLOTS = REPO / "bags" / "corridor_ballots"


def run(tmp_path, *args) -> tuple[dict, str]:
    out = tmp_path / "report"
    assert evaluate_main([*map(str, args), "--out", str(out), "--quiet"]) == 0
    return json.loads((out / "report.json").read_text()), (out / "summary.md").read_text()


def plain_pr(scores: list[float], hits: list[bool]) -> tuple[float, float]:
    """AUC-PR and recall at 100% precision, accepting frames by falling score, equal scores together."""
    auc, recall_full, tp, previous = 0.0, 0.0, 0, 0.0
    order = sorted(range(len(scores)), key=lambda i: -scores[i])
    for place, i in enumerate(order):
        tp += hits[i]
        if place + 1 < len(order) and scores[order[place + 1]] == scores[i]:
            continue
        precision, recall = tp / (place + 1), tp / len(scores)
        auc += (recall - previous) * precision
        previous = recall
        if precision == 1.0:
            recall_full = recall
    return auc, recall_full


def test_techniques_get_pr_and_recall_at_n_rows(tmp_path):
    report, summary = run(tmp_path, BALLOTS, "--top-k", "5")
    entry = report["by_k"]["5"]
    table = load_ballot_bags([BALLOTS], 5)
    for n, name in enumerate(table.techniques):
        got = entry["techniques"][name]
        hits = [int(table.ids[f, n, 0]) in table.truth[f] for f in range(len(table.stamps))]
        auc, full = plain_pr([float(s) for s in table.scores[:, n, 0]], hits)
        assert got["auc_pr"] == pytest.approx(auc, abs=1e-6), name
        assert got["recall_at_100_precision"] == pytest.approx(full, abs=1e-6), name
        for depth in (1, 5):
            within = np.mean([bool(set(table.ids[f, n, :depth].tolist()) & table.truth[f]) for f in range(len(hits))])
            assert got["recall_at_n"][str(depth)] == pytest.approx(within, abs=1e-6), (name, depth)
        assert len(got["pr_curve"]["precision"]) == len(got["pr_curve"]["recall"]) > 0
    assert "| technique | correct | accuracy | AUC-PR | EP | recall @ 100% precision | R@1 | R@5 | R@10 | R@25 |" in summary
    assert f"| HybridNet | 100 | 0.901 | {entry['techniques']['HybridNet']['auc_pr']:.3f} |" in summary


def test_a_tie_for_the_best_technique_is_reported_as_a_tie(tmp_path):
    # a is right on even queries, b on odd ones: 6 of 12 each, and c never
    def ids_of(q, t):
        right, wrong = q % 5, (q + 1) % 5
        good = (t == "a") == (q % 2 == 0) and t != "c"
        return [right, wrong] if good else [wrong, right]

    write_ballots(tmp_path / "tie", 12, ids_of=ids_of, techniques=("a", "b", "c"))
    report, summary = run(tmp_path, tmp_path / "tie", "--top-k", "2")
    best = report["by_k"]["2"]["best_technique"]
    assert best["names"] == ["a", "b"] and best["correct"] == 6 and best["accuracy"] == pytest.approx(0.5)
    assert best["name"] == "a = b"
    assert "Best single technique: a and b, tied (6 of 12 each, 0.500)" in summary
    assert {key.split(" vs ")[1] for key in report["by_k"]["2"]["mcnemar_best"]} == {"a", "b"}
