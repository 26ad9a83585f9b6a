"""The single-frame API's fast path for the paper's five rules: plain Python over one frame's
ballots (N x K is small), with numpy only for the pairwise margins.

It implements exactly the definitions of `rules` (same scores, same tie-break order, same rounding),
so its answers equal the batch API's; `tests/test_rules.py` checks that on random frames.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from vpr_voter.profile import SCORE_DECIMALS, check_weights
from vpr_voter.result import NO_DECISION, VoteResult

FAST_RULES = ("plurality", "borda", "condorcet", "contingent", "irv")


class Frame:
    """One frame's ballots as candidate labels (0..C-1 in ascending id order) per voter."""

    __slots__ = ("ids", "labels", "weights", "order", "priority", "voting_weight", "all_weight")

    def __init__(self, ballots: Sequence[tuple[Sequence[int], Sequence[float]]], weights, chain: tuple[str, ...]):
        if len(ballots) == 0:
            raise ValueError("no ballots: a vote needs at least one ballot")
        w = [1.0] * len(ballots) if weights is None else check_weights(weights, len(ballots)).tolist()
        raw = []
        for i, (ids, scores) in enumerate(ballots):
            ids = ids.tolist() if hasattr(ids, "tolist") else list(ids)
            scores = scores.tolist() if hasattr(scores, "tolist") else list(scores)
            if len(ids) != len(scores):
                raise ValueError(f"ballot {i} has {len(ids)} ids but {len(scores)} scores; they must have the same length")
            if not all(type(c) is int for c in ids):
                if not all(isinstance(c, (int, np.integer)) and not isinstance(c, bool) for c in ids):
                    bad = next(c for c in ids if not isinstance(c, (int, np.integer)))
                    raise ValueError(f"ids must be integers, got {type(bad).__name__} in ballot {i}")
                ids = [int(c) for c in ids]
            for c in ids:
                if c < 0:
                    raise ValueError(f"negative reference ids [{c}]: ids must be >= 0")
            if len(set(ids)) != len(ids):
                raise ValueError(f"duplicate ids within a ballot (frame 0, voter {i}): each id may be ranked once")
            for s in scores:
                if not math.isfinite(s):
                    raise ValueError("scores must be finite: a ballot has a NaN or infinite score")
            raw.append((ids, scores) if w[i] > 0 else ([], []))
        self.all_weight = sum(w)
        self.ids = sorted({c for ids, _ in raw for c in ids})
        index = {c: n for n, c in enumerate(self.ids)}
        self.labels = [[index[c] for c in ids] for ids, _ in raw]
        self.weights = w
        self.voting_weight = sum(wi for wi, (ids, _) in zip(w, raw) if ids)
        total = [0.0] * len(self.ids)
        for wi, (ids, scores), labels in zip(w, raw, self.labels):
            if ids:
                lo, hi = min(scores), max(scores)
                span = hi - lo
                for c, s in zip(labels, scores):
                    total[c] += wi * ((s - lo) / span if span > 0 else 1.0)
        if chain[0] == "total":
            self.order = sorted(range(len(self.ids)), key=lambda c: (-round(total[c], SCORE_DECIMALS), self.ids[c]))
        else:
            self.order = list(range(len(self.ids)))
        self.priority = [0] * len(self.ids)
        for position, c in enumerate(self.order):
            self.priority[c] = position

    def result(self, rule: str, score: list[float], confidence: float) -> VoteResult:
        if not self.ids:
            return VoteResult(rule, NO_DECISION, 0.0, np.zeros(0, np.int64), np.zeros(0))
        key = [round(s, SCORE_DECIMALS) for s in score]
        ranked = sorted(range(len(self.ids)), key=lambda c: (-key[c], self.priority[c]))
        confidence = round(min(max(confidence, 0.0), 1.0), SCORE_DECIMALS)
        return VoteResult(rule, self.ids[ranked[0]], confidence, np.array([self.ids[c] for c in ranked], np.int64),
                          np.array([key[c] for c in ranked]))

    def best(self, score: list[float], among) -> int:
        return min(among, key=lambda c: (-round(score[c], SCORE_DECIMALS), self.priority[c]))

    def first_preferences(self, active: set[int] | None) -> tuple[list[float], float]:
        counts = [0.0] * len(self.ids)
        continuing = 0.0
        for wi, labels in zip(self.weights, self.labels):
            for c in labels:
                if active is None or c in active:
                    counts[c] += wi
                    continuing += wi
                    break
        return counts, continuing


