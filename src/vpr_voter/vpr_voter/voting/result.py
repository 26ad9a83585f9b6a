"""What a vote returns: the winner, a confidence in [0, 1], and the fused ranking, best first."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

NO_DECISION = -1


@dataclass(eq=False, slots=True)
class VoteResult:
    """One frame's outcome (read-only by convention: not frozen, which would cost the live voter a
    microsecond a frame). `winner` is NO_DECISION (-1) when no ballot ranked any id, or when the
    requested rule refused the frame (see `refused_rule`) and no fallback rule decided it.

    `ranking` holds every candidate, best first; `scores` the rule's score of each (higher = better,
    in the rule's own units). `confidence` is defined per rule (see `rules.RULES[name].confidence`).
    `rule` is the rule that decided; `refused_rule` the requested rule when it refused the frame
    ("" otherwise), which `rule` then names only if no fallback decided.
    """

    rule: str
    winner: int
    confidence: float
    ranking: np.ndarray
    scores: np.ndarray
    refused_rule: str = ""


@dataclass(frozen=True, eq=False)
class BatchResult:
    """F frames' outcomes of `rule`: row f of each array is frame f; `ranking` rows are padded with -1.
    `refused[f]`: the rule refused frame f, which `fallback_rule` then decided (if given and able)."""

    rule: str
    winners: np.ndarray  # (F,) int64
    confidence: np.ndarray  # (F,) float64
    ranking: np.ndarray  # (F, C) int64
    scores: np.ndarray  # (F, C) float64, NaN where ranking is padding
    refused: np.ndarray  # (F,) bool
    fallback_rule: str = ""

    def frame(self, f: int) -> VoteResult:
        """The outcome of frame f, as the single-frame API returns it."""
        keep = self.ranking[f] != NO_DECISION
        winner = int(self.winners[f])
        rule, refused_rule = self.rule, ""
        if self.refused[f]:
            refused_rule = self.rule
            if self.fallback_rule and winner != NO_DECISION:
                rule = self.fallback_rule
        return VoteResult(rule, winner, float(self.confidence[f]), self.ranking[f][keep], self.scores[f][keep], refused_rule)

    def __len__(self) -> int:
        return len(self.winners)
