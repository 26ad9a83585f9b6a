"""One frame's ballots as a rule reads them: `Frame`, made by `prepare_frame` (compiled).

Each of N voters (techniques) ranks its top-K reference ids, best first. The candidates of a frame
are the union of the ids ranked in it, relabelled 0..C-1 in ascending id order, so every rule reads
`labels[i, j]`: the candidate at place j (from 0) of voter i's ballot. An unranked candidate is tied
below every ranked one. A voter of weight 0 casts no vote: its ids are no candidates. Ties are
broken by each candidate's `tie` key (the lowest wins, equal keys the lowest id), from the tie-break
chain (`parse_tie_break`).
Scores are compared after rounding to SCORE_DECIMALS, so float summation order never decides a tie.
"""
from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple, Sequence

import numpy as np

from vpr_msgs_py.ballot import NO_PROBLEM, ballot_problem, has_duplicate
from vpr_msgs_py.errors import VotingInputError
from vpr_voter.voting.compiled import implements, inline_kernel, kernel

PAD = -1
TIE_BREAK_KEYS = ("total", "id")
DEFAULT_TIE_BREAK = ("total", "id")
SCORE_DECIMALS = 9
SCALE = 10.0**SCORE_DECIMALS
BY_ID, BY_TOTAL = 0, 1  # the tie-break orders a chain comes down to (`tie_break_order`)

# Problems of a frame beyond those of its ballots (`vpr_msgs_py.ballot`'s codes are 1..4).
WEIGHT_NAN = 11
WEIGHT_NEGATIVE = 12  # negative or infinite
INSERTION_SORT_MAX = 64  # up to this many labels `rank` sorts by insertion, beyond by merge sort


class Frame(NamedTuple):
    """One frame's ballots over C candidates, labelled 0..C-1 in ascending id order."""

    labels: np.ndarray  # (N, K) int64: the candidate at place j of voter i's ballot, PAD past its end
    lengths: np.ndarray  # (N,) int64: ballot lengths, 0 for a voter of weight 0
    weights: np.ndarray  # (N,) float64 voter weights
    raw: np.ndarray  # (N, K) float64 scores (read only within each ballot's length)
    norm: np.ndarray  # (N, K) float64 scores min-max normalised per ballot (1 for equal scores), 0 past its end
    tie: np.ndarray  # (C,) float64 tie-break key: the lower key wins a tie, equal keys the lower label (id)
    every: np.ndarray  # (C,) int64 the labels 0..C-1 (the candidates a rule looks among)
    candidates: int  # C
    voting_weight: float  # W: the weight of the ballots that rank at least one id
    total_weight: float  # the weight of every voter, empty ballots included
    whole: bool  # every weight is a whole number (so sums of weights are exact)


@inline_kernel
def rounded(x):
    """The number x rounded to SCORE_DECIMALS, bit for bit as np.round(x, SCORE_DECIMALS)."""
    return np.rint(x * SCALE) / SCALE


@inline_kernel
def _before(key, tie, a, b):
    """Whether label a ranks before label b: a higher key, or an equal key and a lower tie."""
    return key[a] > key[b] or (key[a] == key[b] and tie[a] < tie[b])


@kernel
def rank(key, tie):
    """Labels 0..n-1 best first: by `key` descending, equal keys by `tie` ascending, then by label (a stable sort
    of two float64 arrays). By insertion, with the keys moved beside the labels, for up to INSERTION_SORT_MAX labels
    (a frame of 8 x 10 ids has ~60), by a bottom-up merge sort beyond: the core's one sort, plain loops that numba
    compiles in a fraction of the time of its generic (recursive) sorts."""
    n = len(key)
    ranked = np.empty(n, np.int64)
    if n <= INSERTION_SORT_MAX:
        keys = np.empty(n)
        ties = np.empty(n)
        for c in range(n):  # label c goes after every placed label it does not beat (all are lower labels)
            j = c
            while j > 0 and (key[c] > keys[j - 1] or (key[c] == keys[j - 1] and tie[c] < ties[j - 1])):
                ranked[j], keys[j], ties[j] = ranked[j - 1], keys[j - 1], ties[j - 1]
                j -= 1
            ranked[j], keys[j], ties[j] = c, key[c], tie[c]
        return ranked
    for c in range(n):
        ranked[c] = c
    merged = np.empty(n, np.int64)
    width = 1
    while width < n:  # merge the sorted runs of `width` pairwise; the left one's label first unless the right beats it
        for low in range(0, n, 2 * width):
            middle, high = min(low + width, n), min(low + 2 * width, n)
            a, b = low, middle
            for t in range(low, high):
                if b < high and (a == middle or _before(key, tie, ranked[b], ranked[a])):
                    merged[t] = ranked[b]
                    b += 1
                else:
                    merged[t] = ranked[a]
                    a += 1
        ranked, merged = merged, ranked
        width *= 2
    return ranked


