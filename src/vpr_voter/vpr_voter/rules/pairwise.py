"""Pairwise (Condorcet-family) rules over the weighted majority margins.

N[a, b] is the weight of voters ranking a above b (a ranked and b unranked counts; two unranked
tie); the margin M[a, b] = N[a, b] - N[b, a]. a beats b when M[a, b] > 0.
"""
from __future__ import annotations

import numpy as np

from vpr_voter.profile import Profile
from vpr_voter.rules.base import RuleScores, best, masked_score, pick, rounded

KEMENY_MAX_CANDIDATES = 10


def _above(p: Profile) -> np.ndarray:
    """(F, C, C) B[a, b]: weight of the voters that rank both a and b, a above b (one bincount over
    every ballot's pairs of places)."""
    c = p.candidates
    pairs = _pair_list(p)
    if pairs is None:
        return np.zeros((p.frames, c, c))
    frame, high, low, weight = pairs
    out = np.bincount(frame * (c * c) + high * c + low, weights=weight, minlength=p.frames * c * c)
    return out.astype(np.float64, copy=False).reshape(p.frames, c, c)


def _ranking_weight_of(p: Profile, start: int, stop: int) -> np.ndarray:
    """(stop - start, C) s[a] of frames start..stop-1: weight of the voters that rank a."""
    present = p.present[start:stop]
    weights = np.broadcast_to(p.weights[start:stop, :, None], present.shape)
    n, c = stop - start, p.candidates
    keys = (p.slot_label[start:stop] + np.arange(n)[:, None, None] * c)[present]
    return np.bincount(keys, weights=weights[present], minlength=n * c).astype(np.float64, copy=False).reshape(n, c)


def _ranking_weight(p: Profile) -> np.ndarray:
    """(F, C) s[a]: weight of the voters that rank a."""
    return _ranking_weight_of(p, 0, p.frames)


def _exact(p: Profile, x: np.ndarray) -> np.ndarray:
    # Sums of integer weights are exact in float64; others are rounded so summation order cannot matter.
    return x if p.integral_weights else rounded(x)


def support(p: Profile) -> np.ndarray:
    """(F, C, C) N[a, b] = s[a] - B[b, a]: the voters ranking a, less those ranking b above a."""
    n = _ranking_weight(p)[:, :, None] - np.swapaxes(_above(p), 1, 2)
    pair = p.valid[:, :, None] & p.valid[:, None, :] & ~np.eye(p.candidates, dtype=bool)
    return _exact(p, np.where(pair, n, 0.0))


def _pair_list(p: Profile) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """Every ballot's pairs of places as flat arrays (frame, label above, label below, the voter's
    weight), in frame order; None when ballots have fewer than two places."""
    k = p.slot_label.shape[2]
    if k < 2:
        return None
    upper, lower = np.triu_indices(k, 1)
    both = p.present[:, :, lower]  # the lower place is ranked, so the upper one is too
    frame = np.broadcast_to(np.arange(p.frames)[:, None, None], both.shape)[both]
    weight = np.broadcast_to(p.weights[..., None], both.shape)[both]
    return frame, p.slot_label[:, :, upper][both], p.slot_label[:, :, lower][both], weight


def _lead_block(p: Profile, pairs, start: int, stop: int, width: int,
                dtype: type = np.float64) -> tuple[np.ndarray, np.ndarray]:
    """X[a, b] = s[a] + B[a, b] - B[b, a] for frames start..stop-1 and the first c = `width`
    candidate labels (a frame's candidates are labels 0..count-1), with s (0 for non-candidates):
    the margin is M[a, b] = X[a, b] - s[b]. Both as `dtype` (an integer type only for whole
    weights, wide enough for 0 <= X <= 2 W).

    B - B^T comes from one bincount over the block's pairs in both orders (+w for a above b, -w for
    b below a), so no transposed copy is made."""
    c, n = width, stop - start
    s = np.where(p.valid[start:stop, :c], _ranking_weight_of(p, start, stop)[:, :c], 0.0)
    if pairs is None:
        x = np.zeros((n, c, c), dtype)
    else:
        frame, high, low, weight = pairs
        first, last = np.searchsorted(frame, [start, stop])
        base = (frame[first:last] - start) * (c * c)
        high, low, weight = high[first:last], low[first:last], weight[first:last]
        keys = np.concatenate([base + high * c + low, base + low * c + high])
        x = np.bincount(keys, weights=np.concatenate([weight, -weight]), minlength=n * c * c)
        x = x.astype(dtype, copy=False).reshape(n, c, c)  # (an empty bincount is int64)
    s = s.astype(dtype, copy=False)
    x += s[:, :, None]
    return x, s


