"""What rules count over a `Frame`, compiled: sums over ballot places, first preferences, pairwise
margins, Copeland points, and the tie-break-aware best and worst candidate.

Sums run in voter order, then place order (the order every rule adds in); compared values are
rounded first (`profile.rounded`), so summation order never decides a tie.
"""
from __future__ import annotations

import numpy as np

from vpr_voter.voting.compiled import inline_kernel, kernel
from vpr_voter.voting.profile import rounded


@inline_kernel
def ratio(num, den):
    """num / den clipped to [0, 1]; 0 where den is 0."""
    return min(max(num / den, 0.0), 1.0) if den > 0 else 0.0


@inline_kernel
def earlier(tie, a, b):
    """Whether label a comes before label b in the tie-break order (`Frame.tie`, then the label)."""
    return tie[a] < tie[b] or (tie[a] == tie[b] and a < b)


@inline_kernel
def extreme(score, among, tie, highest, earliest):
    """The candidate of the labels `among` with the highest (or lowest) rounded score, equal scores to
    the earliest (or the last) in tie-break order; -1 if `among` is empty."""
    found = -1
    bound = 0.0
    for c in among:
        key = rounded(score[c])
        if found < 0 or (key > bound if highest else key < bound) or (
                key == bound and (earlier(tie, c, found) if earliest else earlier(tie, found, c))):
            found, bound = c, key
    return found


@inline_kernel
def best(score, among, tie):
    """The highest rounded score among the labels `among`, equal scores to the earliest in tie-break order."""
    return extreme(score, among, tie, True, True)


@inline_kernel
def worst(score, among, tie):
    """The lowest rounded score among the labels `among`, equal scores to the last in tie-break order
    (the candidate an elimination by fewest removes)."""
    return extreme(score, among, tie, False, False)


@inline_kernel
def most_then_last(score, among, tie):
    """The highest rounded score among the labels `among`, equal scores to the last in tie-break order
    (the candidate an elimination by most removes)."""
    return extreme(score, among, tie, True, False)


@inline_kernel
def place_sums(frame, points):
    """(C,) sum over voters of weight * points[i, j] at the candidate in place j of voter i's ballot."""
    total = np.zeros(frame.candidates)
    for i in range(len(frame.lengths)):
        for j in range(frame.lengths[i]):
            total[frame.labels[i, j]] += points[i, j] * frame.weights[i]
    return total


@inline_kernel
def place_points(frame, points=None, k=0.0):
    """(N, K) per-place points: points(j, K_i, k) at place j of voter i's K_i-long ballot (a
    function compiled with `inline_kernel`); zeros to fill when `points` is None, and past each
    ballot's end."""
    table = np.zeros(frame.labels.shape)
    if points is not None:
        for i in range(len(frame.lengths)):
            for j in range(frame.lengths[i]):
                table[i, j] = points(j, frame.lengths[i], k)
    return table


@inline_kernel
def ranking_weight(frame):
    """(C,) s[c]: the weight of the voters that rank candidate c."""
    s = np.zeros(frame.candidates)
    for i in range(len(frame.lengths)):
        for j in range(frame.lengths[i]):
            s[frame.labels[i, j]] += frame.weights[i]
    return s


@inline_kernel
def first_preferences(frame, active, counts):
    """Fill counts (C,) with the weight of the ballots whose highest-ranked standing (`active`)
    candidate is c; return the weight of the ballots that rank a standing candidate at all (the
    others are exhausted)."""
    counts[:] = 0.0
    continuing = 0.0
    for i in range(len(frame.lengths)):
        for j in range(frame.lengths[i]):
            c = frame.labels[i, j]
            if active[c]:
                counts[c] += frame.weights[i]
                continuing += frame.weights[i]
                break
    return continuing