@inline_kernel
def ascending(values):
    """The positions of `values` in ascending order, equal values in position order (numpy's stable argsort), for
    values that float64 holds exactly (floats, integers below 2**53)."""
    n = len(values)
    key = np.empty(n)
    for s in range(n):
        key[s] = -values[s]
    return rank(key, np.zeros(n))


@implements(has_duplicate)
def _has_duplicate(ids):
    """`vpr_msgs_py.ballot.has_duplicate` compiled, by the core's sort (ids in [0, 2**32) are exact in float64)."""
    def duplicated(ids):
        order = ascending(ids)
        for j in range(1, len(ids)):
            if ids[order[j]] == ids[order[j - 1]]:
                return True
        return False
    return duplicated


check_ballot = inline_kernel(ballot_problem)  # the one definition of a valid ballot, compiled


@lru_cache(maxsize=64)
def _parse(keys: tuple[str, ...]) -> tuple[str, ...]:
    keys = tuple(k.strip() for k in keys)
    keys = tuple(k for k in keys if k)
    if keys[:1] == ("score",):
        keys = keys[1:]
    if any(k not in TIE_BREAK_KEYS for k in keys) or len(set(keys)) != len(keys):
        raise VotingInputError(
            f"invalid tie_break {','.join(keys)!r}: use a comma-separated chain of {', '.join(TIE_BREAK_KEYS)} "
            f"(each at most once), for example 'total,id' (the default) or 'id'"
        )
    return keys if keys[-1:] == ("id",) else keys + ("id",)


def parse_tie_break(tie_break: str | Sequence[str] | None) -> tuple[str, ...]:
    """The tie-break chain as a tuple of keys from TIE_BREAK_KEYS, always ending in 'id'.

    The rule's own score always decides first ('score' may be written first, and is implied)."""
    if tie_break is None:
        return DEFAULT_TIE_BREAK
    return _parse(tuple(tie_break.split(",")) if isinstance(tie_break, str) else tuple(tie_break))


def tie_break_order(tie_break: str | Sequence[str] | None) -> int:
    """BY_TOTAL when the chain starts with 'total' (highest total first, then the lowest id),
    else BY_ID (the lowest id)."""
    return BY_TOTAL if parse_tie_break(tie_break)[0] == "total" else BY_ID


def check_weight_count(weights: np.ndarray, voters: int) -> None:
    """VotingInputError unless there is one weight per voter (the values are checked per frame)."""
    if weights.ndim == 0 or weights.shape[-1] != voters:
        count = 1 if weights.ndim == 0 else weights.shape[-1]
        raise VotingInputError(f"got {count} weights for {voters} voters; give one weight per voter")


def weight_problem_message(code: int, weights: np.ndarray) -> str:
    if code == WEIGHT_NAN:
        return "weights must not be NaN"
    return f"weights must be finite and non-negative, got {weights.tolist()}"


@inline_kernel
def frame_problem(ids, scores, lengths, weights):
    """(problem, voter) of one frame's (N, K) ballots of `lengths`: the first bad weight (voter -1)
    or ballot (`vpr_msgs_py.ballot.ballot_problem`); (NO_PROBLEM, -1) if none."""
    for i in range(len(weights)):
        if np.isnan(weights[i]):
            return WEIGHT_NAN, -1
        if weights[i] < 0 or np.isinf(weights[i]):
            return WEIGHT_NEGATIVE, -1
    for i in range(ids.shape[0]):
        problem = check_ballot(ids[i, :lengths[i]], scores[i, :lengths[i]], 0)
        if problem != NO_PROBLEM:
            return problem, i
    return NO_PROBLEM, -1


