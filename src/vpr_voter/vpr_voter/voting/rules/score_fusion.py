"""Score-fusion rules: combine the techniques' similarity scores, not only their order.

Scores are normalised per ballot over its ranked ids; unranked candidates get 0 from that voter.
"""
from __future__ import annotations

import numpy as np

from vpr_voter.voting.compiled import kernel
from vpr_voter.voting.rules.counting import place_points, place_sums, ranking_weight, ratio
from vpr_voter.voting.rules.registry import Option, rule

NORMALISATIONS = ("minmax", "zscore")
MINMAX, ZSCORE = 0, 1


@rule("soft", confidence="winner's summed probability / W", reference="Kittler et al., PAMI 1998")
@kernel
def soft(frame, options):
    """Soft voting: each ballot's scores become a probability distribution over its ids (s / sum s,
    shifted by min s first when a score is negative; uniform when all are 0); the candidates'
    weighted probabilities are summed."""
    probs = place_points(frame)
    for i in range(len(frame.lengths)):
        n = frame.lengths[i]
        if n == 0:
            continue
        lowest = frame.raw[i, :n].min()
        shift = lowest if lowest < 0 else 0.0
        mass = 0.0
        for j in range(n):
            mass += frame.raw[i, j] - shift
        for j in range(n):
            probs[i, j] = (frame.raw[i, j] - shift) / mass if mass > 0 else 1.0 / n
    score = place_sums(frame, probs)
    return score, ratio(score.max(), frame.voting_weight), False


@kernel
def normalised_scores(frame, normalisation):
    """(N, K) normalised scores (min-max, or z-scores over the ballot's ids) and the weighted sum
    over voters of the most one ballot can give a candidate (1, or sqrt(K_i - 1) for z-scores)."""
    if normalisation == MINMAX:
        return frame.norm, frame.total_weight
    z = place_points(frame)
    most = 0.0
    for i in range(len(frame.lengths)):
        n = frame.lengths[i]
        most += frame.weights[i] * np.sqrt(max(n - 1, 0))
        if n == 0:
            continue
        mean = frame.raw[i, :n].sum() / n
        spread = 0.0
        for j in range(n):
            spread += (frame.raw[i, j] - mean) ** 2
        std = np.sqrt(spread / n)
        for j in range(n):
            z[i, j] = (frame.raw[i, j] - mean) / std if std > 0 else 0.0
    return z, most


@rule("combsum", confidence="winner's sum / the largest possible sum", reference="Fox & Shaw, TREC 1994",
      options={"normalisation": Option("minmax", choices=NORMALISATIONS)})
@kernel
def combsum(frame, options):
    """Sum of each voter's normalised scores (min-max by default, or z-score), unranked 0."""
    scores, most = normalised_scores(frame, options[0])
    score = place_sums(frame, scores)
    return score, ratio(score.max(), most), False


@rule("combmnz", confidence="winner's score / the largest possible score", reference="Fox & Shaw, TREC 1994",
      options={"normalisation": Option("minmax", choices=NORMALISATIONS)})
@kernel
def combmnz(frame, options):
    """CombSUM times the weight of the voters that rank the candidate."""
    scores, most = normalised_scores(frame, options[0])
    score = place_sums(frame, scores) * ranking_weight(frame)
    return score, ratio(score.max(), most * frame.voting_weight), False
