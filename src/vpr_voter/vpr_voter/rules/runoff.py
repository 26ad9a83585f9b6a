"""Runoff rules: rounds of counting and elimination. IRV, contingent vote, Coombs, Baldwin, Nanson.

In every round each ballot counts for its highest-ranked candidate still standing (its first
preference); a ballot that ranks none of them is exhausted and drops out. A majority means more
than half of the weight of the ballots not exhausted. Ties in elimination remove the candidate
that is last in the tie-break order. Ranking scores: the round a candidate was eliminated in
(later = better); the winner and the candidates standing at the end rank above, by their final
count.
"""
from __future__ import annotations

import numpy as np

from vpr_voter.profile import Profile
from vpr_voter.rules.base import (RuleScores, active_slots, best, first_preferences, masked_score, pick,
                                  rounded, safe_ratio, worst)

_first_preferences = first_preferences


def _finish_standing(score, active, counts, continuing, round_no, frames) -> None:
    """Give the candidates still standing in `frames` scores above every eliminated one."""
    share = counts / (continuing[:, None] + 1.0)
    score[frames] = np.where(active[frames], round_no + 1.0 + share[frames], score[frames])


def _majority_rounds(p: Profile, losers, until_one: bool = False) -> RuleScores:
    """Rounds of first preferences until a candidate holds a majority (or, with `until_one`, stands
    alone); otherwise `losers(p, counts, active, open)` names the (F, C) candidates to eliminate in
    the frames still open, and they score the round number."""
    active = p.valid.copy()
    score = np.where(p.valid, 0.0, -np.inf)
    confidence = np.zeros(p.frames)
    done = ~p.valid.any(axis=1)
    round_no = 0
    while not done.all():
        round_no += 1
        counts, continuing = _first_preferences(p, active)
        lead = pick(counts, best(p, counts, active))
        won = rounded(lead) > rounded(continuing / 2)
        if until_one:
            won |= active.sum(axis=1) == 1
        won &= ~done
        _finish_standing(score, active, counts, continuing, round_no, won)
        confidence[won] = safe_ratio(lead, continuing)[won]
        done |= won
        if done.all():
            break
        remove = losers(p, counts, active, ~done)
        score[remove] = round_no
        active &= ~remove
    return RuleScores(masked_score(p, score), confidence)


def _fewest_first_preferences(p: Profile, counts: np.ndarray, active: np.ndarray, open_: np.ndarray) -> np.ndarray:
    """IRV's losers: every candidate without a first preference, or else the one with the fewest."""
    zero = active & (rounded(counts) == 0) & open_[:, None]
    fewest = worst(p, counts, active & open_[:, None])
    rows = np.flatnonzero(open_ & ~zero.any(axis=1) & (fewest >= 0))
    zero[rows, fewest[rows]] = True
    return zero


def irv(p: Profile) -> RuleScores:
    """Instant-runoff: while no candidate holds a majority, eliminate the one with the fewest first
    preferences and transfer its ballots. (Candidates with no first preference are eliminated together:
    removing them changes no count, so this equals removing them one by one.)"""
    return _majority_rounds(p, _fewest_first_preferences)


def contingent(p: Profile) -> RuleScores:
    """Contingent vote: a majority of first preferences wins; otherwise every candidate but the two
    with the most first preferences is eliminated at once, and each ballot counts for the finalist
    it ranks higher (ballots ranking neither are exhausted)."""
    counts, continuing = _first_preferences(p, p.valid)
    leader = best(p, counts)
    won = rounded(pick(counts, leader)) > rounded(continuing / 2)
    score = counts / (continuing[:, None] + 1.0)
    confidence = np.where(won, safe_ratio(pick(counts, leader), continuing), 0.0)
    finalists = np.zeros(p.valid.shape, bool)
    rows = np.arange(p.frames)
    finalists[rows[leader >= 0], leader[leader >= 0]] = True
    second = best(p, counts, p.valid & ~finalists)
    finalists[rows[second >= 0], second[second >= 0]] = True
    final_counts, final_continuing = _first_preferences(p, finalists)
    runoff = ~won & p.valid.any(axis=1)
    score[runoff] = np.where(
        finalists[runoff], 1.0 + final_counts[runoff] / (final_continuing[runoff, None] + 1.0), score[runoff]
    )
    winner = best(p, np.where(finalists, final_counts, -1.0), finalists)
    confidence[runoff] = safe_ratio(pick(final_counts, winner), final_continuing)[runoff]
    return RuleScores(masked_score(p, score), confidence)


