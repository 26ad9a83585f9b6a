"""Pairwise (Condorcet-family) rules over the weighted majority margins.

N[a, b] is the weight of voters ranking a above b (a ranked and b unranked counts; two unranked
tie); the margin M[a, b] = N[a, b] - N[b, a] (`counting.margins`). a beats b when M[a, b] > 0.
"""
from __future__ import annotations

import numpy as np

from vpr_voter.voting.compiled import inline_kernel, kernel
from vpr_voter.voting.profile import ascending, in_tie_break_order
from vpr_voter.voting.rules.counting import best, copeland_and_margin_sums, copeland_points, copeland_share, margins, support
from vpr_voter.voting.rules.positional import PAPER
from vpr_voter.voting.rules.registry import rule

COPELAND_SHARE = "winner's Copeland points / (C - 1)"
KEMENY_MAX_CANDIDATES = 10


@rule("condorcet", confidence=COPELAND_SHARE, reference="Condorcet 1785; " + PAPER, paper=True)
@kernel
def condorcet(frame, options):
    """The Condorcet winner (beats every other candidate head to head) when one exists; otherwise
    the most head-to-head wins (Copeland 1 / 0.5 / 0), ties by the sum of pairwise margins."""
    # Scored copeland + margin_sum / (4 C W + 2): the Copeland order (steps of 0.5), equal Copeland
    # points ordered by margin sum (|margin_sum| <= 2 C W).
    points, margin_sums = copeland_and_margin_sums(frame)
    scale = 4.0 * frame.candidates * max(frame.total_weight, 1.0) + 2.0
    score = points + margin_sums / scale
    return score, copeland_share(points, best(score, frame.every, frame.tie)), False


@rule("copeland", confidence=COPELAND_SHARE, reference="Copeland 1951")
@kernel
def copeland(frame, options):
    """Most head-to-head wins: 1 per win, 0.5 per tie, 0 per loss."""
    points, _ = copeland_and_margin_sums(frame)
    return points, copeland_share(points, best(points, frame.every, frame.tie)), False


@rule("schulze", confidence=COPELAND_SHARE, reference="Schulze, Soc. Choice Welf. 2011")
@kernel
def schulze(frame, options):
    """Beat-path: a ranks above b when a's strongest path of positive margins to b beats b's to a;
    score: how many candidates a ranks above."""
    m = margins(frame)
    c = frame.candidates
    path = np.empty((c, c))  # P[a, b]: the strongest path from a to b (Floyd-Warshall, widest paths)
    for a in range(c):
        for b in range(c):
            path[a, b] = max(m[a, b], 0.0)
    for k in range(c):
        for a in range(c):
            through = path[a, k]
            if through > 0:
                for b in range(c):
                    path[a, b] = max(path[a, b], min(through, path[k, b]))
    score = np.zeros(c)
    for a in range(c):
        for b in range(c):
            if path[a, b] > path[b, a]:
                score[a] += 1.0
    return score, copeland_share(copeland_points(m), best(score, frame.every, frame.tie)), False


