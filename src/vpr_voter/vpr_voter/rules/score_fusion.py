"""Score-fusion rules: combine the techniques' similarity scores, not only their order.

Scores are normalised per ballot over its ranked ids; unranked candidates get 0 from that voter.
"""
from __future__ import annotations

import numpy as np

from vpr_voter.profile import Profile
from vpr_voter.rules.base import RuleScores, masked_score, safe_ratio

NORMALISATIONS = ("minmax", "zscore")


def soft(p: Profile) -> RuleScores:
    """Soft voting: each ballot's scores become a probability distribution over its ids
    (s / sum s, shifted by min s first when a score is negative; uniform when all are 0);
    the candidates' weighted probabilities are summed."""
    present = p.present
    lowest = np.where(present, p.raw_slots, np.inf).min(axis=2, keepdims=True)
    shifted = np.where(present, p.raw_slots - np.where(lowest < 0, lowest, 0.0), 0.0)
    mass = shifted.sum(axis=2, keepdims=True)
    uniform = present / np.maximum(p.lengths[..., None], 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        probs = np.where(mass > 0, shifted / mass, uniform)
    score = p.weighted_slot_sum(probs)
    return RuleScores(masked_score(p, score), safe_ratio(score.max(axis=1), p.voting_weight))


def normalised_scores(p: Profile, normalisation: str) -> tuple[np.ndarray, np.ndarray]:
    """(F, N, K) normalised scores and (F, N) the most one ballot can give a candidate."""
    if normalisation == "minmax":
        return p.norm_slots, np.ones(p.weights.shape)
    if normalisation == "zscore":
        present = p.present
        n = np.maximum(p.lengths, 1)[..., None]
        mean = p.raw_slots.sum(axis=2, keepdims=True) / n
        std = np.sqrt(np.where(present, (p.raw_slots - mean) ** 2, 0.0).sum(axis=2, keepdims=True) / n)
        with np.errstate(divide="ignore", invalid="ignore"):
            z = np.where(present & (std > 0), (p.raw_slots - mean) / std, 0.0)
        return z, np.sqrt(np.maximum(p.lengths - 1, 0))  # the z-score of the best of K is at most sqrt(K-1)
    raise ValueError(f"unknown normalisation {normalisation!r}: use one of {', '.join(NORMALISATIONS)}")


def combsum(p: Profile, normalisation: str = "minmax") -> RuleScores:
    scores, best_per_ballot = normalised_scores(p, normalisation)
    score = p.weighted_slot_sum(scores)
    maximum = (p.weights * best_per_ballot).sum(axis=1)
    return RuleScores(masked_score(p, score), safe_ratio(score.max(axis=1), maximum))


def combmnz(p: Profile, normalisation: str = "minmax") -> RuleScores:
    scores, best_per_ballot = normalised_scores(p, normalisation)
    score = p.weighted_slot_sum(scores) * p.weighted_slot_sum(p.present.astype(np.float64))
    maximum = (p.weights * best_per_ballot).sum(axis=1) * p.voting_weight
    return RuleScores(masked_score(p, score), safe_ratio(score.max(axis=1), maximum))
