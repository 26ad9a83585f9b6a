"""The registry of voting rules: name -> `Rule` (its function, definition, confidence and reference).

Every rule maps a `Profile` to per-candidate scores and a confidence; `vpr_voter.voting` turns those
into winners and fused rankings with the tie-break chain.
"""
from __future__ import annotations

from vpr_voter.rules import pairwise, positional, runoff, score_fusion
from vpr_voter.rules.base import Rule, RuleScores

_ENTRIES = [
    Rule("plurality", positional.plurality,
         "Hard voting: the candidate ranked first by the most (weighted) voters wins.",
         "winner's first preferences / W", "Waheed et al., Employing universal voting schemes for improved VPR", paper=True),
    Rule("borda", positional.borda,
         "Place j (from 0) of a K-long ballot gives K - j points, unranked 0; most points wins.",
         "winner's points / sum_i w_i K_i (1 when every voter ranks it first)", "Borda 1781; Waheed et al.", paper=True),
    Rule("condorcet", pairwise.condorcet,
         "The Condorcet winner (beats every other candidate head to head) when one exists; otherwise "
         "the most head-to-head wins (Copeland 1 / 0.5 / 0), ties by the sum of pairwise margins.",
         "winner's Copeland points / (C - 1)", "Condorcet 1785; Waheed et al.", paper=True),
    Rule("contingent", runoff.contingent,
         "A majority of first preferences wins; otherwise all but the two leaders are eliminated at once "
         "and ballots transfer to the finalist they rank higher.",
         "winner's share of the non-exhausted ballots in the deciding round", "Waheed et al.", paper=True),
    Rule("irv", runoff.irv,
         "Instant-runoff: eliminate the candidate with the fewest first preferences, one at a time, "
         "transferring ballots, until one holds a majority of the non-exhausted ballots.",
         "winner's share of the non-exhausted ballots in the final round", "Hare 1859; Waheed et al.", paper=True),
    Rule("soft", score_fusion.soft,
         "Soft voting: each ballot's scores become probabilities over its ids; the summed probability wins.",
         "winner's summed probability / W", "Kittler et al., PAMI 1998"),
    Rule("dowdall", positional.dowdall,
         "Place j (from 0) gives 1 / (j + 1) points; most points wins.",
         "winner's points / W", "Reilly, Nauru (Dowdall) 2002"),
    Rule("copeland", pairwise.copeland,
         "Most head-to-head wins: 1 per win, 0.5 per tie, 0 per loss.",
         "winner's Copeland points / (C - 1)", "Copeland 1951"),
    Rule("schulze", pairwise.schulze,
         "Beat-path: a ranks above b when a's strongest path of positive margins to b beats b's to a.",
         "winner's Copeland points / (C - 1)", "Schulze, Soc. Choice Welf. 2011"),
    Rule("ranked_pairs", pairwise.ranked_pairs,
         "Lock the pairs (a, b) with margin >= 0 from the largest margin down (equal margins in tie-break "
         "order), skipping any that closes a cycle; the top of the locked order wins.",
         "winner's Copeland points / (C - 1)", "Tideman, Soc. Choice Welf. 1987; Zavist & Tideman 1989"),
    Rule("kemeny", pairwise.kemeny,
         f"The ranking agreeing with the most pairwise preferences wins (exact; at most "
         f"{pairwise.KEMENY_MAX_CANDIDATES} candidates per majority cycle).",
         "winner's Copeland points / (C - 1)", "Kemeny 1959; Young & Levenglick 1978"),
    Rule("bucklin", positional.bucklin,
         "Count the top-d positions for d = 1, 2, ... until a candidate is ranked that high by a majority; "
         "the most support at that depth wins.",
         "winner's support at the deciding depth / W", "Bucklin 1909"),
    Rule("coombs", runoff.coombs,
         "Until a candidate holds a majority of first preferences, eliminate the one with the most last places.",
         "winner's share of the non-exhausted ballots in the final round", "Coombs 1964"),
    Rule("baldwin", runoff.baldwin,
         "Eliminate the lowest Borda score among the standing candidates, one at a time, recounting.",
         "winner's Borda points / the most possible, in the last round with two or more candidates", "Baldwin 1926"),
    Rule("nanson", runoff.nanson,
         "Eliminate every candidate with a Borda score below the standing candidates' mean, recounting.",
         "winner's Borda points / the most possible, in the last round with two or more candidates", "Nanson 1882"),
    Rule("approval", positional.approval,
         "Each voter approves its top k ids (k = 3 by default); most approvals wins.",
         "winner's approvals / W", "Brams & Fishburn 1978", options={"k": 3}),
    Rule("rrf", positional.rrf,
         "Reciprocal rank fusion: place j (from 0) gives 1 / (k + j + 1) points, k = 60 by default.",
         "winner's points / (W / (k + 1))", "Cormack et al., SIGIR 2009", options={"k": 60.0}),
    Rule("combsum", score_fusion.combsum,
         "Sum of each voter's normalised scores (min-max by default, or z-score), unranked 0.",
         "winner's sum / the largest possible sum", "Fox & Shaw, TREC 1994", options={"normalisation": "minmax"}),
    Rule("combmnz", score_fusion.combmnz,
         "CombSUM times the weight of the voters that rank the candidate.",
         "winner's score / the largest possible score", "Fox & Shaw, TREC 1994", options={"normalisation": "minmax"}),
]

RULES: dict[str, Rule] = {rule.name: rule for rule in _ENTRIES}
PAPER_RULES: tuple[str, ...] = tuple(rule.name for rule in _ENTRIES if rule.paper)


def get_rule(name: str) -> Rule:
    """The registered rule called `name`; ValueError listing the valid names otherwise."""
    try:
        return RULES[name]
    except KeyError:
        raise ValueError(f"unknown voting rule {name!r}; valid rules: {', '.join(RULES)}") from None


__all__ = ["PAPER_RULES", "RULES", "Rule", "RuleScores", "get_rule"]
