"""The single-frame API's fast path for the paper's five rules, sized for one frame (N x K ~ 80
ballot places): the ballots as flat slot arrays (an (N, K) layout when every ballot is full),
validated and relabelled in a few numpy calls; counts and margins with bincount; the elimination
rounds of IRV and the contingent vote in plain Python, moving only the ballots that transfer.

It implements exactly the definitions of `rules` (same scores, same tie-break order, same rounding),
so its answers equal the batch API's; `tests/test_rules.py` checks that on random frames.
"""
from __future__ import annotations

import math
from functools import lru_cache
from typing import Sequence

import numpy as np

from vpr_voter.profile import SCORE_DECIMALS, check_weights, relabel
from vpr_voter.result import NO_DECISION, VoteResult

FAST_RULES = ("plurality", "borda", "condorcet", "contingent", "irv")
_SCALE = 10.0**SCORE_DECIMALS
_EMPTY_IDS = np.zeros(0, np.int64)
_EMPTY_SCORES = np.zeros(0)
_sum, _min, _max, _nonzero = np.add.reduce, np.minimum.reduce, np.maximum.reduce, np.count_nonzero  # no wrappers


def _rounded(x: np.ndarray) -> np.ndarray:
    """x rounded to SCORE_DECIMALS, bit for bit as np.round(x, SCORE_DECIMALS) (which scales, rints
    and unscales) without its Python-level wrapper."""
    return np.rint(x * _SCALE) / _SCALE


def _round(x: float) -> float:
    """x rounded to SCORE_DECIMALS exactly as numpy rounds (scale, round half to even, unscale)."""
    return round(x * _SCALE) / _SCALE


def _weights(weights, voters: int) -> list[float]:
    if weights is None:
        return [1.0] * voters
    if isinstance(weights, (list, tuple)) and len(weights) == voters and all(
            type(w) in (int, float) and 0 <= w < math.inf for w in weights):
        return [float(w) for w in weights]
    return check_weights(weights, voters).tolist()


def _ballot_arrays(ballots) -> tuple[list[int], list[np.ndarray], list[np.ndarray]]:
    """The non-empty ballots as (voter index, ids, scores); ValueError for ids and scores of
    different lengths and for ids that are not integers."""
    voters, id_arrays, score_arrays = [], [], []
    for i, (ids, scores) in enumerate(ballots):
        ids = np.asarray(ids)
        if len(ids) != len(scores):
            raise ValueError(f"ballot {i} has {len(ids)} ids but {len(scores)} scores; they must have the same length")
        if len(ids) == 0:
            continue
        if ids.dtype.kind not in "iu":
            raise ValueError(f"ids must be integers, got {ids.dtype} in ballot {i}")
        voters.append(i)
        id_arrays.append(ids)
        score_arrays.append(scores)
    return voters, id_arrays, score_arrays


