"""Our winners agree with pref_voting (an independent, well-tested implementation).

For every rule pref_voting implements: on 2,000 random profiles our winner is one of pref_voting's
winners, and equals it when pref_voting returns a single winner. Profiles have truncated ballots
(length 1..K over a pool of up to 7 candidates, so ties are frequent), 1..7 voters, K from 1 to 5,
and integer weights (pref_voting's counts).

How each rule is matched, and why:
- pref_voting's truncated-ballot machinery (ProfileWithTies with extended strict preference: ranked
  beats unranked, two unranked tie) for plurality, the pairwise rules and Bucklin.
- Borda, Dowdall, approval and RRF through `borda_for_profile_with_ties` given a scoring function
  configured to our definition (place j of a K_i-long ballot scores K_i - j, 1/(j+1), [j < k],
  1/(60 + j + 1)).
- IRV on truncated ballots: pref_voting's version eliminates all candidates tied for fewest first
  preferences at once, ours one at a time by the tie-break; the two agree exactly when no such tie
  among candidates holding first preferences occurs, so truncated profiles with such a tie are left
  out of that comparison (ties at zero are equivalent). IRV is also compared on complete ballots with
  `instant_runoff_put` (parallel-universe tie-breaking: the winners under some tie-break order), where
  ours, one fixed order, must be among them. Our `elimination="simultaneous"` is pref_voting's
  version: on every truncated profile the candidates tied at the top of our ranking are exactly
  pref_voting's winners.
- Ranked pairs: pref_voting's PUT version enumerates every order of equal-margin pairs, which is
  exponential on profiles with many ties; ours resolves them with the tie-break order exactly as
  `ranked_pairs_tb` does with its default order (ascending ids), so with tie_break="id" the two must
  return the same winner on every profile.
- Contingent, Coombs, Baldwin and Nanson exist in pref_voting for complete (linear) ballots only, so
  they are compared on complete ballots: with the PUT variants where pref_voting has them (our
  one-at-a-time elimination with a fixed tie-break order is one of the universes), Nanson with
  `strict_nanson`.
"""
from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

pref_voting = pytest.importorskip("pref_voting")
from pref_voting.c1_methods import copeland  # noqa: E402
from pref_voting.iterative_methods import (baldwin_put, coombs_put, instant_runoff_for_truncated_linear_orders,  # noqa: E402
                                           instant_runoff_put, plurality_with_runoff_put, strict_nanson)
from pref_voting.margin_based_methods import beat_path, ranked_pairs_tb  # noqa: E402
from pref_voting.other_methods import bucklin_for_truncated_linear_orders, kemeny_young  # noqa: E402
from pref_voting.profiles import Profile  # noqa: E402
from pref_voting.profiles_with_ties import ProfileWithTies  # noqa: E402
from pref_voting.scoring_methods import borda_for_profile_with_ties  # noqa: E402

from vpr_voter.voting.vote import vote  # noqa: E402

PROFILES = int(__import__("os").environ.get("VPR_PROFILES", 2000))


def random_profile(rng: np.random.Generator, complete: bool):
    pool = int(rng.integers(2, 8))
    voters = int(rng.integers(1, 8))
    k = pool if complete else int(rng.integers(1, min(pool, 5) + 1))
    ballots = []
    for _ in range(voters):
        length = k if complete else int(rng.integers(1, k + 1))
        ids = rng.permutation(pool)[:length]
        scores = np.sort(rng.random(length))[::-1]
        ballots.append((ids, scores))
    weights = rng.integers(1, 4, size=voters) if rng.random() < 0.5 else np.ones(voters, int)
    return ballots, weights


def as_pref_voting(ballots, weights, complete: bool):
    candidates = sorted({int(c) for ids, _ in ballots for c in ids})
    if complete:
        return Profile([[int(c) for c in ids] for ids, _ in ballots], rcounts=[int(w) for w in weights])
    prof = ProfileWithTies([{int(c): j + 1 for j, c in enumerate(ids)} for ids, _ in ballots],
                           rcounts=[int(w) for w in weights], candidates=candidates)
    prof.use_extended_strict_preference()
    return prof


def scoring(points):
    """A pref_voting score function: points(j, K_i) for place j (from 0) of a K_i-long ballot."""
    def scores(profile):
        out = {c: Fraction(0) for c in profile.candidates}  # exact: equal totals must tie
        for ranking, count in zip(*profile.rankings_counts):
            length = len(ranking.rmap)
            for cand, place in ranking.rmap.items():
                out[cand] += count * points(place - 1, length)
        return out
    return scores