def coombs(p: Profile) -> RuleScores:
    """Coombs: while no candidate holds a majority of first preferences, eliminate the candidate
    with the most last places. A ballot's last place among the standing candidates is its lowest-ranked
    one when it ranks them all; otherwise its weight is split evenly among those it leaves unranked.
    Exhausted ballots give no last place."""
    return _majority_rounds(p, _most_last_places_losers, until_one=True)


def _most_last_places_losers(p: Profile, counts: np.ndarray, active: np.ndarray, open_: np.ndarray) -> np.ndarray:
    """Coombs' loser in each open frame: the candidate with the most last places."""
    loser = _most_last_places(p, _last_places(p, active), active & open_[:, None])
    remove = np.zeros_like(active)
    rows = np.flatnonzero(open_ & (loser >= 0))
    remove[rows, loser[rows]] = True
    return remove


def _most_last_places(p: Profile, last: np.ndarray, among: np.ndarray) -> np.ndarray:
    """The candidate with the most last places; equal counts: the last in tie-break order."""
    s = np.where(among, rounded(last), -np.inf)
    contenders = among & (s == s.max(axis=1, keepdims=True))
    label = np.where(contenders, p.priority, -1).argmax(axis=1)
    return np.where(among.any(axis=1), label, -1)


def _last_places(p: Profile, active: np.ndarray) -> np.ndarray:
    slots = active_slots(p, active)
    ranked_active = slots.sum(axis=2)  # (F, N)
    unranked_active = active.sum(axis=1)[:, None] - ranked_active
    counted = ranked_active > 0
    # A ballot ranking every standing candidate: its last standing position.
    last = slots & (np.cumsum(slots, axis=2) == ranked_active[..., None])
    result = p.slot_sum(last * (p.weights * (counted & (unranked_active == 0)))[..., None])
    # A ballot leaving some standing candidates unranked: its weight split among those.
    share = np.where(counted & (unranked_active > 0), p.weights / np.maximum(unranked_active, 1), 0.0)
    result += np.einsum("fn,fnc->fc", share, (active[:, None, :] & ~p.ranked).astype(np.float64))
    return np.where(active, result, 0.0)


def _borda_among(p: Profile, active: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(F, C) Borda points counting only standing candidates (K' - j' for the j'-th standing id of a
    ballot ranking K' standing ids), and (F,) the most points a candidate could get."""
    slots = active_slots(p, active)
    k_active = slots.sum(axis=2, keepdims=True)
    position = np.cumsum(slots, axis=2) - 1
    points = np.where(slots, k_active - position, 0).astype(np.float64)
    return np.where(active, p.weighted_slot_sum(points), 0.0), (p.weights * k_active[..., 0]).sum(axis=1)


def _borda_elimination(p: Profile, below_mean: bool) -> RuleScores:
    active = p.valid.copy()
    score = np.where(p.valid, 0.0, -np.inf)
    confidence = (active.sum(axis=1) == 1).astype(np.float64)  # a lone candidate is certain
    done = ~p.valid.any(axis=1)
    round_no = 0
    while not done.all():
        round_no += 1
        points, maximum = _borda_among(p, active)
        standing = active.sum(axis=1)
        contested = ~done & (standing >= 2)
        leader = best(p, points, active)
        confidence[contested] = safe_ratio(pick(points, leader), maximum)[contested]
        if below_mean:
            mean = np.where(active, points, 0.0).sum(axis=1) / np.maximum(standing, 1)
            remove = active & (rounded(points) < rounded(mean)[:, None]) & contested[:, None]
        else:
            loser = worst(p, points, active & contested[:, None])
            remove = np.zeros_like(active)
            rows = np.flatnonzero(contested & (loser >= 0))
            remove[rows, loser[rows]] = True
        finished = ~done & ~remove.any(axis=1)
        _finish_standing(score, active, points, maximum, round_no, finished)
        done |= finished
        score[remove] = round_no
        active &= ~remove
    return RuleScores(masked_score(p, score), confidence)


def baldwin(p: Profile) -> RuleScores:
    """Baldwin: eliminate the candidate with the lowest Borda score among the standing candidates,
    one at a time, recounting Borda each round, until one remains."""
    return _borda_elimination(p, below_mean=False)


def nanson(p: Profile) -> RuleScores:
    """Nanson (strict): eliminate at once every candidate whose Borda score among the standing
    candidates is below their mean, until one remains or all have equal scores."""
    return _borda_elimination(p, below_mean=True)
