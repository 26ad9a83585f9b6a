"""The confidence a decision is published with when no calibration applies (the voter and the
evaluator alike).

It is the rule's own confidence (docs/voting-rules.md), except for a frame decided by one ballot: a
frame whose only ballot with ids and positive weight is one technique's (the others missing or
abstaining). In a profile of one voter every rule's winner beats every other place, so every rule's
confidence is 1 whatever the ballot says; the frame's confidence is then that ballot's margin
(`ballot_margin`). Neither is a probability: `vpr-evaluate --calibrate` learns one.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from vpr_voter.voting.result import NO_DECISION


def ballot_margin(scores: Sequence[float] | np.ndarray) -> float:
    """The confidence of a frame decided by one ballot: the gap between its two best scores as a share of its
    score range, (s1 - s2) / (s1 - s_min) over its finite scores: 0 when its two best tie, 1 when every other
    id scores alike (or it has one id: nothing competes with it). Free of the technique's score offset and
    scale (cosine similarities, negated distances); it needs three scored ids to say more than "no tie"."""
    finite = np.sort(np.asarray(scores, dtype=np.float64)[np.isfinite(scores)])[::-1]
    if len(finite) < 2:
        return 1.0
    spread = finite[0] - finite[-1]
    return float((finite[0] - finite[1]) / spread) if spread > 0 else 0.0


def published_confidence(confidence: np.ndarray, winners: np.ndarray, ids: np.ndarray, scores: np.ndarray,
                         weights: np.ndarray | None = None) -> np.ndarray:
    """(F,) the confidence of F decided frames: the rule's `confidence`, or `ballot_margin` of the one
    ballot of a frame decided by one ballot. `ids` and `scores` are the (F, N, K) ballots the rule read
    (id -1 pads), `weights` the voters' (N,) or (F, N) weights (None: all 1)."""
    out = np.array(confidence, dtype=np.float64, copy=True)
    if ids.size == 0:
        return out
    voting = ids[:, :, 0] >= 0
    if weights is not None:
        w = np.asarray(weights, dtype=np.float64)
        voting &= np.broadcast_to(w if w.ndim == 2 else w[None, :], voting.shape) > 0
    single = (voting.sum(axis=1) == 1) & (np.asarray(winners) != NO_DECISION)
    for f in np.flatnonzero(single):
        n = int(np.flatnonzero(voting[f])[0])
        out[f] = ballot_margin(scores[f, n][ids[f, n] >= 0])
    return out
