"""Voting rules on textbook profiles, their properties, the two APIs' agreement, and bad input.

VPR_RULE_TEST_SCALE (default 1) scales the number of random frames, so that the same tests run
quickly as plain Python (`NUMBA_DISABLE_JIT=1`, see the Makefile's test target).
"""
from __future__ import annotations

import os

import numpy as np
import pytest

from vpr_msgs_py.errors import InvalidBallotError, VotingInputError
from vpr_voter.voting.result import NO_DECISION
from vpr_voter.voting.rules import PAPER_RULES, RULES
from vpr_voter.voting.vote import vote, vote_batch, warm_up

A, B, C, D = 10, 20, 30, 40
SCALE = float(os.environ.get("VPR_RULE_TEST_SCALE", "1"))


def scaled(n: int) -> int:
    """n random frames, scaled by VPR_RULE_TEST_SCALE (at least 2)."""
    return max(2, round(n * SCALE))


def ballots_of(*rankings):
    """Ballots with descending scores 1, 1/2, 1/3, ... (equal shapes, so 'total' ties follow the ids)."""
    return [(list(r), [1.0 / (j + 1) for j in range(len(r))]) for r in rankings]


def test_all_rules_are_registered_and_documented():
    assert PAPER_RULES == ("plurality", "borda", "condorcet", "contingent", "irv")
    for name in ("soft", "dowdall", "copeland", "schulze", "ranked_pairs", "kemeny", "bucklin", "coombs",
                 "baldwin", "nanson", "approval", "rrf", "combsum", "combmnz"):
        assert name in RULES
    for rule in RULES.values():
        assert rule.definition and rule.confidence and rule.reference
        assert rule.definition == " ".join(rule.kernel.__doc__.split())  # the kernel's docstring is the definition


def test_condorcet_cycle_has_no_condorcet_winner_and_falls_back_to_the_tie_break():
    cycle = ballots_of([A, B, C], [B, C, A], [C, A, B])
    result = vote("condorcet", cycle)
    assert len(set(np.round(result.scores, 9))) == 1  # one win each, margin sums all zero
    assert result.winner == A  # equal totals too: the lowest id
    assert result.confidence == pytest.approx(0.5)  # one win of two


def test_irv_and_contingent_disagree():
    profile = ballots_of([A], [A], [A], [A], [A], [B, C], [B, C], [B, C], [B, C],
                         [C, B], [C, B], [C, B], [D, C], [D, C])
    assert vote("contingent", profile).winner == B  # finalists A and B at once: B 7, A 5
    assert vote("irv", profile).winner == C  # D out, then B out: C gathers 9
    assert vote("plurality", profile).winner == A


def test_irv_and_condorcet_disagree_center_squeeze():
    profile = ballots_of([A, B, C], [C, B, A], [B, A, C])
    weights = [35, 33, 32]
    assert vote("condorcet", profile, weights=weights).winner == B  # beats A 65-35 and C 67-33
    assert vote("irv", profile, weights=weights).winner == A  # B squeezed out first
    assert vote("condorcet", profile, weights=weights).confidence == 1.0


def test_contingent_final_tie_goes_to_the_tie_break_order_not_the_first_round_leader():
    """20 leads the first round (2 of 5), 10 is the runner-up on the id tie-break; the final is
    2 to 2 (the ballot [30, 10] transfers, [40] is exhausted), so the lowest id, 10, wins."""
    ballots = ballots_of([20], [20], [10], [30, 10], [40])
    for result in (vote("contingent", ballots, tie_break="id"),
                   vote_batch("contingent", *padded(ballots), tie_break="id").frame(0)):
        assert result.winner == 10
        assert result.ranking.tolist()[:2] == [10, 20]
        assert result.confidence == 0.5


def padded(ballots, k=None):
    """One frame's ballots as (1, N, K) arrays, id -1 padding the short ones (K: the longest, or k)."""
    k = k or max(len(ids) for ids, _ in ballots)
    ids = np.full((1, len(ballots), k), -1)
    scores = np.zeros((1, len(ballots), k))
    for i, (b_ids, b_scores) in enumerate(ballots):
        ids[0, i, :len(b_ids)], scores[0, i, :len(b_ids)] = b_ids, b_scores
    return ids, scores


