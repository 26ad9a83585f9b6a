"""A rule that refuses frames (kemeny beyond its exact bound) never aborts an evaluation: the report
counts its refused frames, per rule and K, in report.json and summary.md."""
from __future__ import annotations

import csv
import json

import pytest

from conftest import REPO
from vpr_voter.evaluation.cli import main as evaluate_main

BALLOTS = REPO / "bags" / "corridor_ballots"


@pytest.mark.slow
def test_an_evaluation_with_calibration_counts_the_frames_kemeny_refuses(tmp_path):
    """`vpr-evaluate bags/corridor_ballots --rules all --calibrate` crashed with KeyError: 'kemeny'
    (kemeny left out of the report, then looked up for calibration); two rules show it as well."""
    out = tmp_path / "report"
    rules = ["plurality", "kemeny"]
    assert evaluate_main([str(BALLOTS), "--rules", ",".join(rules), "--calibrate", "--top-k", "5,20", "--out", str(out),
                          "--fallback-rule", "none", "--quiet"]) == 0
    report = json.loads((out / "report.json").read_text())
    summary = (out / "summary.md").read_text()
    with open(out / "decisions.csv") as f:
        decisions = list(csv.DictReader(f))
    for k in report["by_k"]:
        entry = report["by_k"][k]
        assert set(entry["rules"]) == set(rules)
        refused = {rule: e["refused_frames"] for rule, e in entry["rules"].items()}
        assert all(n == 0 for rule, n in refused.items() if rule != "kemeny")
        undecided = sum(row["rule"] == "kemeny" and row["k"] == k and row["reference_id"] == "-1" for row in decisions)
        assert refused["kemeny"] == undecided
        if refused["kemeny"]:
            assert f"kemeny refused {refused['kemeny']} of 111 frames at K = {k}" in summary
    assert report["by_k"]["20"]["rules"]["kemeny"]["refused_frames"] > 0  # ~60 candidates a frame at K = 20
    assert {row["rule"] for row in report["calibration"]["held_out"]} == set(rules)


@pytest.mark.slow
def test_by_default_the_frames_a_rule_refuses_are_decided_by_the_voters_fallback_rule(tmp_path):
    """As the live voter does (fallback_rule schulze): every frame decided, the refusals still counted."""
    out = tmp_path / "report"
    assert evaluate_main([str(BALLOTS), "--rules", "kemeny,schulze", "--top-k", "20", "--out", str(out), "--quiet"]) == 0
    report = json.loads((out / "report.json").read_text())
    with open(out / "decisions.csv") as f:
        decisions = [row for row in csv.DictReader(f) if row["rule"] == "kemeny"]
    refused = report["by_k"]["20"]["rules"]["kemeny"]["refused_frames"]
    assert refused > 0 and report["fallback_rule"] == "schulze" and all(row["reference_id"] != "-1" for row in decisions)
    assert "decided by the fallback rule schulze" in (out / "summary.md").read_text()