def _margin_block(p: Profile, pairs, start: int, stop: int, width: int) -> np.ndarray:
    """(stop - start, c, c) margins M[a, b] = s[a] - s[b] + B[a, b] - B[b, a] (see `_lead_block`);
    0 on the diagonal and for non-candidates."""
    m, s = _lead_block(p, pairs, start, stop, width)
    m -= s[:, None, :]
    valid = p.valid[start:stop, :width]
    m *= valid[:, :, None] & valid[:, None, :]
    return _exact(p, m)


def margins(p: Profile) -> np.ndarray:
    """(F, C, C) M[a, b] = s[a] - s[b] + B[a, b] - B[b, a]; 0 on the diagonal and for non-candidates."""
    return _margin_block(p, _pair_list(p), 0, p.frames, p.candidates)


def small_integer_type(bound: float) -> type | None:
    """The narrowest integer type holding every value in [-bound, bound]; None beyond int16."""
    return np.int8 if bound <= 127 else np.int16 if bound <= 32767 else None


def margin_sums(p: Profile) -> np.ndarray:
    """(F, C) sum over b of M[a, b], from each ballot's places: a voter ranking a at place p of L
    puts it above C - 1 - p candidates and below p; a voter not ranking it puts it below its L
    ranked ones. So the sum is sum_{v ranks a} w_v (C - 1 - 2 p + L_v) - sum_v w_v L_v.
    Non-candidates get 0. (Exact for whole weights; others sum the rounded margins instead.)"""
    counts = p.valid.sum(axis=1)
    per_slot = (counts[:, None, None] - 1) - 2 * p.positions + p.lengths[..., None]
    ranked = p.weighted_slot_sum(per_slot.astype(np.float64))
    return np.where(p.valid, ranked - (p.weights * p.lengths).sum(axis=1, keepdims=True), 0.0)


