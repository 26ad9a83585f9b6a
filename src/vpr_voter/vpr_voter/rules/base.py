"""What every rule shares: its registry entry, its output, and the counting helpers over a `Profile`."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, NamedTuple

import numpy as np

from vpr_voter.profile import SCORE_DECIMALS, Profile


class RuleScores(NamedTuple):
    """A rule's output over F frames: `score` (F, C), higher = better (-inf for non-candidates),
    and the winner's `confidence` (F,) in [0, 1]."""

    score: np.ndarray
    confidence: np.ndarray


@dataclass(frozen=True)
class Rule:
    """A registered voting rule: `compute(profile, **options)` plus its documentation."""

    name: str
    compute: Callable[..., RuleScores]
    definition: str
    confidence: str
    reference: str
    paper: bool = False
    options: dict[str, Any] = field(default_factory=dict)


def rounded(x: np.ndarray) -> np.ndarray:
    """Scores as every rule compares them: rounded, so float summation order never decides a tie."""
    return np.round(x, SCORE_DECIMALS)


def masked_score(p: Profile, score: np.ndarray) -> np.ndarray:
    return np.where(p.valid, score, -np.inf)


def safe_ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """num / den clipped to [0, 1]; 0 where den is 0."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.clip(np.where(den > 0, num / den, 0.0), 0.0, 1.0)


def best(p: Profile, score: np.ndarray, among: np.ndarray | None = None) -> np.ndarray:
    """(F,) label of the best candidate by (rounded score, tie-break priority); -1 where none qualifies."""
    among = p.valid if among is None else among
    s = np.where(among, rounded(score), -np.inf)
    contenders = among & (s == s.max(axis=1, keepdims=True))
    label = np.where(contenders, p.priority, np.iinfo(np.int64).max).argmin(axis=1)
    return np.where(among.any(axis=1), label, -1)


def worst(p: Profile, score: np.ndarray, among: np.ndarray) -> np.ndarray:
    """(F,) label of the worst candidate by (rounded score, tie-break priority) among `among`; -1 if none."""
    s = np.where(among, rounded(score), np.inf)
    contenders = among & (s == s.min(axis=1, keepdims=True))
    label = np.where(contenders, p.priority, -1).argmax(axis=1)
    return np.where(among.any(axis=1), label, -1)


def pick(values: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """values[f, labels[f]] for every frame (0 where the label is -1)."""
    got = np.take_along_axis(values, np.maximum(labels, 0)[:, None], axis=1)[:, 0]
    return np.where(labels >= 0, got, 0.0)


def active_slots(p: Profile, active: np.ndarray) -> np.ndarray:
    """(F, N, K) bool: the ballot position holds a candidate that is still standing."""
    padded = np.zeros((p.frames, p.candidates + 1), bool)
    padded[:, : p.candidates] = active
    return padded.ravel()[p.slot_flat].reshape(p.slot_label.shape)


def first_choices(p: Profile, active: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(F, N, K) bool marking each ballot's highest-ranked standing candidate, and (F, N) whether
    the ballot has one (else it is exhausted)."""
    slots = active_slots(p, active)
    first = np.cumsum(slots, axis=2) == 1
    return slots & first, slots.any(axis=2)


def first_preferences(p: Profile, active: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(F, C) first-preference weight of each standing candidate, (F,) weight of non-exhausted ballots."""
    top, has = first_choices(p, active)
    return p.weighted_slot_sum(top), (p.weights * has).sum(axis=1)