def plurality_winners(prof):
    scores = prof.plurality_scores()
    top = max(scores.values())
    return sorted(c for c, s in scores.items() if s == top)


def irv_has_positive_tie(prof) -> bool:
    """Whether pref_voting's simultaneous elimination ever removes two candidates holding first preferences."""
    remaining = list(prof.candidates)
    while True:
        reduced = prof.remove_candidates([c for c in prof.candidates if c not in remaining])
        reduced.remove_empty_rankings()
        scores = reduced.plurality_scores()
        if not scores or max(scores.values()) >= reduced.strict_maj_size():
            return False
        low = min(scores.values())
        removed = [c for c, s in scores.items() if s == low]
        if len(removed) == len(scores):
            return False
        if low > 0 and len(removed) > 1:
            return True
        remaining = [c for c in remaining if c not in removed]


TRUNCATED = {
    "plurality": plurality_winners,
    "borda": lambda prof: borda_for_profile_with_ties(prof, borda_scores=scoring(lambda j, k: k - j)),
    "dowdall": lambda prof: borda_for_profile_with_ties(prof, borda_scores=scoring(lambda j, k: Fraction(1, j + 1))),
    "approval": lambda prof: borda_for_profile_with_ties(prof, borda_scores=scoring(lambda j, k: int(j < 3))),
    "rrf": lambda prof: borda_for_profile_with_ties(prof, borda_scores=scoring(lambda j, k: Fraction(1, 60 + j + 1))),
    "copeland": copeland,
    "condorcet": copeland,  # our Condorcet falls back to Copeland (ties by margin sum): a Copeland winner
    "schulze": beat_path,
    "ranked_pairs": ranked_pairs_tb,  # resolute; with tie_break="id" its default order is ours (see below)
    "kemeny": kemeny_young,
    "bucklin": bucklin_for_truncated_linear_orders,
    "irv": instant_runoff_for_truncated_linear_orders,
}
COMPLETE = {
    "irv": instant_runoff_put,
    "contingent": plurality_with_runoff_put,
    "coombs": coombs_put,
    "baldwin": baldwin_put,
    "nanson": strict_nanson,
}


def compare(rule, reference, complete, seed):
    rng = np.random.default_rng(seed)
    compared = single = 0
    for _ in range(3 * PROFILES):
        if compared == PROFILES:
            break
        ballots, weights = random_profile(rng, complete)
        prof = as_pref_voting(ballots, weights, complete)
        if rule == "irv" and not complete and irv_has_positive_tie(prof):
            continue
        theirs = sorted(int(c) for c in reference(prof))
        ours = vote(rule, ballots, weights=weights, tie_break="id" if rule == "ranked_pairs" else None).winner
        assert ours in theirs, f"{rule}: ours {ours} not in pref_voting's {theirs} for {ballots} weights {weights}"
        compared += 1
        single += len(theirs) == 1
    return compared, single


@pytest.mark.parametrize("rule", sorted(TRUNCATED))
def test_truncated_ballots_agree_with_pref_voting(rule):
    compared, single = compare(rule, TRUNCATED[rule], complete=False, seed=sum(map(ord, rule)))
    assert compared == PROFILES
    assert single > compared // 4  # equality was checked on a good share of unique outcomes


@pytest.mark.parametrize("rule", sorted(COMPLETE))
def test_complete_ballots_agree_with_pref_voting(rule):
    compared, single = compare(rule, COMPLETE[rule], complete=True, seed=7 + len(rule))
    assert compared == PROFILES and single > PROFILES // 4


def test_condorcet_winner_is_chosen_whenever_it_exists():
    rng = np.random.default_rng(11)
    found = 0
    for _ in range(PROFILES):
        ballots, weights = random_profile(rng, complete=False)
        winner = as_pref_voting(ballots, weights, complete=False).condorcet_winner()
        if winner is not None:
            found += 1
            assert vote("condorcet", ballots, weights=weights).winner == winner
    assert found > PROFILES // 3


def test_simultaneous_irv_has_exactly_pref_voting_winners():
    rng = np.random.default_rng(99)
    several = 0
    for _ in range(PROFILES):
        ballots, weights = random_profile(rng, complete=False)
        theirs = sorted(int(c) for c in instant_runoff_for_truncated_linear_orders(as_pref_voting(ballots, weights, False)))
        result = vote("irv", ballots, weights=weights, elimination="simultaneous")
        ours = sorted(result.ranking[result.scores == result.scores[0]].tolist())
        assert ours == theirs, f"ours {ours}, pref_voting's {theirs} for {ballots} weights {weights}"
        several += len(theirs) > 1
    assert several > PROFILES // 20  # the sets were compared on ties too
