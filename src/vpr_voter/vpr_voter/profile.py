"""`Profile`: the ballots of F frames as flat numpy arrays, the input of every voting rule.

Each of N voters (techniques) ranks its top-K reference ids, best first. The candidates of a frame
are the union of the ids ranked in it, relabelled 0..C-1 in ascending id order, so every rule works
on `slot_label[f, i, j]`: the candidate at position j (from 0) of voter i's ballot. An unranked
candidate is tied below every ranked one. Ballots may be shorter than K: id -1 pads the end of a
ballot (the batch API's way of saying that a technique ranked fewer ids, or cast no ballot).
A voter of weight 0 casts no vote: its ids are no candidates.

Rules sum per-slot values into per-candidate totals with one `bincount` over `slot_flat`
(frame f, label c -> f * (C + 1) + c; padding -> the spare column C), which is what keeps both the
single-frame and the batch API fast.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Sequence

import numpy as np

PAD = -1
TIE_BREAK_KEYS = ("total", "id")
DEFAULT_TIE_BREAK = ("total", "id")
SCORE_DECIMALS = 9  # rule scores are compared after rounding, so float summation order never decides a tie


@dataclass(frozen=True, eq=False)
class Profile:
    """F frames of N ballots of at most K ids over at most C candidates per frame."""

    candidate_ids: np.ndarray  # (F, C) int64 ascending per frame, PAD past the frame's candidates
    valid: np.ndarray  # (F, C) bool: the candidate exists
    slot_label: np.ndarray  # (F, N, K) int64 candidate label at each ballot position, PAD past the ballot
    slot_flat: np.ndarray  # (F*N*K,) int64 f * (C + 1) + label, padding -> f * (C + 1) + C
    present: np.ndarray  # (F, N, K) bool: the position holds an id
    lengths: np.ndarray  # (F, N) int64 ballot lengths
    weights: np.ndarray  # (F, N) float64 voter weights
    raw_slots: np.ndarray  # (F, N, K) float64 scores, 0 at padding
    norm_slots: np.ndarray  # (F, N, K) float64 min-max normalised per ballot (1 for a ballot of equal scores)
    total: np.ndarray  # (F, C) weighted sum of normalised scores ("total" in the tie-break chain)
    priority: np.ndarray  # (F, C) int64 position in the tie-break order: 0 wins every tie, non-candidates last

    @property
    def frames(self) -> int:
        return self.slot_label.shape[0]

    @property
    def voters(self) -> int:
        return self.slot_label.shape[1]

    @property
    def candidates(self) -> int:
        return self.valid.shape[1]

    @cached_property
    def integral_weights(self) -> bool:
        """Whether every weight is a whole number (then sums of weights are exact in float64)."""
        return bool(np.all(self.weights == np.round(self.weights)))

    @cached_property
    def voting_weight(self) -> np.ndarray:
        """(F,) W: the total weight of the ballots that rank at least one id."""
        return (self.weights * (self.lengths > 0)).sum(axis=1)

    @cached_property
    def slot_weights(self) -> np.ndarray:
        """(F, N, K) the voter's weight at every position that holds an id, 0 at padding."""
        return self.weights[..., None] * self.present

    @cached_property
    def positions(self) -> np.ndarray:
        """(F, N, K) int64 position j of each slot (0 = best)."""
        return np.broadcast_to(np.arange(self.slot_label.shape[2]), self.slot_label.shape)

    @cached_property
    def ranked(self) -> np.ndarray:
        """(F, N, C) bool: voter i ranks candidate c."""
        ranked = np.zeros((self.frames * self.voters, self.candidates + 1), bool)
        rows = np.arange(self.frames * self.voters).reshape(self.frames, self.voters, 1)
        ranked[np.broadcast_to(rows, self.slot_label.shape), np.where(self.present, self.slot_label, self.candidates)] = True
        return ranked[:, : self.candidates].reshape(self.frames, self.voters, self.candidates)

    def slot_sum(self, values: np.ndarray) -> np.ndarray:
        """(F, C) per-candidate sums of per-slot values (F, N, K); padding slots are ignored."""
        summed = np.bincount(self.slot_flat, weights=values.ravel(), minlength=self.frames * (self.candidates + 1))
        return summed.reshape(self.frames, self.candidates + 1)[:, : self.candidates]

    def weighted_slot_sum(self, values: np.ndarray) -> np.ndarray:
        """(F, C) sum over voters of weight * per-slot value."""
        return self.slot_sum(values * self.slot_weights)