def test_plurality_and_borda_disagree():
    profile = ballots_of([A, B, C], [A, B, C], [A, B, C], [B, C, A], [B, C, A])
    assert vote("plurality", profile).winner == A
    borda = vote("borda", profile)
    assert borda.winner == B and borda.ranking.tolist() == [B, A, C]
    assert borda.scores.tolist() == [12.0, 11.0, 7.0]
    assert borda.confidence == pytest.approx(12 / 15)


def test_unanimous_first_choice_wins_every_rule():
    rng = np.random.default_rng(3)
    for _ in range(scaled(20)):
        ballots = [([A] + rng.permutation([B, C, D])[: rng.integers(0, 4)].tolist(), None) for _ in range(5)]
        ballots = [(ids, sorted(rng.random(len(ids)), reverse=True)) for ids, _ in ballots]
        for name in RULES:
            assert vote(name, ballots).winner == A, name


def test_soft_and_score_fusion_hand_computed():
    ballots = [([1, 2], [0.8, 0.2]), ([2, 3], [3.0, 1.0])]
    soft = vote("soft", ballots)  # probabilities: {1: .8, 2: .2} + {2: .75, 3: .25}
    assert soft.winner == 2 and soft.scores.tolist() == pytest.approx([0.95, 0.8, 0.25])
    combsum = vote("combsum", ballots)  # min-max: {1: 1, 2: 0} + {2: 1, 3: 0}
    assert combsum.ranking.tolist() == [1, 2, 3]  # 1 and 2 tie at 1; total ties; lowest id
    mnz = vote("combmnz", ballots)  # 2 is ranked by both: 1 * 2
    assert mnz.winner == 2 and mnz.scores[0] == 2.0
    z = vote("combsum", [([1, 2, 3], [3.0, 2.0, 1.0])], normalisation="zscore")
    assert z.scores.tolist() == pytest.approx([np.sqrt(1.5), 0.0, -np.sqrt(1.5)])
    assert vote("rrf", ballots).scores[0] == pytest.approx(1 / 62 + 1 / 61)


def test_tie_break_chain_is_configurable_and_id_alone_is_selectable():
    ballots = [([5, 3], [0.9, 0.1]), ([3, 5], [0.5, 0.4])]  # plurality tie between 3 and 5
    # total min-max: 5 gets 1 + 0 = 1, 3 gets 0 + 1 = 1 -> still tied -> lowest id
    assert vote("plurality", ballots).winner == 3
    skewed = [([5, 3], [0.9, 0.1]), ([3, 5, 7], [0.5, 0.4, 0.0])]  # 5: 1 + 0.8, 3: 0 + 1
    assert vote("plurality", skewed).winner == 5
    assert vote("plurality", skewed, tie_break="id").winner == 3
    assert vote("plurality", skewed, tie_break="score,total,id").winner == 5
    with pytest.raises(ValueError, match="invalid tie_break"):
        vote("plurality", skewed, tie_break="random")


def random_batch(rng, frames, voters, k, pool):
    ids = np.full((frames, voters, k), -1)
    scores = np.zeros((frames, voters, k))
    for f in range(frames):
        for i in range(voters):
            length = int(rng.integers(0, k + 1)) if rng.random() < 0.3 else k
            ids[f, i, :length] = rng.permutation(pool)[:length]
            scores[f, i, :length] = np.sort(rng.normal(size=length))[::-1]
    return ids, scores