def _check_slots(flat: np.ndarray, scores: np.ndarray, voter: np.ndarray, voters: list[int]) -> None:
    """ValueError for NaN or infinite scores, negative ids and an id ranked twice by one voter."""
    if not np.isfinite(scores).all():
        raise ValueError("scores must be finite: a ballot has a NaN or infinite score")
    if flat.min() < 0:
        i = voters[int(voter[np.argmax(flat < 0)])]
        raise ValueError(f"negative reference ids {flat[(flat < 0) & (voter == voter[np.argmax(flat < 0)])].tolist()} "
                         f"in ballot {i}: ids must be >= 0")
    span = int(flat.max()) + 1
    keyed = np.sort(flat + voter * span)
    duplicate = np.flatnonzero(keyed[1:] == keyed[:-1])
    if len(duplicate):
        i = voters[int(keyed[duplicate[0]] // span)]
        raise ValueError(f"duplicate ids within a ballot (frame 0, voter {i}): each id may be ranked once")


@lru_cache(maxsize=256)
def _pairs(voters: int, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Slot indices (upper, lower) of every pair of places j < l in `voters` ballots of length k,
    and each pair's voter."""
    upper, lower = np.triu_indices(k, 1)
    base = np.arange(voters)[:, None] * k
    return (base + upper).ravel(), (base + lower).ravel(), np.repeat(np.arange(voters), len(upper))


@lru_cache(maxsize=64)
def _layout(voters: int, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(lengths, starts, voter, place, Borda points k - place) of the slots of `voters` ballots of k places each."""
    place = np.tile(np.arange(k), voters)
    arrays = (np.full(voters, k), np.arange(voters) * k, np.repeat(np.arange(voters), k), place, (k - place).astype(np.float64))
    for a in arrays:
        a.setflags(write=False)
    return arrays


def _square(ballots, w: list[float]) -> tuple[np.ndarray, np.ndarray, int] | None:
    """The common frame as (N, K) ids and scores and its highest id: every voter weighted > 0
    ranks the same number K >= 1 of distinct non-negative integer ids with finite scores. None
    otherwise (the general path then takes the frame, and names any problem)."""
    if min(w) <= 0:
        return None
    try:
        ids = np.array([b[0] for b in ballots])
        scores = np.array([b[1] for b in ballots], dtype=np.float64)
    except (ValueError, TypeError):
        return None
    if ids.ndim != 2 or ids.shape != scores.shape or ids.shape[1] == 0 or ids.dtype.kind not in "iu":
        return None
    ordered = np.sort(ids, axis=1)
    # a finite sum means finite scores (NaN and inf propagate; an overflow only sends the frame on)
    if not math.isfinite(_sum(scores, None)) or _min(ordered[:, 0]) < 0 or _nonzero(ordered[:, 1:] == ordered[:, :-1]):
        return None
    return ids, scores, int(_max(ordered[:, -1]))


def _normalised(scores: np.ndarray) -> np.ndarray:
    """(N, K) scores min-max normalised per ballot; a ballot of equal scores gets 1 everywhere."""
    lo = _min(scores, 1, keepdims=True)
    spread = _max(scores, 1, keepdims=True) - lo
    if _nonzero(spread) == len(spread):
        return (scores - lo) / spread
    norm = np.ones_like(scores)
    np.divide(scores - lo, spread, out=norm, where=spread > 0)
    return norm


class Frame:
    """One frame's ballots with candidate labels 0..C-1 in ascending id order.

    Only voters with a positive weight and a non-empty ballot are kept: slot arrays `label`,
    `voter`, `place` (0 = first) over their concatenated ballots, `weights` per kept voter. The
    candidates (`ids`) are the union of their ids; `tie` is each label's "total" tie-break key
    (negated, so lower wins; None when the chain is 'id' alone, ascending label = ascending id),
    `order` the labels in tie-break order and `priority` each label's position in it."""

    __slots__ = ("ids", "label", "voter", "place", "lengths", "starts", "weights", "slot_weight", "tie",
                 "_order", "_priority", "voting_weight", "all_weight", "integral", "unit", "points", "_lists")

    def __init__(self, ballots: Sequence[tuple[Sequence[int], Sequence[float]]], weights, chain: tuple[str, ...]):
        if len(ballots) == 0:
            raise ValueError("no ballots: a vote needs at least one ballot")
        w = _weights(weights, len(ballots))
        self.all_weight = sum(w)
        self.unit = min(w) == max(w) == 1.0
        self.integral = self.unit or all(x == int(x) for x in w)
        self._lists = self._order = self._priority = self.tie = None
        square = _square(ballots, w)
        if square is not None:  # the fast path: no ragged or zero-weight ballots, input valid
            ids, scores, top = square
            flat = ids.ravel()
            self.weights = np.array(w)
            self.lengths, self.starts, self.voter, self.place, self.points = _layout(*ids.shape)
            norm = _normalised(scores).ravel() if chain[0] == "total" else None
        else:
            voters, flat, scores, lengths = self._general(ballots, w)
            self.weights = np.array([w[i] for i in voters])
            if not voters:
                self.voting_weight = 0.0
                self.ids = _EMPTY_IDS
                return
            top = int(_max(flat))
            self.lengths = lengths
            self.starts = np.cumsum(lengths) - lengths
            self.voter = np.repeat(np.arange(len(voters)), lengths)
            self.place = np.arange(len(flat)) - self.starts[self.voter]
            self.points = (self.lengths[self.voter] - self.place).astype(np.float64)
            norm = self._normalised_ragged(scores) if chain[0] == "total" else None
        self.voting_weight = float(len(self.weights)) if self.unit else float(_sum(self.weights))
        self.slot_weight = self.weights[self.voter]
        ids, self.label = relabel(flat, top)
        self.ids = ids.astype(np.int64, copy=False)
        if norm is not None:
            total = np.bincount(self.label, weights=norm if self.unit else self.slot_weight * norm, minlength=len(self.ids))
            self.tie = -_rounded(total)

    @property
    def order(self) -> np.ndarray:
        if self._order is None:
            count = len(self.ids)
            self._order = np.arange(count) if self.tie is None else self.tie.argsort(kind="stable")  # then by id
        return self._order

    @property
    def priority(self) -> np.ndarray:
        if self._priority is None:
            order = self.order
            self._priority = np.empty(len(order), dtype=np.intp)
            self._priority[order] = np.arange(len(order))
        return self._priority

    def _normalised_ragged(self, scores: np.ndarray) -> np.ndarray:
        """Slot scores min-max normalised per ballot (ballots of any length >= 1)."""
        lo = np.minimum.reduceat(scores, self.starts)
        spread = np.maximum.reduceat(scores, self.starts) - lo
        flat_spread = spread[self.voter]
        norm = np.ones(len(scores))
        np.divide(scores - lo[self.voter], flat_spread, out=norm, where=flat_spread > 0)
        return norm

    @staticmethod
    def _general(ballots, w: list[float]) -> tuple[list[int], np.ndarray, np.ndarray, np.ndarray]:
        """Any frame, validated: (kept voters, their slots' ids, scores, ballot lengths)."""
        voters, id_arrays, score_arrays = _ballot_arrays(ballots)
        if not voters:
            return [], np.zeros(0, np.int64), np.zeros(0), np.zeros(0, np.int64)
        lengths = np.array([len(a) for a in id_arrays])
        flat = np.concatenate(id_arrays).astype(np.int64, copy=False)
        scores = np.concatenate(score_arrays).astype(np.float64, copy=False)
        voter = np.repeat(np.arange(len(voters)), lengths)
        _check_slots(flat, scores, voter, voters)
        if min(w[i] for i in voters) == 0:  # a voter of weight 0 casts no vote
            keep = np.array([w[i] > 0 for i in voters])
            voters = [i for i in voters if w[i] > 0]
            lengths = lengths[keep]
            flat, scores = flat[keep[voter]], scores[keep[voter]]
        return voters, flat, scores, lengths

    @property
    def labels(self) -> list[list[int]]:
        """Each kept voter's ballot as candidate labels, best first."""
        if self._lists is None:
            flat = self.label.tolist()
            self._lists = [flat[s:s + n] for s, n in zip(self.starts.tolist(), self.lengths.tolist())]
        return self._lists

    def empty(self, rule: str) -> VoteResult:
        return VoteResult(rule, NO_DECISION, 0.0, _EMPTY_IDS, _EMPTY_SCORES)

    def result(self, rule: str, score: np.ndarray, confidence: float, whole: bool = False) -> VoteResult:
        """Rank every candidate by (rounded score, tie-break) and package the outcome; `whole`:
        the scores are whole numbers (rounding leaves them as they are)."""
        key = score if whole else _rounded(score)
        ranked = (-key).argsort(kind="stable") if self.tie is None else np.lexsort((self.tie, -key))
        confidence = _round(min(max(confidence, 0.0), 1.0))
        return VoteResult(rule, int(self.ids[ranked[0]]), confidence, self.ids[ranked], key[ranked])

    def best(self, key: dict[int, float], among) -> int:
        """The label in `among` with the highest rounded key (missing = 0), ties by priority."""
        priority = self.priority
        return min(among, key=lambda c: (-key.get(c, 0.0), priority[c]))

    def first_preferences(self, active) -> tuple[dict[int, float], float]:
        """Weight of the voters whose highest-ranked active candidate is each label (only labels
        with some), and the weight of the ballots still continuing."""
        counts: dict[int, float] = {}
        continuing = 0.0
        for wi, labels in zip(self.weights.tolist(), self.labels):
            for c in labels:
                if active is None or c in active:
                    counts[c] = counts.get(c, 0.0) + wi
                    continuing += wi
                    break
        return counts, continuing

    def rounded(self, counts: dict[int, float]) -> dict[int, float]:
        return counts if self.integral else {c: _round(v) for c, v in counts.items()}


def ratio(num: float, den: float) -> float:
    return min(max(num / den, 0.0), 1.0) if den > 0 else 0.0


def plurality(f: Frame) -> VoteResult:
    if not len(f.ids):
        return f.empty("plurality")
    counts = np.bincount(f.label[f.starts], weights=f.weights, minlength=len(f.ids))
    return f.result("plurality", counts, ratio(float(_max(counts)), f.voting_weight), whole=f.integral)


def borda(f: Frame) -> VoteResult:
    if not len(f.ids):
        return f.empty("borda")
    points = np.bincount(f.label, weights=f.points if f.unit else f.slot_weight * f.points, minlength=len(f.ids))
    return f.result("borda", points, ratio(float(_max(points)), float(f.weights @ f.lengths)), whole=f.integral)


def _margins(f: Frame) -> np.ndarray:
    """M[a, b] = X[a, b] - X[b, a] with X[a, b] = s[a] + B[a, b]: s[a] the weight of the voters
    ranking a, B[a, b] of those ranking both, a above b (ranked beats unranked)."""
    c = len(f.ids)
    k = int(f.lengths[0])
    if (f.lengths == k).all():  # equal lengths: every ballot's pairs of places in one array
        upper, lower, pair_voter = _pairs(len(f.lengths), k)
        flat = f.label[upper] * c + f.label[lower]
        pair_weights = f.weights[pair_voter]
    else:
        flat, pair_weights = [], []
        for wi, labels in zip(f.weights.tolist(), f.labels):
            for j, a in enumerate(labels):
                for b in labels[j + 1:]:
                    flat.append(a * c + b)
                    pair_weights.append(wi)
    x = np.bincount(flat, weights=pair_weights, minlength=c * c).reshape(c, c) if len(flat) else np.zeros((c, c))
    x += np.bincount(f.label, weights=f.slot_weight, minlength=c)[:, None]
    m = x - x.T
    return m if f.integral else _rounded(m)


def condorcet(f: Frame) -> VoteResult:
    c = len(f.ids)
    if c == 0:
        return f.empty("condorcet")
    m = _margins(f)
    copeland = 0.5 * (np.sign(m).sum(axis=1) + (c - 1))  # wins + ties / 2: (C - 1 + wins - losses) / 2
    score = copeland + m.sum(axis=1) / (4.0 * c * max(f.all_weight, 1.0) + 2.0)
    result = f.result("condorcet", score, 0.0)
    winner = int(np.searchsorted(f.ids, result.winner))
    confidence = _round(min(max(copeland[winner] / (c - 1) if c > 1 else 1.0, 0.0), 1.0))
    return VoteResult("condorcet", result.winner, confidence, result.ranking, result.scores)


def irv(f: Frame) -> VoteResult:
    """Rounds of first preferences among the active candidates: candidates with none are all
    eliminated at once, otherwise the one with the fewest (the last in tie-break order). Only the
    ballots headed by an eliminated candidate move to their next active one."""
    if not len(f.ids):
        return f.empty("irv")
    labels, weights, priority = f.labels, f.weights.tolist(), f.priority.tolist()
    exact = f.integral  # sums of whole weights are exact in any order: update them as ballots move
    active = set(range(len(f.ids)))
    head = [0] * len(labels)  # each ballot's place of its highest-ranked active candidate
    holders: dict[int, list[int]] = {}  # candidate -> the ballots it heads, in voter order
    for v, ballot in enumerate(labels):
        holders.setdefault(ballot[0], []).append(v)
    counts = {c: sum(weights[v] for v in vs) for c, vs in holders.items()}
    continuing = sum(weights)
    score = [1.0] * len(f.ids)  # what a candidate eliminated in round 1 scores
    confidence = 0.0
    round_no = 0
    while active:
        round_no += 1
        key = counts if exact else {c: _round(v) for c, v in counts.items()}
        top = max(key.values(), default=0.0)
        if top > 0 and top > _round(continuing / 2):  # the leader holds a majority
            leader = min((c for c, x in key.items() if x == top), key=priority.__getitem__)
            for c in active:
                score[c] = round_no + 1.0 + counts.get(c, 0.0) / (continuing + 1.0)
            confidence = ratio(counts[leader], continuing)
            break
        # candidates heading no ballot (whole weights: those without a count) go out at once
        removed = active.difference(counts if exact else [c for c, x in key.items() if x > 0])
        if not removed:
            fewest = min(key.values())
            removed = {max((c for c, x in key.items() if x == fewest), key=priority.__getitem__)}
        if round_no > 1:
            for c in removed:
                score[c] = float(round_no)
        active -= removed
        gained, exhausted = set(), False
        for e in removed.intersection(holders):  # candidates that head no ballot move none
            del counts[e]
            for v in holders.pop(e):
                ballot, j = labels[v], head[v] + 1
                while j < len(ballot) and ballot[j] not in active:
                    j += 1
                head[v] = j
                if j < len(ballot):
                    holders.setdefault(ballot[j], []).append(v)
                    if exact:
                        counts[ballot[j]] = counts.get(ballot[j], 0.0) + weights[v]
                    gained.add(ballot[j])
                else:
                    if exact:
                        continuing -= weights[v]
                    exhausted = True
        if not exact:  # sums in voter order, as a count from scratch would add them
            for c in gained:
                holders[c].sort()
                counts[c] = sum(weights[v] for v in holders[c])
            if exhausted:
                continuing = sum(weights[v] for v, ballot in enumerate(labels) if head[v] < len(ballot))
    return f.result("irv", np.array(score), confidence)


def contingent(f: Frame) -> VoteResult:
    if not len(f.ids):
        return f.empty("contingent")
    counts, continuing = f.first_preferences(None)
    key = f.rounded(counts)
    positive = [c for c, v in key.items() if v > 0]
    leader = f.best(key, positive or f.order[:1].tolist())
    score = np.zeros(len(f.ids))
    for c, v in counts.items():
        score[c] = v / (continuing + 1.0)
    if key.get(leader, 0.0) > _round(continuing / 2):
        confidence = ratio(counts[leader], continuing)
    else:
        finalists = {leader}
        rest = [c for c in positive if c != leader] or [c for c in f.order[:2].tolist() if c != leader]
        if rest:
            finalists.add(f.best(key, rest))
        final, final_continuing = f.first_preferences(finalists)
        for c in finalists:
            score[c] = 1.0 + final.get(c, 0.0) / (final_continuing + 1.0)
        winner = f.best(f.rounded(final), finalists)
        confidence = ratio(final.get(winner, 0.0), final_continuing)
    return f.result("contingent", score, confidence)


RULE_FUNCTIONS = {"plurality": plurality, "borda": borda, "condorcet": condorcet, "contingent": contingent, "irv": irv}
