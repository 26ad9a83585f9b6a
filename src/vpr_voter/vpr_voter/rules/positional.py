"""Positional rules: each ballot gives points by position. Plurality, Borda, Dowdall, approval,
reciprocal rank fusion, and Bucklin (positions widened until a majority).

Position j counts from 0 (best); K_i is voter i's ballot length; w_i its weight; W the total
weight of the non-empty ballots.
"""
from __future__ import annotations

import numpy as np

from vpr_voter.profile import Profile
from vpr_voter.rules.base import RuleScores, best, masked_score, pick, rounded, safe_ratio


def points(p: Profile, per_position: np.ndarray) -> np.ndarray:
    """(F, C) weighted sum of per-position points (F, N, K)."""
    return p.weighted_slot_sum(per_position)


def plurality(p: Profile) -> RuleScores:
    score = points(p, (p.positions == 0).astype(np.float64))
    return RuleScores(masked_score(p, score), safe_ratio(score.max(axis=1), p.voting_weight))


def borda(p: Profile) -> RuleScores:
    score = points(p, (p.lengths[..., None] - p.positions).astype(np.float64))
    maximum = (p.weights * p.lengths).sum(axis=1)
    return RuleScores(masked_score(p, score), safe_ratio(score.max(axis=1), maximum))


def dowdall(p: Profile) -> RuleScores:
    score = points(p, 1.0 / (p.positions + 1.0))
    return RuleScores(masked_score(p, score), safe_ratio(score.max(axis=1), p.voting_weight))


def approval(p: Profile, k: int = 3) -> RuleScores:
    if k < 1:
        raise ValueError(f"approval needs k >= 1 (each voter approves its top k), got k={k}")
    score = points(p, (p.positions < k).astype(np.float64))
    return RuleScores(masked_score(p, score), safe_ratio(score.max(axis=1), p.voting_weight))


def rrf(p: Profile, k: float = 60.0) -> RuleScores:
    if k < 0:
        raise ValueError(f"rrf needs k >= 0, got k={k}")
    score = points(p, 1.0 / (k + p.positions + 1.0))
    return RuleScores(masked_score(p, score), safe_ratio(score.max(axis=1), p.voting_weight / (k + 1.0)))


def bucklin(p: Profile) -> RuleScores:
    """Widen the counted positions d = 1, 2, ... until some candidate is ranked within the top d
    by more than half of W; the most such support wins (at the longest ballot's depth if none)."""
    majority = rounded(p.voting_weight / 2)
    depth_max = max(int(p.lengths.max()), 1)
    score = np.zeros(p.valid.shape)
    decided = np.zeros(p.frames, bool)
    support = np.zeros(p.valid.shape)
    for depth in range(1, depth_max + 1):
        support = support + points(p, (p.positions == depth - 1).astype(np.float64))
        now = ~decided & ((rounded(support).max(axis=1) > majority) | (depth == depth_max))
        score[now] = support[now]
        decided |= now
    winner = best(p, score)
    return RuleScores(masked_score(p, score), safe_ratio(pick(score, winner), p.voting_weight))