@pytest.mark.parametrize("rule", ["plurality", "borda", "irv"])
@pytest.mark.parametrize("k", [5, 12])  # ~40 candidates a frame, and ~90 (beyond the insertion sort's 64)
def test_rankings_order_every_candidate_by_score_then_the_tie_break_chain(rule, k):
    """The ranking, computed here from the rule's scores: score descending, then (for "total,id") the
    weighted sum of the ballots' min-max normalised scores descending, then the lowest id."""
    rng = np.random.default_rng(k)
    weights = np.array([1.0, 2.0, 0.5, 1.0, 1.5, 1.0, 1.0, 0.7])
    ids, scores = random_batch(rng, scaled(40), 8, k, 120)
    scores = np.round(scores, 1)  # equal scores within a ballot, so that totals tie too
    for tie_break in ("total,id", "id"):
        batch = vote_batch(rule, ids, scores, weights=weights, tie_break=tie_break)
        for f in range(len(ids)):
            total = {}
            for i in range(8):
                n = int((ids[f, i] >= 0).sum())
                if n:
                    lo, hi = scores[f, i, :n].min(), scores[f, i, :n].max()
                    for j in range(n):
                        norm = (scores[f, i, j] - lo) / (hi - lo) if hi > lo else 1.0
                        total[int(ids[f, i, j])] = total.get(int(ids[f, i, j]), 0.0) + weights[i] * norm
            result = batch.frame(f)
            assert sorted(result.ranking.tolist()) == sorted(total)
            score = dict(zip(result.ranking.tolist(), result.scores.tolist()))
            tie = (lambda c: -round(total[c], 9)) if tie_break == "total,id" else (lambda c: 0.0)
            expected = sorted(total, key=lambda c: (-score[c], tie(c), c))
            assert result.ranking.tolist() == expected


@pytest.mark.parametrize("rule", list(RULES))
def test_batch_equals_single_frame(rule):
    rng = np.random.default_rng(sum(map(ord, rule)))
    pool = 7 if rule == "kemeny" else 40
    for voters, k in [(1, 3), (3, 5), (8, 4)]:
        ids, scores = random_batch(rng, scaled(60), voters, k, pool)
        weights = rng.uniform(0.2, 2.0, size=voters) if voters != 3 else rng.integers(0, 3, size=voters)
        tie_break = "id" if voters == 8 else "total,id"
        batch = vote_batch(rule, ids, scores, weights=weights, tie_break=tie_break)
        for f in range(len(ids)):
            ballots = [(ids[f, i][ids[f, i] >= 0], scores[f, i][ids[f, i] >= 0]) for i in range(voters)]
            single = vote(rule, ballots, weights=weights, tie_break=tie_break)
            framed = batch.frame(f)
            assert single.winner == framed.winner
            assert single.confidence == framed.confidence
            assert single.ranking.tolist() == framed.ranking.tolist()
            assert np.array_equal(single.scores, framed.scores)


@pytest.mark.parametrize("rule", list(RULES))
def test_batch_equals_single_frame_on_full_ballots(rule):
    """Every voter ranks K ids (the live voter's usual frame), unit and real weights."""
    rng = np.random.default_rng(17 + len(rule))
    pool = 7 if rule == "kemeny" else 30
    for weights in (None, rng.uniform(0.5, 2.0, size=6)):
        ids = np.stack([np.stack([rng.permutation(pool)[:4] for _ in range(6)]) for _ in range(scaled(40))])
        scores = np.sort(rng.normal(size=ids.shape), axis=2)[:, :, ::-1]
        batch = vote_batch(rule, ids, scores, weights=weights)
        for f in range(len(ids)):
            single = vote(rule, [(ids[f, i], scores[f, i]) for i in range(6)], weights=weights)
            framed = batch.frame(f)
            assert (single.winner, single.confidence) == (framed.winner, framed.confidence)
            assert single.ranking.tolist() == framed.ranking.tolist()
            assert np.array_equal(single.scores, framed.scores)


FULL_BALLOT_WEIGHTS = {
    "unit": None,
    "whole, int8 margins": [3, 1, 2, 1, 4, 2, 1, 1],
    "whole, int16 margins": [40, 30, 20, 10, 5, 3, 1, 1],  # 2 W > 127
    "whole, wider than int16": [9000, 9000, 1, 2, 3, 4, 5, 6],
    "real": [0.7, 1.3, 0.25, 2.0, 1.0, 0.9, 1.1, 0.6],
}