def margin_totals(p: Profile, chunk: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """(F, C) wins less losses and (F, C) margin sums of each candidate against the others, from
    the margins of `chunk` frames at a time (each block stays in cache; only the sums are kept).
    Non-candidates get 0.

    With whole weights every value is an exact integer: the margins are held as small integers
    (int8 while 2 W <= 127), their signs summed by a float32 matrix-vector product, the margin
    sums read off the ballots' places (`margin_sums`); the non-candidate columns (where
    M[a, b] = s[a] > 0) are taken back out by count. Other weights go through the rounded margins."""
    net = np.zeros(p.valid.shape)
    pairs = _pair_list(p)
    counts = p.valid.sum(axis=1)
    dtype = small_integer_type(2 * float(p.voting_weight.max(initial=0.0))) if p.integral_weights else None
    total = margin_sums(p) if dtype is not None else np.zeros(p.valid.shape)
    for start in range(0, p.frames, chunk):
        stop = min(start + chunk, p.frames)
        width = max(int(counts[start:stop].max()), 1)  # the block's widest frame, not the batch's
        valid = p.valid[start:stop, :width]
        if dtype is not None:
            x, s = _lead_block(p, pairs, start, stop, width, dtype)
            x -= s[:, None, :]  # the margins M[a, b]
            signs = np.sign(x, out=x).astype(np.float32)
            outside = (width - counts[start:stop])[:, None]  # non-candidate columns of each frame
            block_net = signs @ np.ones(width, np.float32) - outside
            net[start:stop, :width] = np.where(valid, block_net, 0)
        else:
            m = _margin_block(p, pairs, start, stop, width)
            net[start:stop, :width] = np.count_nonzero(m > 0, axis=2) - np.count_nonzero(m < 0, axis=2)
            total[start:stop, :width] = m.sum(axis=2)
    return net, total


def copeland_points(p: Profile, m: np.ndarray) -> np.ndarray:
    """(F, C) wins + 0.5 * ties against the other candidates (m is 0 against non-candidates)."""
    return _copeland_from_net(p, np.count_nonzero(m > 0, axis=2) - np.count_nonzero(m < 0, axis=2))


def _copeland_from_net(p: Profile, net: np.ndarray) -> np.ndarray:
    """Copeland points (C - 1 + wins - losses) / 2 from wins less losses."""
    return 0.5 * (net + (p.valid.sum(axis=1) - 1)[:, None])


def copeland_share(p: Profile, copeland: np.ndarray, winner: np.ndarray) -> np.ndarray:
    """The winner's Copeland points over C - 1 (1 when it is the only candidate)."""
    others = p.valid.sum(axis=1) - 1
    return np.where(others > 0, pick(copeland, winner) / np.maximum(others, 1), np.where(winner >= 0, 1.0, 0.0))


def copeland(p: Profile) -> RuleScores:
    points = _copeland_from_net(p, margin_totals(p)[0])
    return RuleScores(masked_score(p, points), copeland_share(p, points, best(p, points)))


def condorcet(p: Profile) -> RuleScores:
    """Condorcet winner if one exists (it alone has C-1 wins); otherwise most wins (Copeland),
    ties by the sum of margins. Encoded as copeland + margin_sum / (4 C W + 2), which keeps the
    Copeland order (steps of 0.5) and orders equal Copeland points by margin sum."""
    net, margin_sum = margin_totals(p)
    points = _copeland_from_net(p, net)
    scale = 4.0 * p.valid.sum(axis=1) * np.maximum(p.weights.sum(axis=1), 1.0) + 2.0
    score = points + margin_sum / scale[:, None]
    winner = best(p, score)
    return RuleScores(masked_score(p, score), copeland_share(p, points, winner))


def schulze(p: Profile) -> RuleScores:
    """Schulze (beat-path) with margins as strengths: P[a, b] is the strongest path from a to b
    over links with positive margin; a ranks above b when P[a, b] > P[b, a]. Score: how many
    candidates a ranks above."""
    m = margins(p)
    path = np.where(m > 0, m, 0.0)
    for k in range(p.candidates):
        path = np.maximum(path, np.minimum(path[:, :, k : k + 1], path[:, k : k + 1, :]))
    beats = (path > np.swapaxes(path, 1, 2)) & p.valid[:, :, None] & p.valid[:, None, :]
    score = beats.sum(axis=2).astype(np.float64)
    winner = best(p, score)
    return RuleScores(masked_score(p, score), copeland_share(p, copeland_points(p, m), winner))


def ranked_pairs(p: Profile) -> RuleScores:
    """Ranked pairs (Tideman), resolved by the tie-break order as Zavist & Tideman do: take the pairs
    (a, b) with M[a, b] >= 0 from the largest margin down, equal margins in tie-break order of a,
    then of b, and lock each unless it would close a cycle. The locked pairs order all candidates;
    the top one wins."""
    m = margins(p)
    score = np.full(p.valid.shape, -np.inf)
    for f in range(p.frames):
        score[f] = _ranked_pairs_frame(m[f], p.valid[f], p.priority[f])
    winner = best(p, score)
    return RuleScores(score, copeland_share(p, copeland_points(p, m), winner))


def _ranked_pairs_frame(m: np.ndarray, valid: np.ndarray, priority: np.ndarray) -> np.ndarray:
    labels = np.flatnonzero(valid)
    pairs = sorted((-m[a, b], priority[a], priority[b], a, b) for a in labels for b in labels
                   if a != b and m[a, b] >= 0)
    reach = np.eye(m.shape[0], dtype=bool)  # reach[x, y]: a locked path x -> y
    locked = np.zeros_like(reach)
    for _, _, _, a, b in pairs:
        if not reach[b, a]:
            locked[a, b] = True
            reach |= np.outer(reach[:, a], reach[b, :])
    return _order_from_defeats(locked, labels, priority, len(labels))


def _order_from_defeats(locked: np.ndarray, labels: np.ndarray, priority: np.ndarray, c: int) -> np.ndarray:
    """Scores c, c-1, ... for repeatedly taking the best-priority undefeated candidate."""
    score = np.full(locked.shape[0], -np.inf)
    remaining = list(labels)
    for value in range(c, 0, -1):
        undefeated = [x for x in remaining if not any(locked[y, x] for y in remaining)]
        chosen = min(undefeated or remaining, key=lambda x: priority[x])
        score[chosen] = value
        remaining.remove(chosen)
    return score


def kemeny(p: Profile) -> RuleScores:
    """Kemeny-Young: the ranking that maximises the total support N[a, b] of its ordered pairs
    (equal totals: a fixed choice that favours better tie-break priority). Exact, by dynamic
    programming over subsets of each component of the weak majority graph's condensation
    (a component that beats every later one strictly comes first in every Kemeny ranking);
    refused when a component holds more than KEMENY_MAX_CANDIDATES candidates."""
    n = support(p)
    m = margins(p)
    score = np.full(p.valid.shape, -np.inf)
    for f in range(p.frames):
        order = []
        for component in _condensation(m[f], p.valid[f]):
            if len(component) > KEMENY_MAX_CANDIDATES:
                raise ValueError(
                    f"kemeny is exact only up to {KEMENY_MAX_CANDIDATES} candidates in a majority cycle; "
                    f"this frame has a cycle of {len(component)}. Lower top_k or use schulze/ranked_pairs"
                )
            order += _kemeny_order(n[f], component, p.priority[f])
        for position, label in enumerate(order):
            score[f, label] = len(order) - position
    winner = best(p, score)
    return RuleScores(score, copeland_share(p, copeland_points(p, m), winner))


def _condensation(m: np.ndarray, valid: np.ndarray) -> list[list[int]]:
    """Strongly connected components of 'a does not lose to b' (M[a, b] >= 0), top first."""
    labels = np.flatnonzero(valid)
    sub = m[np.ix_(labels, labels)] >= 0
    reach = sub | np.eye(len(labels), dtype=bool)
    for k in range(len(labels)):
        reach |= reach[:, k : k + 1] & reach[k : k + 1, :]
    seen: set[int] = set()
    components = []
    for i in np.argsort(-reach.sum(axis=1), kind="stable"):
        if i in seen:
            continue
        members = [j for j in range(len(labels)) if reach[i, j] and reach[j, i]]
        seen.update(members)
        components.append([int(labels[j]) for j in members])
    return components


def _kemeny_order(n: np.ndarray, component: list[int], priority: np.ndarray) -> list[int]:
    """An optimal Kemeny order of the component, by DP: best[S] = best order of the set S on top."""
    members = sorted(component, key=lambda x: priority[x])
    size = len(members)
    gain = n[np.ix_(members, members)]  # gain[i, j]: support for members[i] above members[j]
    full = (1 << size) - 1
    value = {0: 0.0}
    choice: dict[int, int] = {}
    for mask in range(1, full + 1):
        best_value, best_i = -np.inf, -1
        for i in reversed(range(size)):  # among equal totals, the worst priority goes lowest
            if mask >> i & 1:
                rest = mask & ~(1 << i)
                # i is the lowest of the top set `mask`: everyone in `rest` is above it.
                v = value[rest] + sum(gain[j, i] for j in range(size) if rest >> j & 1)
                if v > best_value + 1e-9:
                    best_value, best_i = v, i
        value[mask], choice[mask] = best_value, best_i
    order = []
    mask = full
    while mask:
        i = choice[mask]
        order.append(members[i])
        mask &= ~(1 << i)
    return order[::-1]
