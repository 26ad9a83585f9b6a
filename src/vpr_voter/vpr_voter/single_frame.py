"""The single-frame API's fast path for the paper's five rules, sized for one frame (N x K ~ 80
ballot places): the ballots as flat slot arrays (an (N, K) layout when every ballot is full),
validated and relabelled in a few numpy calls; counts with bincount; Condorcet's C x C margins as
small integers (whole weights) with the margin sums read off the ballots' places; the first round
of IRV and of the contingent vote over all candidates at once, IRV's later rounds in plain Python
over the few candidates still standing, moving only the ballots that transfer.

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
from vpr_voter.rules.pairwise import small_integer_type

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
def _layout(voters: int, k: int) -> tuple[np.ndarray, ...]:
    """(lengths, starts, voter, place, Borda points k - place, 2 * place, unit weights) of the slots
    of `voters` ballots of k places each."""
    place = np.tile(np.arange(k), voters)
    arrays = (np.full(voters, k), np.arange(voters) * k, np.repeat(np.arange(voters), k), place,
              (k - place).astype(np.float64), 2.0 * place, np.ones(voters))
    for a in arrays:
        a.setflags(write=False)
    return arrays


def _square(ballots, w: list[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple] | None:
    """The common frame, where every voter weighted > 0 ranks the same number K >= 1 of distinct
    non-negative integer ids with finite scores, as (N, K) scores, the candidates (ascending ids),
    each slot's candidate label and the slots' `_layout`. None otherwise (the general path then
    takes the frame, and names any problem)."""
    if min(w) <= 0:
        return None
    try:
        ids = np.array([b[0] for b in ballots])
        scores = np.array([b[1] for b in ballots], dtype=np.float64)
    except (ValueError, TypeError):
        return None
    if ids.ndim != 2 or ids.shape != scores.shape or ids.shape[1] == 0 or ids.dtype.kind not in "iu":
        return None
    flat = ids.ravel()
    # a finite sum means finite scores (NaN and inf propagate; an overflow only sends the frame on)
    if not math.isfinite(_sum(scores, None)):
        return None
    if _max(flat) <= 64 * len(flat) + 4096:  # ids in a range that a lookup table holds
        try:
            counts = np.bincount(flat)  # ValueError for a negative id (TypeError for uint64 ids)
        except (ValueError, TypeError):
            return None
        candidates = counts.nonzero()[0]
        lookup = np.empty(len(counts), dtype=np.intp)
        lookup[candidates] = np.arange(len(candidates))
        label = lookup[flat]
    elif _min(flat) < 0:
        return None
    else:  # a large map's ids
        candidates, label = np.unique(flat, return_inverse=True)
    layout = _layout(*ids.shape)
    if ids.shape[1] > 1:
        ranked = np.zeros((len(ids), len(candidates)), dtype=bool)  # ranked[i, c]: voter i ranks c
        ranked[layout[2], label] = True
        if _nonzero(ranked) < len(flat):  # an id twice in a ballot
            return None
    return scores, candidates.astype(np.int64, copy=False), label, layout


def _normalised(scores: np.ndarray) -> np.ndarray:
    """(N, K) scores min-max normalised per ballot; a ballot of equal scores gets 1 everywhere."""
    if _nonzero(scores[:, 1:] > scores[:, :-1]):  # not every ballot's scores descend: search the extremes
        lo = _min(scores, 1, keepdims=True)
        spread = _max(scores, 1, keepdims=True) - lo
    else:  # best first, as a ranking's scores usually are: the extremes are the ends
        lo = scores[:, -1:]
        spread = scores[:, :1] - lo
    if _nonzero(spread) == len(spread):
        return (scores - lo) / spread
    norm = np.ones_like(scores)
    np.divide(scores - lo, spread, out=norm, where=spread > 0)
    return norm


class Frame:
    """One frame's ballots with candidate labels 0..C-1 in ascending id order.

    Only voters with a positive weight and a non-empty ballot are kept: slot arrays `label`,
    `voter`, `place` (0 = first) over their concatenated ballots, `weights` per kept voter (also
    as `weight_list`; `slot_weight` per slot, None for unit weights), `k` the common ballot length
    (0 when lengths differ). The candidates (`ids`) are the union of their ids; `tie` is each
    label's "total" tie-break key (negated and rounded, so lower wins; None when the chain is 'id'
    alone, ascending label = ascending id)."""

    __slots__ = ("ids", "label", "voter", "place", "lengths", "starts", "weights", "weight_list", "slot_weight", "tie", "k",
                 "voting_weight", "all_weight", "integral", "unit", "points", "_lists", "_tie_key")

    def __init__(self, ballots: Sequence[tuple[Sequence[int], Sequence[float]]], weights, chain: tuple[str, ...]):
        if len(ballots) == 0:
            raise ValueError("no ballots: a vote needs at least one ballot")
        w = _weights(weights, len(ballots))
        self.all_weight = float(len(w)) if weights is None else sum(w)
        self.unit = weights is None or min(w) == max(w) == 1.0
        self.integral = self.unit or all(x == int(x) for x in w)
        self._lists = self._tie_key = self.tie = None
        square = _square(ballots, w)
        if square is not None:  # the fast path: no ragged or zero-weight ballots, input valid
            scores, self.ids, self.label, layout = square
            self.weight_list, self.weights = w, layout[6] if self.unit else np.array(w)
            self.k = scores.shape[1]
            self.lengths, self.starts, self.voter, self.place, self.points = layout[:5]
            norm = _normalised(scores).ravel() if chain[0] == "total" else None
        else:
            voters, flat, scores, lengths = self._general(ballots, w)
            self.weight_list = [w[i] for i in voters]
            self.weights = np.array(self.weight_list)
            if not voters:
                self.voting_weight = 0.0
                self.ids = _EMPTY_IDS
                return
            self.lengths = lengths
            self.k = int(lengths[0]) if _min(lengths) == _max(lengths) else 0
            self.starts = np.cumsum(lengths) - lengths
            self.voter = np.repeat(np.arange(len(voters)), lengths)
            self.place = np.arange(len(flat)) - self.starts[self.voter]
            self.points = (self.lengths[self.voter] - self.place).astype(np.float64)
            norm = self._normalised_ragged(scores) if chain[0] == "total" else None
            ids, self.label = relabel(flat, int(_max(flat)))
            self.ids = ids.astype(np.int64, copy=False)
        self.voting_weight = float(len(self.weights)) if self.unit else float(_sum(self.weights))
        self.slot_weight = None if self.unit else self.weights[self.voter]
        if norm is not None:
            total = np.bincount(self.label, weights=norm if self.unit else self.slot_weight * norm, minlength=len(self.ids))
            self.tie = np.rint(total * -_SCALE) / _SCALE  # -round(total): the highest total wins a tie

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

    @property
    def tie_key(self):
        """key(label): the tie-break order as a sort key (the lowest key wins a tie)."""
        if self._tie_key is None:
            if self.tie is None:
                self._tie_key = int
            else:
                tie = self.tie.tolist()
                self._tie_key = lambda c: (tie[c], c)
        return self._tie_key

    @property
    def support(self) -> np.ndarray:
        """s[c]: the weight of the voters that rank candidate c."""
        return np.bincount(self.label, weights=None if self.unit else self.slot_weight, minlength=len(self.ids))

    def first_places(self) -> np.ndarray:
        """The label at the top of every kept ballot, in voter order."""
        return self.label[::self.k] if self.k else self.label[self.starts]

    def empty(self, rule: str) -> VoteResult:
        return VoteResult(rule, NO_DECISION, 0.0, _EMPTY_IDS, _EMPTY_SCORES)

    def ranking(self, score: np.ndarray, whole: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """(labels best first by (rounded score, tie-break), the rounded scores); `whole`: the
        scores are already rounded (whole numbers, or rounded by the rule)."""
        key = score if whole else _rounded(score)
        return (-key).argsort(kind="stable") if self.tie is None else np.lexsort((self.tie, -key)), key

    def outcome(self, rule: str, ranked: np.ndarray, key: np.ndarray, confidence: float) -> VoteResult:
        ids = self.ids[ranked]
        return VoteResult(rule, int(ids[0]), _round(min(max(confidence, 0.0), 1.0)), ids, key[ranked])

    def result(self, rule: str, score: np.ndarray, confidence: float, whole: bool = False) -> VoteResult:
        """Rank every candidate by (rounded score, tie-break) and package the outcome."""
        ranked, key = self.ranking(score, whole)
        return self.outcome(rule, ranked, key, confidence)

    def earlier(self, a: int, b: int) -> bool:
        """Whether label a comes before label b in tie-break order."""
        if self.tie is None:
            return a < b
        ta, tb = self.tie[a], self.tie[b]
        return ta < tb or (ta == tb and a < b)

    def rounded(self, counts: dict[int, float]) -> dict[int, float]:
        return counts if self.integral else {c: _round(v) for c, v in counts.items()}


def ratio(num: float, den: float) -> float:
    return min(max(num / den, 0.0), 1.0) if den > 0 else 0.0


def plurality(f: Frame) -> VoteResult:
    if not len(f.ids):
        return f.empty("plurality")
    counts = np.bincount(f.first_places(), weights=None if f.unit else f.weights, minlength=len(f.ids))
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
    if f.k:  # equal lengths: every ballot's pairs of places in one array
        upper, lower, pair_voter = _pairs(len(f.lengths), f.k)
        flat = f.label[upper] * c + f.label[lower]
        pair_weights = None if f.unit else f.weights[pair_voter]
    else:
        flat, pair_weights = [], []
        for wi, labels in zip(f.weight_list, f.labels):
            for j, a in enumerate(labels):
                for b in labels[j + 1:]:
                    flat.append(a * c + b)
                    pair_weights.append(wi)
    x = np.bincount(flat, weights=pair_weights, minlength=c * c).reshape(c, c) if len(flat) else np.zeros((c, c))
    x = x + f.support[:, None]
    m = x - x.T
    return m if f.integral else _rounded(m)


def _copeland_net(f: Frame) -> tuple[np.ndarray, np.ndarray]:
    """Wins less losses and margin sums of every candidate, whole weights and equal ballot lengths:
    the margins as small integers (every count fits), the margin sum from each slot's place
    (a voter ranking a at place p of L puts it above C - 1 - p others and below p; a voter not
    ranking it puts it below its L ranked ones)."""
    c = len(f.ids)
    dtype = small_integer_type(2 * f.voting_weight)  # 0 <= X[a, b] = B[a, b] + s[a] <= 2 W
    upper, lower, pair_voter = _pairs(len(f.lengths), f.k)
    flat = f.label[upper] * c + f.label[lower]
    above = np.bincount(flat, weights=None if f.unit else f.weights[pair_voter], minlength=c * c)
    x = above.astype(dtype).reshape(c, c)
    x += f.support.astype(dtype)[:, None]  # X[a, b]: the weight of the voters preferring a to b
    net = _sum(np.sign(x.T - x), 0, dtype=np.int16 if c < 16384 else np.int64)  # column b: sum over a of sign(M[b, a])
    per_slot = (c - 1 + f.k) - _layout(len(f.lengths), f.k)[5]  # C - 1 - 2 p + L
    margin_sum = np.bincount(f.label, weights=per_slot if f.unit else f.slot_weight * per_slot, minlength=c)
    return net, margin_sum - f.k * f.voting_weight


def condorcet(f: Frame) -> VoteResult:
    c = len(f.ids)
    if c == 0:
        return f.empty("condorcet")
    if f.integral and f.k and small_integer_type(2 * f.voting_weight) is not None:
        net, margin_sum = _copeland_net(f)
    else:
        m = _margins(f)
        net, margin_sum = np.sign(m).sum(axis=1), m.sum(axis=1)
    copeland = 0.5 * (net + (c - 1))  # wins + ties / 2: (C - 1 + wins - losses) / 2
    score = copeland + margin_sum / (4.0 * c * max(f.all_weight, 1.0) + 2.0)
    ranked, key = f.ranking(score)
    return f.outcome("condorcet", ranked, key, float(copeland[ranked[0]]) / (c - 1) if c > 1 else 1.0)


def irv(f: Frame) -> VoteResult:
    """Rounds of first preferences among the standing candidates: candidates with none are all
    eliminated at once, otherwise the one with the fewest (the last in tie-break order). Round 1
    is counted over all candidates at once; later rounds see only the few candidates with first
    preferences, and move only the ballots headed by the one eliminated."""
    c = len(f.ids)
    if not c:
        return f.empty("irv")
    continuing = sum(f.weight_list)
    first = np.bincount(f.first_places(), weights=None if f.unit else f.weights, minlength=c)
    key = first if f.integral else _rounded(first)
    heads = key.nonzero()[0]
    counts = key[heads].tolist()
    top = max(counts, default=0.0)
    if top > _round(continuing / 2):  # a majority in round 1: every candidate is still standing
        leader = min((x for x, n in zip(heads.tolist(), counts) if n == top), key=f.tie_key)
        return f.result("irv", 2.0 + first / (continuing + 1.0), ratio(float(first[leader]), continuing))
    # Round 1 without a majority: the candidates heading no ballot go out together (or, when every
    # candidate heads one, the one with the fewest, the last in tie-break order). They keep score 1.
    if f.tie is None:
        standing = heads.tolist()
    else:
        standing = [x for _, x in sorted(zip(f.tie[heads].tolist(), heads.tolist()))]  # in tie-break order
    is_standing = key > 0
    if len(standing) == c:
        fewest = min(counts)
        out = next(x for x in reversed(standing) if key[x] == fewest)
        standing.remove(out)
        is_standing[out] = False
    return _irv_rounds(f, standing, is_standing)


def _irv_rounds(f: Frame, standing: list[int], is_standing: np.ndarray) -> VoteResult:
    """IRV from round 2 on, `standing` in tie-break order (`is_standing` per label): each ballot
    cut down to its standing candidates and pointing at the highest-ranked one still standing
    (`head`), the ballots each candidate heads, its count and the weight still continuing."""
    exact, weights = f.integral, f.weight_list
    slots = is_standing[f.label].nonzero()[0]  # the slots holding a standing candidate, in ballot order
    ballots: list[list[int]] = [[] for _ in weights]
    holders: dict[int, list[int]] = {x: [] for x in standing}  # the ballots each candidate heads, in voter order
    counts = dict.fromkeys(standing, 0.0)
    continuing = 0.0
    for v, x in zip(f.voter[slots].tolist(), f.label[slots].tolist()):
        ballot = ballots[v]
        if not ballot:
            holders[x].append(v)
            counts[x] += weights[v]
            continuing += weights[v]
        ballot.append(x)
    head = [0] * len(ballots)  # each ballot's place of its highest-ranked standing candidate
    score = np.empty(len(f.ids))
    score.fill(1.0)
    rounds = _whole_weight_rounds if exact else _real_weight_rounds
    confidence = rounds(standing, counts, holders, ballots, head, weights, continuing, score)
    return f.result("irv", score, confidence, whole=True)


def _next_standing(ballot: list[int], j: int, standing) -> int:
    """The first place from j on that holds a standing candidate (len(ballot) when none does)."""
    while j < len(ballot) and ballot[j] not in standing:
        j += 1
    return j


def _whole_weight_rounds(standing, counts, holders, ballots, head, weights, continuing, score) -> float:
    """IRV's rounds from round 2 on with whole weights, whose sums are exact: each count moves
    with the ballots. Sets the scores; returns the confidence."""
    round_no = 1
    while standing:
        round_no += 1
        top = max(counts.values())
        if top > continuing / 2:  # a majority
            for x in standing:
                score[x] = _round(round_no + 1.0 + counts[x] / (continuing + 1.0))
            return ratio(top, continuing)
        fewest = min(counts.values())
        for loser in reversed(standing):  # the fewest first preferences; equal: the last in tie-break order
            if counts[loser] == fewest:
                break
        score[loser] = round_no
        standing.remove(loser)
        del counts[loser]
        for v in holders.pop(loser):
            ballot = ballots[v]
            head[v] = j = _next_standing(ballot, head[v] + 1, counts)
            if j < len(ballot):
                holders[ballot[j]].append(v)
                counts[ballot[j]] += weights[v]
            else:
                continuing -= weights[v]
    return 0.0


def _real_weight_rounds(standing, counts, holders, ballots, head, weights, continuing, score) -> float:
    """IRV's rounds from round 2 on with other weights: counts summed again in voter order each
    round (as a count from scratch adds them) and compared rounded; every candidate whose count
    rounds to 0 goes out at once. Sets the scores; returns the confidence."""
    round_no = 1
    while standing:
        round_no += 1
        key = {x: _round(n) for x, n in counts.items()}
        top, fewest = max(key.values()), min(key.values())
        if top > 0 and top > _round(continuing / 2):  # a majority
            for x in standing:
                score[x] = _round(round_no + 1.0 + counts[x] / (continuing + 1.0))
            leader = next(x for x in standing if key[x] == top)
            return ratio(counts[leader], continuing)
        if fewest > 0:  # the one with the fewest first preferences, the last in tie-break order
            out = [next(x for x in reversed(standing) if key[x] == fewest)]
        else:
            out = [x for x in standing if key[x] <= 0]
        for e in out:
            score[e] = round_no
            standing.remove(e)
            del counts[e]
        for e in out:
            for v in holders.pop(e):
                ballot = ballots[v]
                head[v] = j = _next_standing(ballot, head[v] + 1, counts)
                if j < len(ballot):
                    holders[ballot[j]].append(v)
        for x, vs in holders.items():
            vs.sort()
            counts[x] = sum(weights[v] for v in vs)
        continuing = sum(weights[v] for v, ballot in enumerate(ballots) if head[v] < len(ballot))
    return 0.0


def contingent(f: Frame) -> VoteResult:
    """First preferences over all candidates at once; without a majority, each ballot counts for
    whichever of the two finalists it ranks first (read off the slots holding either). With whole
    weights the first preferences' ranking is the result's: the finalists lead it (in the order
    of the runoff), then the others by first preferences, so one sort serves both."""
    c = len(f.ids)
    if not c:
        return f.empty("contingent")
    continuing = sum(f.weight_list)
    first = np.bincount(f.first_places(), weights=None if f.unit else f.weights, minlength=c)
    score = first / (continuing + 1.0)
    order, key = f.ranking(first, whole=f.integral)  # most first preferences, then the tie-break order
    leader = int(order[0])
    if key[leader] > 0 and key[leader] > _round(continuing / 2):
        return f.result("contingent", score, ratio(float(first[leader]), continuing)) if not f.integral \
            else f.outcome("contingent", order, _rounded(score), ratio(float(first[leader]), continuing))
    finalists = [leader, int(order[1])] if c > 1 else [leader]
    held = f.label == leader
    if c > 1:
        held |= f.label == finalists[1]
    slots = held.nonzero()[0]  # ascending: by voter, then by place, so each voter's first is its choice
    final = dict.fromkeys(finalists, 0.0)
    final_continuing, counted = 0.0, set()
    weights = f.weight_list
    for v, x in zip(f.voter[slots].tolist(), f.label[slots].tolist()):
        if v not in counted:
            counted.add(v)
            final[x] += weights[v]
            final_continuing += weights[v]
    for x in finalists:
        score[x] = 1.0 + final[x] / (final_continuing + 1.0)
    won = f.rounded(final)
    winner = leader
    if c > 1:
        runner_up = finalists[1]
        if won[runner_up] > won[leader] or (won[runner_up] == won[leader] and f.earlier(runner_up, leader)):
            winner = runner_up
    confidence = ratio(final[winner], final_continuing)
    if not f.integral:
        return f.result("contingent", score, confidence)
    if winner != leader:  # whole weights: the runoff's order of the finalists, then the first round's
        order[0], order[1] = runner_up, leader
    return f.outcome("contingent", order, _rounded(score), confidence)


RULE_FUNCTIONS = {"plurality": plurality, "borda": borda, "condorcet": condorcet, "contingent": contingent, "irv": irv}