@pytest.mark.parametrize("weights", FULL_BALLOT_WEIGHTS.values(), ids=FULL_BALLOT_WEIGHTS.keys())
@pytest.mark.parametrize("rule", PAPER_RULES)
def test_single_frame_equals_batch_across_weights_and_shapes(rule, weights):
    """The paper's rules on full ballots at the benchmark's shape (8 voters, K = 10 of 111 ids), at
    small pools (many ties) and with ids in the millions (relabelled by sorting, not by a table),
    scores best first or not, whole weights of every size and real ones."""
    rng = np.random.default_rng(len(rule) + (0 if weights is None else int(sum(weights))))
    for k, pool, descending, tie_break in [(10, 111, True, "total,id"), (5, 12, False, "total,id"),
                                           (3, 6, True, "id"), (1, 4, False, "total,id"), (2, 3, True, "total,id"),
                                           (4, 30, True, "total,id")]:
        ids = np.stack([np.stack([rng.permutation(pool)[:k] for _ in range(8)]) for _ in range(scaled(25))])
        if pool == 30:
            ids = ids * 100_003 + 7  # a large map's ids: beyond a lookup table's range
        scores = rng.normal(size=ids.shape)
        if descending:
            scores = np.sort(scores, axis=2)[:, :, ::-1]
        batch = vote_batch(rule, ids, scores, weights=weights, tie_break=tie_break)
        for f in range(len(ids)):
            single = vote(rule, [(ids[f, i], scores[f, i]) for i in range(8)], weights=weights, tie_break=tie_break)
            framed = batch.frame(f)
            assert (single.winner, single.confidence) == (framed.winner, framed.confidence), (k, pool, f)
            assert single.ranking.tolist() == framed.ranking.tolist(), (k, pool, f)
            assert np.array_equal(single.scores, framed.scores), (k, pool, f)


@pytest.mark.parametrize("rule", list(RULES))
def test_integer_weights_equal_repeated_ballots(rule):
    rng = np.random.default_rng(5 + len(rule))
    for _ in range(scaled(100)):
        voters = int(rng.integers(1, 5))
        ballots = []
        for _ in range(voters):
            length = int(rng.integers(1, 4))
            ballots.append((rng.permutation(6)[:length], np.sort(rng.random(length))[::-1]))
        weights = rng.integers(0, 4, size=voters)
        if weights.sum() == 0:
            weights[0] = 1
        repeated = [b for b, w in zip(ballots, weights) for _ in range(w)]
        weighted = vote(rule, ballots, weights=weights)
        plain = vote(rule, repeated)
        assert weighted.winner == plain.winner
        assert weighted.ranking.tolist() == plain.ranking.tolist()
        assert weighted.confidence == pytest.approx(plain.confidence)


@pytest.mark.parametrize("rule", list(RULES))
def test_confidence_lies_in_unit_interval(rule):
    rng = np.random.default_rng(99)
    ids, scores = random_batch(rng, scaled(200), 5, 4, 7 if rule == "kemeny" else 30)
    result = vote_batch(rule, ids, scores)
    assert ((result.confidence >= 0) & (result.confidence <= 1)).all()
    assert (result.winners >= 0).all() == (ids >= 0).any(axis=(1, 2)).all()


def test_ids_may_be_python_or_numpy_integers_but_not_floats():
    assert vote("borda", [([np.int64(3), 1], [0.5, 0.4])]).winner == 3
    with pytest.raises(ValueError, match="ids must be integers"):
        vote("borda", [([3.0, 1.0], [0.5, 0.4])])


def test_no_ranked_id_means_no_decision():
    result = vote("borda", [([], []), ([], [])])
    assert result.winner == -1 and result.confidence == 0.0 and len(result.ranking) == 0