def parse_tie_break(tie_break: str | Sequence[str] | None) -> tuple[str, ...]:
    """The tie-break chain as a tuple of keys from TIE_BREAK_KEYS, always ending in 'id'.

    The rule's own score always decides first ('score' may be written first, and is implied)."""
    if tie_break is None:
        return DEFAULT_TIE_BREAK
    keys = tuple(k.strip() for k in (tie_break.split(",") if isinstance(tie_break, str) else tie_break))
    keys = tuple(k for k in keys if k)
    if keys[:1] == ("score",):
        keys = keys[1:]
    if any(k not in TIE_BREAK_KEYS for k in keys) or len(set(keys)) != len(keys):
        raise ValueError(
            f"invalid tie_break {tie_break!r}: use a comma-separated chain of {', '.join(TIE_BREAK_KEYS)} "
            f"(each at most once), for example 'total,id' (the default) or 'id'"
        )
    return keys if keys[-1:] == ("id",) else keys + ("id",)


def relabel(flat: np.ndarray, top: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(distinct values ascending, index of each value among them) of non-negative integers whose
    maximum is `top` (found when not given): np.unique(flat, return_inverse=True), by a lookup
    table when the values span a small range."""
    if len(flat) == 0:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    if top is None:
        top = int(flat.max())
    if top > 64 * len(flat) + 4096:
        return np.unique(flat, return_inverse=True)
    seen = np.zeros(top + 1, dtype=bool)
    seen[flat] = True
    candidates = seen.nonzero()[0]
    lookup = np.empty(top + 1, dtype=np.intp)
    lookup[candidates] = np.arange(len(candidates))
    return candidates, lookup[flat]


def check_weights(weights: np.ndarray | Sequence[float], voters: int) -> np.ndarray:
    """Weights as float64, one per voter; ValueError for a wrong count, NaN, negative or infinite weights."""
    weights = np.asarray(weights, dtype=np.float64)
    if weights.ndim == 0 or weights.shape[-1] != voters:
        count = 1 if weights.ndim == 0 else weights.shape[-1]
        raise ValueError(f"got {count} weights for {voters} voters; give one weight per voter")
    if np.isnan(weights).any():
        raise ValueError("weights must not be NaN")
    if (weights < 0).any() or np.isinf(weights).any():
        raise ValueError(f"weights must be finite and non-negative, got {weights.tolist()}")
    return weights


def build_profile(
    ids: np.ndarray,
    scores: np.ndarray,
    weights: np.ndarray | Sequence[float] | None = None,
    tie_break: str | Sequence[str] | None = None,
) -> Profile:
    """Profile of ballots given as arrays `ids` and `scores` of shape (F, N, K), PAD-padded.

    `weights` is (N,) or (F, N), default 1. Raises ValueError naming the problem for malformed input.
    """
    ids = np.asarray(ids)
    scores = np.asarray(scores, dtype=np.float64)
    if ids.ndim != 3:
        raise ValueError(f"ids must have shape (frames, voters, K), got shape {ids.shape}")
    if ids.shape != scores.shape:
        raise ValueError(f"ids {ids.shape} and scores {scores.shape} must have the same shape")
    frames, voters, k = ids.shape
    if voters == 0:
        raise ValueError("no ballots: a vote needs at least one voter")
    if ids.size and ids.dtype.kind not in "iu":
        raise ValueError(f"ids must be integers, got {ids.dtype}")
    chain = parse_tie_break(tie_break)
    weights = check_weights(np.ones(voters) if weights is None else weights, voters)
    weights = np.broadcast_to(weights, (frames, voters))
    if k == 0:  # every ballot empty: keep one padding slot so that arrays have a ballot axis
        ids, scores, k = np.full((frames, voters, 1), PAD), np.zeros((frames, voters, 1)), 1
    ids = ids.astype(np.int64, copy=False)
    if (ids < PAD).any():
        raise ValueError(f"negative reference ids {np.unique(ids[ids < PAD])[:5].tolist()}: ids must be >= 0")
    if k > 1 and ((ids[..., 1:] >= 0) & (ids[..., :-1] < 0)).any():
        raise ValueError("id -1 pads the end of a ballot only; a ballot has an id after padding")
    if not np.isfinite(scores[ids >= 0]).all():
        raise ValueError("scores must be finite: a ballot has a NaN or infinite score")
    # A voter of weight 0 casts no vote: its ids are no candidates (as if its ballot were absent).
    present = (ids >= 0) & (weights > 0)[..., None]
    ids = np.where(present, ids, PAD)

    # Relabel each frame's candidates 0..C-1 in ascending id order (one unique over (frame, id) keys).
    span = int(ids.max()) + 1 if ids.size else 1
    frame_of_slot = np.arange(frames)[:, None, None]
    keys, inverse = relabel((ids + frame_of_slot * span)[present])
    key_frame = keys // span
    counts = np.bincount(key_frame, minlength=frames)
    first = np.cumsum(counts) - counts
    n_cands = max(int(counts.max()) if frames else 0, 1)
    candidate_ids = np.full((frames, n_cands), PAD, dtype=np.int64)
    candidate_ids[key_frame, np.arange(len(keys)) - first[key_frame]] = keys - key_frame * span
    valid = candidate_ids >= 0
    slot_label = np.full(ids.shape, PAD, dtype=np.int64)
    slot_label[present] = inverse.ravel() - first[key_frame[inverse.ravel()]]

    slot_flat = (np.where(present, slot_label, n_cands) + frame_of_slot * (n_cands + 1)).ravel()
    voter_slot = np.arange(frames * voters).reshape(frames, voters, 1) * (n_cands + 1) + slot_label
    per_voter_label = np.bincount(voter_slot[present])
    if per_voter_label.max(initial=0) > 1:
        f, i = divmod(int(np.argmax(per_voter_label)) // (n_cands + 1), voters)
        raise ValueError(f"duplicate ids within a ballot (frame {f}, voter {i}): each id may be ranked once")

    lengths = present.sum(axis=2)
    scores = np.where(present, scores, 0.0)
    lo = np.where(present, scores, np.inf).min(axis=2, keepdims=True)
    hi = np.where(present, scores, -np.inf).max(axis=2, keepdims=True)
    spread = hi - lo
    with np.errstate(invalid="ignore", divide="ignore"):
        norm_slots = np.where(present, np.where(spread > 0, (scores - lo) / spread, 1.0), 0.0)
    profile = Profile(candidate_ids, valid, slot_label, slot_flat, present, lengths, weights, scores,
                      norm_slots, np.zeros(valid.shape), np.zeros(valid.shape, np.int64))
    total = profile.weighted_slot_sum(norm_slots)
    object.__setattr__(profile, "total", total)
    object.__setattr__(profile, "priority", tie_break_priority(candidate_ids, valid, total, chain))
    return profile


def tie_break_priority(candidate_ids: np.ndarray, valid: np.ndarray, total: np.ndarray,
                       chain: tuple[str, ...]) -> np.ndarray:
    """(F, C) position of each candidate in the tie-break order (0 = wins every tie)."""
    keys = []  # np.lexsort: the last key is the primary one
    for key in reversed(chain):
        keys.append(candidate_ids if key == "id" else -np.round(total, SCORE_DECIMALS))
    keys.append(~valid)
    order = np.lexsort(keys, axis=-1)
    priority = np.empty_like(order)
    np.put_along_axis(priority, order, np.broadcast_to(np.arange(order.shape[1]), order.shape), axis=1)
    return priority


def profile_from_ballots(
    ballots: Sequence[tuple[Sequence[int], Sequence[float]]],
    weights: Sequence[float] | None = None,
    tie_break: str | Sequence[str] | None = None,
) -> Profile:
    """Profile (F = 1) of one frame's ballots, each an (ids best first, scores) pair of equal length."""
    if len(ballots) == 0:
        raise ValueError("no ballots: a vote needs at least one ballot")
    lengths = [len(b_ids) for b_ids, _ in ballots]
    for i, (b_ids, b_scores) in enumerate(ballots):
        if len(b_scores) != lengths[i]:
            raise ValueError(f"ballot {i} has {lengths[i]} ids but {len(b_scores)} scores; they must have the same length")
    k = max(max(lengths), 1)
    if all(n == k for n in lengths):
        ids = np.asarray([b_ids for b_ids, _ in ballots])[None]
        scores = np.asarray([b_scores for _, b_scores in ballots], dtype=np.float64)[None]
        if ids.dtype.kind in "iu" and ids.size and ids.min() < 0:
            raise ValueError(f"negative reference ids {np.unique(ids[ids < 0]).tolist()}: ids must be >= 0")
    else:
        ids = np.full((1, len(ballots), k), PAD, dtype=np.int64)
        scores = np.zeros((1, len(ballots), k))
        for i, (b_ids, b_scores) in enumerate(ballots):
            b_ids = np.asarray(b_ids)
            if len(b_ids) and b_ids.dtype.kind not in "iu":
                raise ValueError(f"ids must be integers, got {b_ids.dtype} in ballot {i}")
            if len(b_ids) and b_ids.min() < 0:
                raise ValueError(f"negative reference ids {b_ids[b_ids < 0].tolist()} in ballot {i}: ids must be >= 0")
            ids[0, i, : len(b_ids)] = b_ids
            scores[0, i, : len(b_ids)] = b_scores
    return build_profile(ids, scores, weights, tie_break)
