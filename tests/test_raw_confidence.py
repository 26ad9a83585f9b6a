"""The confidence a decision is published with when no calibration applies: the rule's, or one ballot's
margin where one ballot decided the frame; the live voter and the evaluator alike."""
from __future__ import annotations

import csv

import numpy as np
import pytest

from helpers.ballot_bags import write_ballots
from vpr_msgs_py.ballot import BallotData
from vpr_voter.evaluation.cli import main as evaluate_main
from vpr_voter.stages.raw_confidence import ballot_margin, published_confidence
from vpr_voter.node.synchroniser import SyncConfig
from vpr_voter.node.core import VoterCore, VotingSettings


def test_a_frame_decided_by_one_ballot_gets_its_margin_and_the_others_the_rules_confidence():
    ids = np.array([[[3, 1, 2], [4, 5, -1]],     # two ballots: the rule's confidence
                    [[3, 1, 2], [-1, -1, -1]],   # one ballot (the other abstained): its margin
                    [[-1, -1, -1], [-1, -1, -1]]])  # no decision
    scores = np.array([[[0.9, 0.8, 0.5], [0.7, 0.6, 0.0]], [[0.9, 0.8, 0.5], [0, 0, 0]], [[0, 0, 0], [0, 0, 0]]])
    out = published_confidence(np.array([0.5, 1.0, 0.0]), np.array([3, 3, -1]), ids, scores)
    assert out == pytest.approx([0.5, ballot_margin([0.9, 0.8, 0.5]), 0.0]) and out[1] == pytest.approx(0.25)
    weighted = published_confidence(np.array([0.5, 1.0, 0.0]), np.array([3, 3, -1]), ids, scores, np.array([1.0, 0.0]))
    assert weighted[0] == pytest.approx(0.25)  # a voter of weight 0 casts no vote: one ballot decided frame 0


@pytest.mark.parametrize("rule", ["plurality", "borda", "condorcet"])
def test_the_evaluator_publishes_the_confidence_the_live_voter_publishes(tmp_path, rule):
    """Before: a frame one technique decided (the other abstaining) got the margin live but the rule's 1.0
    offline, so live and offline confidences differed."""
    frames = 12
    ids_of = lambda q, t: [] if (t == "b" and q % 3 == 0) else [q % 5, (q + 1) % 5, (q + 3) % 5]  # noqa: E731
    scores_of = lambda q, t: [] if (t == "b" and q % 3 == 0) else [1.0, 0.9 - 0.05 * (q % 4), 0.2]  # noqa: E731
    bag = write_ballots(tmp_path / "ballots", frames, ids_of=ids_of, scores_of=scores_of)
    out = tmp_path / "report"
    assert evaluate_main([str(bag), "--rules", rule, "--top-k", "3", "--out", str(out), "--quiet"]) == 0
    offline = {int(row["frame"]): float(row["confidence"]) for row in csv.DictReader(open(out / "decisions.csv"))
               if row["rule"] == rule}
    core = VoterCore(SyncConfig(voters=("a", "b"), reference_set="test/ref"), VotingSettings(rule=rule, ranking_size=0))
    live = {}
    for q in range(frames):
        outcomes = []
        for technique in ("a", "b"):
            outcomes += core.add(BallotData(1_600_000_000_000_000_000 + q * 100_000_000, technique, "test/ref",
                                            np.array(ids_of(q, technique), np.int64),
                                            np.array(scores_of(q, technique), np.float64)), float(q))
        live.update({q: o.confidence for o in outcomes})
    assert set(live) == set(offline) == set(range(frames))
    assert [live[q] for q in range(frames)] == pytest.approx([offline[q] for q in range(frames)], abs=1e-6)
    assert any(live[q] < 1.0 for q in range(0, frames, 3))  # the frames one ballot decided are not certain