@rule("ranked_pairs", confidence=COPELAND_SHARE, reference="Tideman, Soc. Choice Welf. 1987; Zavist & Tideman 1989")
@kernel
def ranked_pairs(frame, options):
    """Lock the pairs (a, b) with margin >= 0 from the largest margin down (equal margins in
    tie-break order of a, then of b), skipping any that closes a cycle; the top of the locked
    order wins."""
    m = margins(frame)
    c = frame.candidates
    # The pairs in tie-break order of (a, b), then stably by margin, largest first.
    high = np.empty(c * (c - 1), np.int64)
    low = np.empty(c * (c - 1), np.int64)
    strength = np.empty(c * (c - 1))
    pairs = 0
    in_order = in_tie_break_order(frame)
    for a in in_order:
        for b in in_order:
            if a != b and m[a, b] >= 0:
                high[pairs], low[pairs], strength[pairs] = a, b, -m[a, b]
                pairs += 1
    order = _strongest_first(strength[:pairs], frame.whole, frame.voting_weight)
    # Lock unless b already reaches a; keep reaches (row x: the bit set of the y with a locked path
    # x -> y) transitively closed.
    words = (c + 63) // 64
    reaches = np.zeros((c, words), np.uint64)
    for x in range(c):
        reaches[x, x // 64] |= np.uint64(1) << np.uint64(x % 64)
    for p in order:
        a, b = high[p], low[p]
        if _reach(reaches, b, a) or _reach(reaches, a, b):
            continue  # closes a cycle, or adds no order that is not locked already
        for x in range(c):
            if _reach(reaches, x, a):
                for w in range(words):
                    reaches[x, w] |= reaches[b, w]
    # The locked order is complete: a candidate's place is how many others it reaches.
    score = np.zeros(c)
    for x in range(c):
        for y in range(c):
            score[x] += _reach(reaches, x, y)
    return score, copeland_share(copeland_points(m), best(score, frame.every, frame.tie)), False


@inline_kernel
def _reach(reaches, x, y):
    """Whether bit y of row x is set."""
    return ((reaches[x, y // 64] >> np.uint64(y % 64)) & np.uint64(1)) == np.uint64(1)


@inline_kernel
def _strongest_first(strength, whole, voting_weight):
    """A stable argsort of the pairs' negated margins: by counting when they are whole numbers in
    [-W, 0], else by the core's merge sort (`profile.ascending`)."""
    if not whole or voting_weight > 4096:
        return ascending(strength)
    top = int(voting_weight)
    starts = np.zeros(top + 2, np.int64)
    for s in strength:
        starts[int(s) + top + 1] += 1
    for v in range(1, top + 2):
        starts[v] += starts[v - 1]
    order = np.empty(len(strength), np.int64)
    for p in range(len(strength)):
        v = int(strength[p]) + top
        order[starts[v]] = p
        starts[v] += 1
    return order


@rule("kemeny", confidence=COPELAND_SHARE, reference="Kemeny 1959; Young & Levenglick 1978",
      refuses=f"a frame with more than {KEMENY_MAX_CANDIDATES} candidates in one majority cycle "
              "(lower top_k, or use schulze or ranked_pairs)")
@kernel
def kemeny(frame, options):
    """The ranking agreeing with the most pairwise preferences wins (exact; refused beyond 10
    candidates per majority cycle)."""
    # The ranking maximises the total support N[a, b] of its ordered pairs (equal totals: a fixed
    # choice favouring the earlier in tie-break order), by dynamic programming over the subsets of
    # each strongly connected component of "a does not lose to b" (M[a, b] >= 0), top component
    # first (one that beats every later one strictly comes first in every Kemeny ranking).
    m = margins(frame)
    n = support(frame)
    c = frame.candidates
    score = np.zeros(c)
    component = _condensation(m)
    placed = 0
    in_order = in_tie_break_order(frame)
    for k in range(component.max() + 1):
        members = in_order[component[in_order] == k]  # in tie-break order
        if len(members) > KEMENY_MAX_CANDIDATES:
            return score, 0.0, True
        for x in _kemeny_order(n, members):
            score[x] = c - placed
            placed += 1
    return score, copeland_share(copeland_points(m), best(score, frame.every, frame.tie)), False


@kernel
def _condensation(m):
    """Each candidate's strongly connected component of the graph a -> b when M[a, b] >= 0,
    numbered top first. Between two candidates an edge runs at least one way, so the components
    are totally ordered, and those above hold the most "does not lose to" edges: sorted by that
    count, the components are the runs after which no edge runs back up."""
    c = m.shape[0]
    out = np.zeros(c, np.int64)
    for a in range(c):
        for b in range(c):
            if a != b and m[a, b] >= 0:
                out[a] += 1
    order = ascending(-out)
    placed = np.zeros(c, np.bool_)
    component = np.empty(c, np.int64)
    back = 0  # edges from the candidates not yet placed up into the current run and those above
    k = 0
    start = 0
    for t in range(c):
        v = order[t]
        placed[v] = True
        for u in range(c):
            if u != v:
                if not placed[u] and m[u, v] >= 0:
                    back += 1
                if placed[u] and m[v, u] >= 0:
                    back -= 1
        if back == 0:
            for s in range(start, t + 1):
                component[order[s]] = k
            k += 1
            start = t + 1
    return component


@kernel
def _kemeny_order(n, ordered):
    """An optimal Kemeny order of the candidates `ordered` (given in tie-break order), best first:
    best[S], the best total of the set S placed on top, is best[S - i] + (support of S - i above i)
    for the best i (the lowest of S)."""
    size = len(ordered)
    gain = np.empty((size, size))  # gain[i, j]: support for ordered[i] above ordered[j]
    for i in range(size):
        for j in range(size):
            gain[i, j] = n[ordered[i], ordered[j]]
    full = (1 << size) - 1
    above = np.zeros((full + 1, size))  # above[S, i]: support of the set S above i, summed in member order
    for s in range(1, full + 1):
        top = 0
        while s >> (top + 1):
            top += 1
        for i in range(size):
            above[s, i] = above[s & ~(1 << top), i] + gain[top, i]
    value = np.zeros(full + 1)
    choice = np.zeros(full + 1, np.int64)
    for s in range(1, full + 1):
        best_value = -np.inf
        best_i = -1
        for i in range(size - 1, -1, -1):  # among equal totals, the last in tie-break order goes lowest
            if s >> i & 1:
                rest = s & ~(1 << i)
                v = value[rest] + above[rest, i]
                if v > best_value + 1e-9:
                    best_value, best_i = v, i
        value[s], choice[s] = best_value, best_i
    order = np.empty(size, np.int64)
    s = full
    for place in range(size - 1, -1, -1):
        i = choice[s]
        order[place] = ordered[i]
        s &= ~(1 << i)
    return order