@pytest.mark.parametrize(
    "call, words",
    [
        (lambda: vote("borda", []), "no ballots"),
        (lambda: vote("borda", [([1, 2], [0.5])]), "2 ids but 1 scores"),
        (lambda: vote("borda", [([1, 1], [0.5, 0.4])]), "duplicate ids"),
        (lambda: vote("borda", [([1, -2], [0.5, 0.4])]), "negative reference ids"),
        (lambda: vote("borda", [([1, 2], [0.5, float("nan")])]), "NaN or infinite"),
        (lambda: vote("borda", [([1, 2], [0.5, float("inf")])]), "NaN or infinite"),
        (lambda: vote("borda", [([1, 2], [0.5, 0.4])], weights=[-1.0]), "non-negative"),
        (lambda: vote("borda", [([1, 2], [0.5, 0.4])], weights=[float("nan")]), "NaN"),
        (lambda: vote("borda", [([1, 2], [0.5, 0.4])], weights=[1.0, 2.0]), "2 weights for 1 voters"),
        (lambda: vote("instant_borda", [([1, 2], [0.5, 0.4])]), "valid rules: plurality, borda"),
        (lambda: vote("approval", [([1, 2], [0.5, 0.4])], k=0), "k >= 1"),
        (lambda: vote("combsum", [([1, 2], [0.5, 0.4])], normalisation="rank"), "minmax, zscore"),
        (lambda: vote("borda", [([1, 2], [0.5, 0.4])], k=3), "no option"),
        (lambda: vote_batch("borda", np.array([[[1, -1, 2]]]), np.zeros((1, 1, 3))), "pads the end"),
    ],
)
def test_bad_input_gets_a_value_error_naming_the_problem(call, words):
    with pytest.raises(ValueError) as caught:
        call()
    assert words in str(caught.value)


@pytest.mark.parametrize("rule", PAPER_RULES)
@pytest.mark.parametrize("ballots, words", [
    ([([1, 2, 3], [3.0, 2.0, 1.0]), ([4, 5, 4], [3.0, 2.0, 1.0])], "duplicate ids"),
    ([([1, 2, 3], [3.0, 2.0, 1.0]), ([4, -5, 6], [3.0, 2.0, 1.0])], "negative reference ids"),
    ([([1, 2, 10**9], [3.0, 2.0, 1.0]), ([4, -5, 6], [3.0, 2.0, 1.0])], "negative reference ids"),
    ([([1, 2, 10**9], [3.0, 2.0, 1.0]), ([4, 10**9, 4], [3.0, 2.0, 1.0])], "duplicate ids"),
    ([([1, 2, 3], [3.0, 2.0, 1.0]), ([4, 5, 6], [3.0, float("-inf"), 1.0])], "NaN or infinite"),
    ([([1, 2, 3], [3.0, 2.0, 1.0]), ([4.0, 5.0, 6.0], [3.0, 2.0, 1.0])], "must be integers"),
])
def test_full_ballots_with_a_problem_get_the_same_errors(rule, ballots, words):
    """Full ballots (converted in one step) and short ones get the same checks, naming the voter."""
    with pytest.raises(VotingInputError, match=words) as caught:
        vote(rule, ballots)
    assert "voter 1" in str(caught.value)
    short = [ballots[0], (ballots[1][0][:2], ballots[1][1][:2])] if words != "duplicate ids" else ballots
    with pytest.raises(VotingInputError, match=words):
        vote(rule, short + [([7], [1.0])])


def big_cycle_ballots():
    """9 voters ranking 12 of 30 ids at random: a majority cycle of more than 10 candidates."""
    rng = np.random.default_rng(0)
    return [(rng.permutation(30)[:12], np.linspace(1, 0, 12)) for _ in range(9)]


def test_kemeny_refuses_beyond_its_bound_without_raising():
    result = vote("kemeny", big_cycle_ballots())
    assert (result.winner, result.confidence, len(result.ranking)) == (NO_DECISION, 0.0, 0)
    assert result.refused_rule == "kemeny" and result.rule == "kemeny"
    assert "more than 10 candidates in one majority cycle" in RULES["kemeny"].refuses
    assert vote("schulze", big_cycle_ballots()).refused_rule == ""


def test_a_refused_frame_is_decided_by_the_fallback_rule():
    ballots = big_cycle_ballots()
    decided = vote("kemeny", ballots, fallback_rule="schulze")
    schulze = vote("schulze", ballots)
    assert (decided.rule, decided.refused_rule) == ("schulze", "kemeny")
    assert (decided.winner, decided.confidence, decided.ranking.tolist()) == \
        (schulze.winner, schulze.confidence, schulze.ranking.tolist())
    small = ballots_of([A, B, C], [B, C, A], [C, A, B])
    assert vote("kemeny", small, fallback_rule="schulze").rule == "kemeny"  # not refused: no fallback


