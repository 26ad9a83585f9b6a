"""The two voting APIs, with identical answers: `vote` for one frame (the live voter) and
`vote_batch` for F frames held as (F, N, K) arrays (the evaluator).

    >>> vote("borda", [([3, 1], [0.9, 0.2]), ([1, 3], [0.8, 0.1])]).winner
    1

Ties are broken by the chain `tie_break`: the rule's own score decides first, then each key in turn:
"total" (the weighted sum of the voters' min-max normalised scores), "id" (the lowest id). The
default is "total,id"; "id" alone compares with other implementations' lowest-id convention.
Scores and confidences are reported rounded to 1e-9, the precision at which rules compare them.
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from vpr_voter import single_frame
from vpr_voter.profile import Profile, build_profile, parse_tie_break, profile_from_ballots
from vpr_voter.result import NO_DECISION, BatchResult, VoteResult
from vpr_voter.rules import RULES, get_rule
from vpr_voter.rules.base import rounded

Ballots = Sequence[tuple[Sequence[int], Sequence[float]]]


def rule_names() -> list[str]:
    return list(RULES)


def _options(rule_name: str, options: dict[str, Any]) -> dict[str, Any]:
    rule = get_rule(rule_name)
    unknown = set(options) - set(rule.options)
    if unknown:
        valid = ", ".join(rule.options) or "none"
        raise ValueError(f"rule {rule_name!r} has no option(s) {sorted(unknown)}; its options: {valid}")
    return {**rule.options, **options}


def vote_profile(rule_name: str, profile: Profile, **options: Any) -> BatchResult:
    """Apply a rule to every frame of a profile and rank the candidates by (score, tie-break)."""
    rule = get_rule(rule_name)
    scores, confidence = rule.compute(profile, **_options(rule_name, options))
    key = rounded(scores)
    order = np.lexsort((profile.priority, -key), axis=-1)
    ranked_labels_valid = np.take_along_axis(profile.valid, order, axis=1)
    ranking = np.where(ranked_labels_valid, np.take_along_axis(profile.candidate_ids, order, axis=1), NO_DECISION)
    ranking_scores = np.where(ranked_labels_valid, np.take_along_axis(key, order, axis=1), np.nan)
    winners = ranking[:, 0].copy()
    confidence = np.where(winners == NO_DECISION, 0.0, rounded(np.clip(confidence, 0.0, 1.0)))
    return BatchResult(rule_name, winners, confidence, ranking, ranking_scores)


def vote(
    rule: str,
    ballots: Ballots,
    weights: Sequence[float] | None = None,
    tie_break: str | Sequence[str] | None = None,
    **options: Any,
) -> VoteResult:
    """One frame: `ballots` is a sequence of (ids best first, scores) pairs, one per voter.

    The paper's five rules take a fast path sized for one frame (`single_frame`) with the same answers."""
    get_rule(rule)
    if rule in single_frame.RULE_FUNCTIONS and not options:
        return single_frame.RULE_FUNCTIONS[rule](single_frame.Frame(ballots, weights, parse_tie_break(tie_break)))
    return vote_profile(rule, profile_from_ballots(ballots, weights, tie_break), **options).frame(0)


def vote_batch(
    rule: str,
    ids: np.ndarray,
    scores: np.ndarray,
    weights: Sequence[float] | np.ndarray | None = None,
    tie_break: str | Sequence[str] | None = None,
    **options: Any,
) -> BatchResult:
    """F frames: `ids` and `scores` of shape (F, N, K), id -1 padding a short or missing ballot."""
    get_rule(rule)
    return vote_profile(rule, build_profile(ids, scores, weights, tie_break), **options)
