"""Positional rules: each ballot gives points by place. Plurality, Borda, Dowdall, approval,
reciprocal rank fusion, and Bucklin (places widened until a majority).

Place j counts from 0 (best); K_i is voter i's ballot length; w_i its weight; W the total weight of
the non-empty ballots.
"""
from __future__ import annotations

import numpy as np

from vpr_voter.voting.compiled import inline_kernel, kernel
from vpr_voter.voting.profile import rounded
from vpr_voter.voting.rules.counting import best, place_points, place_sums, ratio
from vpr_voter.voting.rules.registry import Option, rule

PAPER = "Waheed et al., Employing universal voting schemes for improved VPR"


@inline_kernel
def _first(j, length, k):
    return 1.0 if j == 0 else 0.0


@inline_kernel
def _borda(j, length, k):
    return float(length - j)


@inline_kernel
def _dowdall(j, length, k):
    return 1.0 / (j + 1.0)


@inline_kernel
def _top_k(j, length, k):
    return 1.0 if j < k else 0.0


@inline_kernel
def _reciprocal(j, length, k):
    return 1.0 / (k + j + 1.0)


@inline_kernel
def _at_place(j, length, k):
    return 1.0 if j == k else 0.0


@rule("plurality", confidence="winner's first preferences / W", reference=PAPER, paper=True)
@kernel
def plurality(frame, options):
    """Hard voting: the candidate ranked first by the most (weighted) voters wins."""
    score = place_sums(frame, place_points(frame, _first))
    return score, ratio(score.max(), frame.voting_weight), False


@rule("borda", confidence="winner's points / sum_i w_i K_i (1 when every voter ranks it first)",
      reference="Borda 1781; " + PAPER, paper=True)
@kernel
def borda(frame, options):
    """Place j (from 0) of a K-long ballot gives K - j points, unranked 0; most points wins."""
    score = place_sums(frame, place_points(frame, _borda))
    return score, ratio(score.max(), (frame.weights * frame.lengths).sum()), False


@rule("dowdall", confidence="winner's points / W", reference="Reilly, Nauru (Dowdall) 2002")
@kernel
def dowdall(frame, options):
    """Place j (from 0) gives 1 / (j + 1) points; most points wins."""
    score = place_sums(frame, place_points(frame, _dowdall))
    return score, ratio(score.max(), frame.voting_weight), False


@rule("approval", confidence="winner's approvals / W", reference="Brams & Fishburn 1978",
      options={"k": Option(3, minimum=1, meaning="each voter approves its top k")})
@kernel
def approval(frame, options):
    """Each voter approves its top k ids (k = 3 by default); most approvals wins."""
    score = place_sums(frame, place_points(frame, _top_k, options[0]))
    return score, ratio(score.max(), frame.voting_weight), False


@rule("rrf", confidence="winner's points / (W / (k + 1))", reference="Cormack et al., SIGIR 2009",
      options={"k": Option(60.0, minimum=0)})
@kernel
def rrf(frame, options):
    """Reciprocal rank fusion: place j (from 0) gives 1 / (k + j + 1) points, k = 60 by default."""
    k = options[0]
    score = place_sums(frame, place_points(frame, _reciprocal, k))
    return score, ratio(score.max(), frame.voting_weight / (k + 1.0)), False


@rule("bucklin", confidence="winner's support at the deciding depth / W", reference="Bucklin 1909")
@kernel
def bucklin(frame, options):
    """Count the top-d places for d = 1, 2, ... until a candidate is ranked that high by more than
    half of W (or d reaches the longest ballot); the most support at that depth wins."""
    majority = rounded(frame.voting_weight / 2)
    support = np.zeros(frame.candidates)
    for depth in range(1, max(frame.lengths.max(), 1) + 1):
        support = support + place_sums(frame, place_points(frame, _at_place, depth - 1.0))
        if rounded(support.max()) > majority:
            break
    winner = best(support, frame.every, frame.tie)
    return support, ratio(support[winner], frame.voting_weight), False