def test_batch_refusals_are_flagged_and_decided_by_the_fallback_rule():
    big = big_cycle_ballots()
    small = ballots_of([A, B, C], [B, C, A], [C, A, B], [A, B], [A], [C], [B], [A, C], [B])
    ids, scores = padded(big)
    ids = np.concatenate([ids, padded(small, 12)[0], ids])
    scores = np.concatenate([scores, padded(small, 12)[1], scores])
    alone = vote_batch("kemeny", ids, scores)
    assert alone.refused.tolist() == [True, False, True]
    assert alone.winners.tolist()[::2] == [NO_DECISION, NO_DECISION] and alone.confidence[0] == 0.0
    assert (alone.ranking[0] == NO_DECISION).all() and len(alone.frame(0).ranking) == 0
    assert alone.frame(1).winner == vote("kemeny", small).winner
    both = vote_batch("kemeny", ids, scores, fallback_rule="schulze")
    schulze = vote("schulze", big)
    assert both.refused.tolist() == [True, False, True]
    for f in (0, 2):
        assert (both.frame(f).rule, both.frame(f).refused_rule) == ("schulze", "kemeny")
        assert both.frame(f).ranking.tolist() == schulze.ranking.tolist()
    assert (both.frame(1).rule, both.frame(1).refused_rule) == ("kemeny", "")
    assert both.frame(1).ranking.tolist() == alone.frame(1).ranking.tolist()


def prepared_frames(rng):
    """(weights, ids, f, lengths, Frame, candidate ids) of random 5-voter frames of up to 4 ids from 9,
    for whole weights (one of them 0) and real ones."""
    from vpr_voter.voting.profile import prepare_frame

    for weights in ([2.0, 0.0, 1.0, 3.0, 1.0], [0.3, 1.7, 0.9, 1.0, 0.25]):
        ids, scores = random_batch(rng, scaled(30), 5, 4, 9)
        for f in range(len(ids)):
            lengths = (ids[f] >= 0).sum(axis=1)
            frame, candidates = prepare_frame(ids[f], scores[f], lengths, np.array(weights), 1)
            yield weights, ids, f, lengths, frame, candidates


def test_margins_equal_their_definition():
    """M[a, b] = N[a, b] - N[b, a], N[a, b] the weight of the voters ranking a above b (ranked
    above unranked), counted here voter by voter, for whole and real weights."""
    from vpr_voter.voting.rules.counting import margins

    for weights, ids, f, lengths, frame, candidates in prepared_frames(np.random.default_rng(23)):
        m = margins(frame)
        for a in range(len(candidates)):
            for b in range(len(candidates)):
                n_ab = n_ba = 0.0
                for i, w in enumerate(weights):
                    ballot = ids[f, i, :lengths[i]].tolist() if w > 0 else []
                    place = {c: j for j, c in enumerate(ballot)}
                    pa, pb = place.get(candidates[a], 99), place.get(candidates[b], 99)
                    n_ab += w * (pa < pb)
                    n_ba += w * (pb < pa)
                assert m[a, b] == pytest.approx(n_ab - n_ba, abs=1e-9)


def test_coombs_last_places_equal_their_definition():
    """Coombs' last places among the standing candidates S, counted here ballot by ballot as the
    rule defines them: a ballot ranking every standing candidate gives its weight to its lowest;
    one ranking k of them, 0 < k < |S|, splits its weight evenly among the |S| - k it leaves
    unranked; one ranking none gives nothing."""
    from vpr_voter.voting.rules.runoff import _last_places

    rng = np.random.default_rng(29)
    for weights, ids, f, lengths, frame, candidates in prepared_frames(rng):
        for _ in range(3):
            active = rng.random(frame.candidates) < 0.6
            if active.sum() < 2:  # coombs counts last places while two or more stand
                continue
            standing = np.flatnonzero(active)
            last = np.full(frame.candidates, np.nan)
            _last_places(frame, active, standing, last)
            expected = np.zeros(frame.candidates)
            for i, w in enumerate(weights):
                ranked = [frame.labels[i, j] for j in range(frame.lengths[i]) if active[frame.labels[i, j]]]
                if len(ranked) == len(standing) and ranked:
                    expected[ranked[-1]] += w
                elif ranked:
                    for c in standing:
                        if c not in ranked:
                            expected[c] += w / (len(standing) - len(ranked))
            assert last[standing] == pytest.approx(expected[standing], abs=1e-9)
            assert not last[~active].any()