@inline_kernel
def _count_pairs(frame, antisymmetric):
    """(C, C) B[a, b], the weight of the voters that rank both a and b, a above b; with
    `antisymmetric`, B[a, b] - B[b, a] instead (one pass over the ballots' pairs of places)."""
    b = np.zeros((frame.candidates, frame.candidates))
    for i in range(len(frame.lengths)):
        w = frame.weights[i]
        for j in range(frame.lengths[i]):
            high = frame.labels[i, j]
            for lower in range(j + 1, frame.lengths[i]):
                low = frame.labels[i, lower]
                b[high, low] += w
                if antisymmetric:
                    b[low, high] -= w
    return b


@inline_kernel
def above(frame):
    """(C, C) B[a, b]: the weight of the voters that rank both a and b, a above b."""
    return _count_pairs(frame, False)


@inline_kernel
def above_difference(frame):
    """(C, C) B[a, b] - B[b, a] (see `above`)."""
    return _count_pairs(frame, True)


@inline_kernel
def exact(frame, x):
    """x as rules compare it: exact for whole weights (sums of them are), else rounded in place."""
    if not frame.whole:
        for a in range(x.shape[0]):
            for b in range(x.shape[1]):
                x[a, b] = rounded(x[a, b])
    return x


@kernel
def margins(frame):
    """(C, C) M[a, b] = N[a, b] - N[b, a], where N[a, b] is the weight of the voters ranking a above
    b (a ranked candidate is above every unranked one): M[a, b] = s[a] - s[b] + B[a, b] - B[b, a]."""
    s = ranking_weight(frame)
    m = above_difference(frame)
    for x in range(frame.candidates):
        for y in range(frame.candidates):
            m[x, y] = m[x, y] + s[x] - s[y]
    return exact(frame, m)


@kernel
def support(frame):
    """(C, C) N[a, b] = s[a] - B[b, a]: the weight of the voters ranking a above b (0 on the diagonal)."""
    s = ranking_weight(frame)
    b = above(frame)
    n = np.zeros_like(b)
    for x in range(frame.candidates):
        for y in range(frame.candidates):
            if x != y:
                n[x, y] = s[x] - b[y, x]
    return exact(frame, n)


@kernel
def copeland_and_margin_sums(frame):
    """(C,) Copeland points (wins + 0.5 * ties) and (C,) margin sums (sum over b of M[a, b]) of each
    candidate, without keeping the margins (`margins`). With whole weights the margin sum is read off
    the ballots' places: a voter ranking a at place p of L puts it above C - 1 - p candidates and below
    p, a voter not ranking it puts it below its L, so the sum is
    sum_{v ranks a} w_v (C - 1 - 2 p + L_v) - sum_v w_v L_v (exact, as sums of whole weights are)."""
    c = frame.candidates
    s = ranking_weight(frame)
    d = above_difference(frame)
    points = np.empty(c)
    total = np.zeros(c)
    for x in range(c):
        net = 0
        for y in range(c):
            m = d[x, y] + s[x] - s[y]
            if not frame.whole:
                m = rounded(m)
                total[x] += m
            net += int(m > 0) - int(m < 0)
        points[x] = 0.5 * (net + c - 1)
    if frame.whole:
        cast = 0.0
        for i in range(len(frame.lengths)):
            n = frame.lengths[i]
            cast += frame.weights[i] * n
            for j in range(n):
                total[frame.labels[i, j]] += frame.weights[i] * (c - 1 - 2 * j + n)
        total -= cast
    return points, total


@kernel
def copeland_points(m):
    """(C,) wins + 0.5 * ties of each candidate against the others, from the margins m."""
    candidates = m.shape[0]
    points = np.empty(candidates)
    for x in range(candidates):
        net = 0
        for y in range(candidates):
            if m[x, y] > 0:
                net += 1
            elif m[x, y] < 0:
                net -= 1
        points[x] = 0.5 * (net + candidates - 1)
    return points


@inline_kernel
def copeland_share(points, winner):
    """The winner's Copeland points over C - 1 (1 when it is the only candidate)."""
    others = len(points) - 1
    if winner < 0:
        return 0.0
    return points[winner] / others if others > 0 else 1.0