def ratio(num: float, den: float) -> float:
    return min(max(num / den, 0.0), 1.0) if den > 0 else 0.0


def plurality(f: Frame) -> VoteResult:
    counts, _ = f.first_preferences(None)
    return f.result("plurality", counts, ratio(max(counts, default=0.0), f.voting_weight))


def borda(f: Frame) -> VoteResult:
    points = [0.0] * len(f.ids)
    maximum = 0.0
    for wi, labels in zip(f.weights, f.labels):
        k = len(labels)
        maximum += wi * k
        for j, c in enumerate(labels):
            points[c] += wi * (k - j)
    return f.result("borda", points, ratio(max(points, default=0.0), maximum))


def condorcet(f: Frame) -> VoteResult:
    c = len(f.ids)
    if c == 0:
        return f.result("condorcet", [], 0.0)
    s = np.zeros(c)
    flat, weight = [], []
    for wi, labels in zip(f.weights, f.labels):
        for j, a in enumerate(labels):
            s[a] += wi
            for b in labels[j + 1:]:
                flat.append(a * c + b)
                weight.append(wi)
    above = np.bincount(flat, weights=weight, minlength=c * c).reshape(c, c) if flat else np.zeros((c, c))
    m = s[:, None] - s[None, :] + above - above.T
    if any(w != round(w) for w in f.weights):
        m = np.round(m, SCORE_DECIMALS)
    copeland = (m > 0).sum(axis=1) + 0.5 * ((m == 0).sum(axis=1) - 1)
    score = copeland + m.sum(axis=1) / (4.0 * c * max(f.all_weight, 1.0) + 2.0)
    score_list = score.tolist()
    winner = f.best(score_list, range(c))
    return f.result("condorcet", score_list, copeland[winner] / (c - 1) if c > 1 else 1.0)


def irv(f: Frame) -> VoteResult:
    active = set(range(len(f.ids)))
    score = [0.0] * len(f.ids)
    confidence = 0.0
    round_no = 0
    while active:
        round_no += 1
        counts, continuing = f.first_preferences(active)
        leader = f.best(counts, active)
        if round(counts[leader], SCORE_DECIMALS) > round(continuing / 2, SCORE_DECIMALS):
            for c in active:
                score[c] = round_no + 1.0 + counts[c] / (continuing + 1.0)
            confidence = ratio(counts[leader], continuing)
            break
        zero = [c for c in active if round(counts[c], SCORE_DECIMALS) == 0]
        removed = zero or [max((c for c in active if round(counts[c], SCORE_DECIMALS) ==
                                min(round(counts[x], SCORE_DECIMALS) for x in active)), key=lambda c: f.priority[c])]
        for c in removed:
            score[c] = float(round_no)
            active.discard(c)
    return f.result("irv", score, confidence)


def contingent(f: Frame) -> VoteResult:
    counts, continuing = f.first_preferences(None)
    if not f.ids:
        return f.result("contingent", [], 0.0)
    candidates = range(len(f.ids))
    leader = f.best(counts, candidates)
    score = [x / (continuing + 1.0) for x in counts]
    if round(counts[leader], SCORE_DECIMALS) > round(continuing / 2, SCORE_DECIMALS):
        return f.result("contingent", score, ratio(counts[leader], continuing))
    finalists = {leader}
    rest = [c for c in candidates if c != leader]
    if rest:
        finalists.add(f.best(counts, rest))
    final, final_continuing = f.first_preferences(finalists)
    for c in finalists:
        score[c] = 1.0 + final[c] / (final_continuing + 1.0)
    winner = f.best(final, finalists)
    return f.result("contingent", score, ratio(final[winner], final_continuing))


RULE_FUNCTIONS = {"plurality": plurality, "borda": borda, "condorcet": condorcet, "contingent": contingent, "irv": irv}