@pytest.mark.parametrize("rule", ["plurality", "condorcet", "irv", "kemeny"])
def test_parallel_batch_equals_the_serial_batch(rule):
    rng = np.random.default_rng(41)
    ids, scores = random_batch(rng, scaled(200), 6, 4, 7 if rule == "kemeny" else 25)
    weights = rng.uniform(0.5, 2.0, size=(len(ids), 6))  # per-frame weights
    serial = vote_batch(rule, ids, scores, weights=weights, parallel=False)
    parallel = vote_batch(rule, ids, scores, weights=weights)
    for name in ("winners", "confidence", "ranking", "refused"):
        assert np.array_equal(getattr(serial, name), getattr(parallel, name)), name
    assert np.array_equal(serial.scores, parallel.scores, equal_nan=True)


def test_irv_eliminates_one_at_a_time_or_all_tied_for_fewest():
    """A 3, B 3, C 2, D 2 first preferences; C's and D's ballots rank B then A and A then B.
    One at a time, the tie-break order (lowest id) puts D out first: its 2 go to A (5), then C's
    2 go to B (5), and the tie of A and B goes to A. Together, C and D go out at once: A 5, B 5,
    and with all standing tied both win (the tie-break still ranks A first)."""
    ballots = ballots_of([A], [A], [A], [B], [B], [B], [C, B], [C, B], [D, A], [D, A])
    one = vote("irv", ballots, tie_break="id")
    both = vote("irv", ballots, tie_break="id", elimination="simultaneous")
    assert one.winner == A and one.ranking.tolist()[:2] == [A, B]
    assert both.winner == A and both.scores[0] == both.scores[1]  # A and B tied at the top
    assert both.confidence == 0.5 and one.confidence == 1.0  # A's share of the last round: 5 of 10, 7 of 7
    assert one.scores[0] > one.scores[1]  # one at a time: B was eliminated in the last round
    with pytest.raises(VotingInputError, match="one, simultaneous"):
        vote("irv", ballots, elimination="all")


def test_errors_name_the_voter_and_share_one_exception_type():
    assert InvalidBallotError is VotingInputError and issubclass(VotingInputError, ValueError)
    with pytest.raises(VotingInputError, match="ballot of voter 2 lists reference id"):
        vote("borda", [([1], [0.5]), ([2], [0.4]), ([3, 3], [0.2, 0.1])])
    ids = np.array([[[1, 2], [3, 4]], [[1, 2], [5, 5]]])
    with pytest.raises(VotingInputError, match="ballot of voter 1 in frame 1 lists reference id"):
        vote_batch("borda", ids, np.ones(ids.shape))
    with pytest.raises(VotingInputError, match="unknown voting rule 'nope'"):
        vote("plurality", [([1], [0.5])], fallback_rule="nope")


def test_warm_up_compiles_both_apis_and_times_each_rule():
    seconds = warm_up(["borda", "irv"])
    assert list(seconds) == ["borda", "irv"] and all(s >= 0 for s in seconds.values())
    with pytest.raises(VotingInputError, match="valid rules"):
        warm_up(["no-such-rule"])


@pytest.mark.skipif(os.environ.get("NUMBA_DISABLE_JIT") == "1", reason="with NUMBA_DISABLE_JIT=1 nothing is compiled")
def test_warm_up_for_the_live_voter_leaves_the_parallel_loop_out():
    """In a fresh process: warm_up(parallel=False) prepares the serial loop only (the live voter's),
    the default both loops."""
    import subprocess
    import sys

    code = ("import sys; from vpr_voter.voting import vote; vote.warm_up(['borda'], parallel=sys.argv[1] == 'both'); "
            "loops = vote._loops['borda']; print(len(loops.serial.signatures), len(loops.parallel.signatures))")
    for loops, expected in (("serial", "1 0"), ("both", "1 1")):
        done = subprocess.run([sys.executable, "-c", code, loops], capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr
        assert done.stdout.split("\n")[-2] == expected, (loops, done.stdout)