@kernel
def padded_lengths(ids):
    """(F, N) ballot lengths of (F, N, K) ids padded with PAD, and the first (frame, voter) with an
    id after its padding ((-1, -1) if none)."""
    frames, voters, k = ids.shape
    lengths = np.empty((frames, voters), np.int64)  # (each set below; allocations of few types compile once)
    for f in range(frames):
        for i in range(voters):
            n = 0
            while n < k and ids[f, i, n] != PAD:
                n += 1
            for j in range(n, k):
                if ids[f, i, j] != PAD:
                    return lengths, f, i
            lengths[f, i] = n
    return lengths, -1, -1


@inline_kernel
def relabel(values, top):
    """(label of each value, the distinct values ascending, how many) of non-negative integers at
    most `top` (below 2**53): by a table over 0..top when that range is small, else by sorting."""
    n = len(values)
    labels = np.empty(n, np.int64)
    distinct = np.empty(n, np.int64)
    count = 0
    if top <= 64 * n + 4096:
        seen = np.zeros(top + 1, np.bool_)
        for s in range(n):
            seen[values[s]] = True
        label_of = np.empty(top + 1, np.int64)
        for v in range(top + 1):
            if seen[v]:
                label_of[v] = count
                distinct[count] = v
                count += 1
        for s in range(n):
            labels[s] = label_of[values[s]]
    else:
        by_value = ascending(values)
        for t in range(n):
            if count == 0 or values[by_value[t]] != distinct[count - 1]:
                distinct[count] = values[by_value[t]]
                count += 1
            labels[by_value[t]] = count - 1
    return labels, distinct[:count], count


@inline_kernel
def prepare_frame(ids, scores, lengths, weights, order):
    """(Frame, its candidates' ids ascending) of one frame: (N, K) ids and scores, valid ballots of
    `lengths`, (N,) weights, `order` BY_ID or BY_TOTAL (the tie-break chain, `tie_break_order`)."""
    voters, k = ids.shape
    cast = np.empty(voters, np.int64)  # ballot lengths of the voters that vote
    slots = 0
    for i in range(voters):
        cast[i] = lengths[i] if weights[i] > 0 else 0
        slots += cast[i]
    slot_ids = np.empty(slots, np.int64)
    s = 0
    top = 0
    for i in range(voters):
        for j in range(cast[i]):
            slot_ids[s] = ids[i, j]
            top = max(top, ids[i, j])
            s += 1
    slot_label, candidate_ids, candidates = relabel(slot_ids, top)

    labels = np.full((voters, k), PAD, np.int64)
    norm = np.zeros((voters, k))
    total = np.zeros(candidates)  # the weighted sum of normalised scores: the tie-break key "total"
    s = 0
    voting_weight = 0.0
    total_weight = 0.0
    whole = True
    for i in range(voters):
        w = weights[i]
        total_weight += w
        whole = whole and w == np.floor(w)
        n = cast[i]
        if n == 0:
            continue
        voting_weight += w
        lo = scores[i, 0]
        hi = scores[i, 0]
        for j in range(n):
            labels[i, j] = slot_label[s + j]
            lo = min(lo, scores[i, j])
            hi = max(hi, scores[i, j])
        spread = hi - lo
        for j in range(n):
            norm[i, j] = (scores[i, j] - lo) / spread if spread > 0 else 1.0
            total[labels[i, j]] += norm[i, j] * w
        s += n

    tie = np.zeros(candidates)  # BY_ID: the lowest label, that is the lowest id
    if order == BY_TOTAL:  # the highest total first
        for c in range(candidates):
            tie[c] = -rounded(total[c])
    every = np.empty(candidates, np.int64)
    for c in range(candidates):
        every[c] = c
    frame = Frame(labels, cast, weights, scores, norm, tie, every, candidates, voting_weight, total_weight, whole)
    return frame, candidate_ids


@inline_kernel
def in_tie_break_order(frame):
    """The labels in tie-break order: by `Frame.tie`, equal keys by label."""
    return ascending(frame.tie)
