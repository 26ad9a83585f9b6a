"""What a vote returns: the winner, a confidence in [0, 1], and the fused ranking, best first."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

NO_DECISION = -1


@dataclass(frozen=True, eq=False)
class VoteResult:
    """One frame's outcome. `winner` is NO_DECISION (-1) when no ballot ranked any id.

    `ranking` holds every candidate, best first; `scores` the rule's score of each (higher = better,
    in the rule's own units). `confidence` is defined per rule (see `rules.RULES[name].confidence`).
    """

    rule: str
    winner: int
    confidence: float
    ranking: np.ndarray
    scores: np.ndarray


@dataclass(frozen=True, eq=False)
class BatchResult:
    """F frames' outcomes: row f of each array is frame f; `ranking` rows are padded with -1."""

    rule: str
    winners: np.ndarray  # (F,) int64
    confidence: np.ndarray  # (F,) float64
    ranking: np.ndarray  # (F, C) int64
    scores: np.ndarray  # (F, C) float64, NaN where ranking is padding

    def frame(self, f: int) -> VoteResult:
        """The outcome of frame f, as the single-frame API returns it."""
        keep = self.ranking[f] != NO_DECISION
        return VoteResult(self.rule, int(self.winners[f]), float(self.confidence[f]),
                          self.ranking[f][keep], self.scores[f][keep])

    def __len__(self) -> int:
        return len(self.winners)
